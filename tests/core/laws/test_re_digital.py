"""Digital RE: at T = 1e-4 s it equalizes TR as the continuous RE does, for every Table 3 ratio.

The checks do not use the law's design code: they take the gains the law runs with (its
``lti(dt)``, the D row of a static state feedback), discretize the plant with scipy's
``cont2discrete`` (not torsion.model), assemble the loop with numpy and read the TR figures
off a dense grid with the report's definitions (docs/thesis-tables.md), written out here: over
[w_ar/2, 2 w_r], max - min of the gain (dB) and of the unwrapped phase after removing the
straight line in log w through the band's end points (the rate loop's integrator, and the
hold's delay as far as it is a trend). The continuous RE's figures come from its own
matrices (V = 200 v_in - 20 th_a' + 0.2 i) evaluated at s = j w.
"""
import math

import numpy as np
import pytest
import scipy.signal

from torsion import params as params_mod
from torsion.errors import LawError
from torsion.laws.base import Measurement, Reference
from torsion.laws.closed_loop import sampled_loop
from torsion.laws.re_digital import REDigitalLaw
from torsion.model import ChainModel

RATIOS = (100, 10, 2, 1.435, 0.5, 0.1, 0.01)
T = 1e-4


def _params(ratio):
    return params_mod.load(f"lofaro2008-jl{round(ratio * 0.0023, 9):g}")


def _band(p, n=40001):
    ja, jl = p.inertias
    k = p.stiffness[0]
    war, wr = math.sqrt(k / jl), math.sqrt(k * (ja + jl) / (ja * jl))
    return np.geomspace(war / 2, 2 * wr, n)


def _figures(w, g):
    x = np.log10(w)
    out = []
    for y in (20 * np.log10(np.abs(g)), np.degrees(np.unwrap(np.angle(g)))):
        r = y - (y[0] + (y[-1] - y[0]) * (x - x[0]) / (x[-1] - x[0]))
        out.append(r.max() - r.min())
    return tuple(out)


def _continuous(p, w):
    mdl = ChainModel(p, "voltage")          # x = [th_a, th_L, w_a, w_L, i]
    K = np.zeros(5)
    K[2], K[4] = -20.0, 0.2                  # V = 200 v_in - 20 w_a + 0.2 i
    A = mdl.A + np.outer(mdl.B[:, 0], K)
    b = mdl.B[:, 0] * 200.0
    sI = (1j * w)[:, None, None] * np.eye(5)[None]
    return np.linalg.solve(sI - A[None], np.broadcast_to(b, (w.size, 5))[..., None])[:, 0, 0]


def _digital(p, law):
    mdl = ChainModel(p, "voltage")
    Ad, Bd, *_ = scipy.signal.cont2discrete((mdl.A, mdl.B, np.eye(5), np.zeros((5, 1))), T, method="zoh")
    sysl = law.lti(T)
    assert sysl.n_states == 0 and sysl.inputs[0] == "reference.position"
    assert sysl.inputs[1:] == ("position[0]", "position[1]", "velocity[0]", "velocity[1]", "current")
    gains = sysl.D[0]
    A = Ad + Bd @ gains[None, 1:]
    b = Bd[:, 0] * gains[0]
    return A, b


@pytest.mark.parametrize("ratio", RATIOS)
def test_digital_re_at_1e4_equalizes_as_the_continuous_re(ratio):
    p = _params(ratio)
    A, b = _digital(p, REDigitalLaw(p, observer="off"))
    z = np.sort(np.abs(np.linalg.eigvals(A)))[::-1]
    assert abs(z[0] - 1.0) < 1e-9             # the rate loop's integrator (th_a)
    assert z[1] < 1.0 - 1e-6                  # everything else strictly inside: stable
    w = _band(p)
    zI = np.exp(1j * w * T)[:, None, None] * np.eye(5)[None]
    gd = np.linalg.solve(zI - A[None], np.broadcast_to(b, (w.size, 5))[..., None])[:, 0, 0]
    mag_d, ph_d = _figures(w, gd)
    mag_c, ph_c = _figures(w, _continuous(p, w))
    print(f"ratio {ratio:g}: continuous {mag_c:.3f} dB {ph_c:.3f} deg, digital 1e-4 s {mag_d:.3f} dB {ph_d:.3f} deg")
    assert abs(mag_d - mag_c) < 1.0
    assert abs(ph_d - ph_c) < 5.0
    # and it really equalizes: the open loop th_a/V has ~64-69 dB of peak-to-dip at these ratios
    if ratio <= 2:
        assert mag_d < 1.0


def test_the_law_steps_as_its_lti_predicts():
    """Sample by sample (law.step on the exact ZOH plant), the sinusoidal steady state at 150 rad/s
    equals the analytic sampled closed loop."""
    p = _params(1.435)
    law = REDigitalLaw(p, observer="off", kp=5.0)       # outer position loop: no integrator drift
    mdl = ChainModel(p, "voltage")
    Ad, Bd, *_ = scipy.signal.cont2discrete((mdl.A, mdl.B, np.eye(5), np.zeros((5, 1))), T, method="zoh")
    w, n = 150.0, 40000
    x = np.zeros(5)
    y = np.empty(n)
    for k in range(n):
        u = law.step(Measurement(x[:2], x[2:4], np.zeros(2), x[4]), Reference(position=math.sin(w * k * T)), T)
        y[k] = x[0]
        x = Ad @ x + Bd[:, 0] * u
    k = np.arange(n // 2, n)
    M = np.column_stack([np.sin(w * k * T), np.cos(w * k * T), np.ones(k.size)])
    c = np.linalg.lstsq(M, y[k], rcond=None)[0]
    meas = complex(c[0], c[1])
    pred = sampled_loop(mdl, law, T).response([w])[0]
    # what is left is the decaying transient of the lightly damped torsional pair (-0.8 rad/s)
    assert abs(meas / pred - 1) < 1e-4, (meas, pred)


def test_observer_in_simulation_matches_the_measured_state_law():
    """Observer on (only the encoder angles and the applied command) against measured current and
    velocities, in a 1e-4 s simulation of the loop: the estimate converges from a wrong start and the
    closed-loop response through TR is within 0.5 dB (the estimator error is not driven by the reference)."""
    from torsion.fr import SweepPlan
    from torsion.fr.simulate import simulate_sweep
    p = _params(1.435)
    mdl = ChainModel(p, "voltage")
    freqs = (125.0, 129.0, 201.0)
    out = {}
    for obs in ("off", "on"):
        law = REDigitalLaw(p, observer=obs)
        plan = SweepPlan(dt_s=T, frequencies_rad_s=freqs, amplitude=0.01, injection="reference", refine=False,
                         settle_periods=4.0, settle_s=0.2, measure_periods=4, settle_tol=1e-3, max_settle_s=2.0)
        res, _ = simulate_sweep(mdl, plan, controller=law)
        assert res.status == "complete", res.reason
        out[obs] = np.array([pt.gain_db for pt in sorted(res.points, key=lambda r: r.w_rad_s)])
    diff = out["on"] - out["off"]
    print("observer - measured, dB:", np.round(diff, 5))
    assert np.max(np.abs(diff)) < 0.5

    # the estimate itself: start the plant spinning with current flowing, the observer at rest
    law = REDigitalLaw(p, observer="on", kp=5.0)
    sysl = law.lti(T)
    Ad, Bd = mdl.discretize(T).Ad, mdl.discretize(T).Bd
    x = np.array([0.0, 0.0, 3.0, 2.0, 0.5])
    for _ in range(3000):
        u = law.step(Measurement(x[:2], np.full(2, np.nan), np.zeros(2), np.nan), Reference(), T)
        x = Ad @ x + Bd * u
    xbar = law._x[:5]                      # the law's predicted state for the next sample
    assert sysl.n_states == 5
    assert abs(xbar[4] - x[4]) < 1e-3 * max(1.0, abs(x[4]) + 0.5)          # motor current, A
    assert abs(xbar[2] - x[2]) < 1e-3 * 3.0                               # actuator velocity, rad/s


def test_the_delayed_plant_the_design_uses_is_the_held_input_acting_late():
    """ChainModel.sampled (what the design and the closed loop use for delay_s) against a fine-step
    simulation of the same command sequence applied L later."""
    p = _params(1.435)
    dt = 1e-3
    rng = np.random.default_rng(3)
    u = rng.normal(size=40)
    mdl = ChainModel(p, "voltage")
    n = mdl.n_states
    for L in (0.0, 0.4e-3, 1.0e-3, 1.7e-3):
        smp = ChainModel(p.replace(delay_s=L), "voltage").sampled(dt)
        A, B = smp.A, smp.B
        xi = np.zeros(A.shape[0])
        xs = []
        for k in range(40):
            xs.append(xi[:n].copy())
            xi = A @ xi + B * u[k]
        fine = 100
        h = mdl.discretize(dt / fine)
        x = np.zeros(n)
        ref = []
        for j in range(40 * fine):
            if j % fine == 0:
                ref.append(x.copy())
            t = (j + 0.5) * dt / fine - L                # command applied at the sub-step's middle
            kk = int(math.floor(t / dt + 1e-12))
            x = h.Ad @ x + h.Bd * (u[kk] if kk >= 0 else 0.0)
        np.testing.assert_allclose(np.array(xs), np.array(ref), atol=1e-12, rtol=1e-9)


def test_rig_design_with_drive_lag_and_delay_is_stable():
    """At the rig's rates (duty, 70 rad/s drive pole, command acting 1.16 periods late, observer on
    the encoder angles only) the predicted sampled loop is stable and TR is reduced from the open
    loop's ~69 dB; what remains grows with the period (the fast pair is out of reach)."""
    import dataclasses

    from torsion.laws.closed_loop import resonance_metrics
    base = params_mod.load("lofaro2008")
    p = base.with_motor(dataclasses.replace(base.motor, drive_pole_rad_s=70.0))
    mt = ChainModel(p)
    prev = 0.0
    for period in (1e-3, 4e-3, 7e-3):
        law = REDigitalLaw(p, mode="duty", delay_s=1.16 * period, period_s=period)
        assert law.estimating and law.needs == ("reference.position", "position[0]", "position[1]")
        sl = sampled_loop(ChainModel(p.replace(delay_s=1.16 * period), "duty"), law, period)
        assert sl.stability == "marginal"                     # stable but for the rate integrator
        m = resonance_metrics(sl.response, mt.w_ar_rad_s, mt.w_r_rad_s, points=8001)
        print(f"T {period * 1e3:g} ms: TR magnitude change {m['tr_mag_change_db']:.2f} dB, phase "
              f"{m['tr_phase_change_deg']:.1f} deg")
        assert m["tr_mag_change_db"] < 10.0 and m["tr_mag_change_db"] >= prev - 0.5
        prev = m["tr_mag_change_db"]


def test_bad_configurations_say_why():
    base = params_mod.load("lofaro2008")
    import dataclasses
    lag = base.with_motor(dataclasses.replace(base.motor, drive_pole_rad_s=70.0))
    with pytest.raises(LawError, match="needs the observer"):
        REDigitalLaw(lag, mode="duty", observer="off")
    with pytest.raises(LawError, match="motor electrics"):
        REDigitalLaw(params_mod.load("whalley2000"))
    with pytest.raises(LawError, match="observer"):
        REDigitalLaw(base, observer="maybe")
    with pytest.raises(LawError, match="encoder_resolution_rad"):
        REDigitalLaw(base, encoder_resolution_rad=(1e-4,))
    with pytest.raises(LawError, match="mode"):
        REDigitalLaw(base, mode="torque")


def test_auto_observer_follows_the_state_flag():
    base = params_mod.load("lofaro2008")
    law = REDigitalLaw(base)
    assert not law.estimating and "current" in law.needs
    law.sensors(current_measured=False)
    assert law.estimating and law.needs == ("reference.position", "position[0]", "position[1]")
    u = law.step(Measurement.of([0.0, 0.0], [np.nan, np.nan], current=np.nan), Reference(position=0.01), T)
    assert math.isfinite(u)
    law.sensors(current_measured=True)
    assert not law.estimating


def test_a_fixed_design_period_is_designed_once_whatever_dt_the_state_says():
    """On the rig dt_s is measured and differs every sample: with period_s set the law designs once."""
    law = REDigitalLaw(params_mod.load("lofaro2008"), mode="duty", period_s=4e-3, observer="on")
    rng = np.random.default_rng(0)
    for _ in range(50):
        u = law.step(Measurement.of([0.0, 0.0]), Reference(position=0.1), 4e-3 * (1 + 0.2 * rng.random()))
        assert math.isfinite(u) and u != 0.0
    assert len(law._cache) == 1


def test_the_supervisor_switches_the_observer_on_the_state_flag_and_reports_clipping():
    """The controller's supervisor tells the law what the State says (current_measured) and which
    command was applied after its limit; the node only passes State.current_measured."""
    from torsion.laws.supervisor import Supervisor
    sup = Supervisor("re_digital", {"law": "re_digital", "command_limit": 0.5})
    d = sup.on_state(0, T, [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], current=0.1, current_measured=True)
    assert not sup.law.estimating and d.value != 0.0
    sup.on_reference(1, 0.5, 0.0, 0.0)                    # v_in 0.5: N * 0.5 V, clipped to 0.5 V
    d = sup.on_state(1, T, [0.0, 0.0], [np.nan, np.nan], [0.0, 0.0], current=np.nan, current_measured=False)
    assert sup.law.estimating and d.saturated and d.value == 0.5
    assert sup.law._u_last == 0.5                          # the estimator predicted with the applied 0.5 V
    assert sup.state_name == "running"
