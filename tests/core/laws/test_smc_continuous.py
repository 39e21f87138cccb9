"""Eq. 56 as written (sign()), in continuous time: the event-located exact solution is the limit
of the literal law simulated with ever smaller steps, and halving its event grid moves nothing; the
compiled solution is the interpreted one it replaced (_smc_continuous_reference), sample by sample,
switch by switch and swept."""
import math

import numpy as np
import pytest

from torsion import params as params_mod
from torsion.fr import SweepPlan
from torsion.fr.continuous import sweep_continuous
from torsion.laws.smc import SMCLaw
from torsion.laws.smc_continuous import ContinuousSMC
from torsion.model import ChainModel


def _setup(ratio):
    p = params_mod.load(f"lofaro2008-jl{round(ratio * 0.0023, 9):g}")
    return ChainModel(p, "torque"), SMCLaw(p.inertias[0], sum(p.inertias), 0.3, 30000.0)


def _literal(model, law, w, a, h, dt, n):
    """Eq. 56 evaluated every h (sign() as written, held over h), plant exact ZOH: th_a every dt."""
    d = model.discretize(h)
    x = np.zeros(model.n_states)
    per = int(round(dt / h))
    out = np.empty(n)
    for j in range(n * per):
        t = j * h
        if j % per == 0:
            out[j // per] = x[0]
        xd, vd, ad = a * math.sin(w * t), a * w * math.cos(w * t), -a * w * w * math.sin(w * t)
        e, ev = x[0] - xd, x[2] - vd
        s = ev + law.lam * e
        uh = law.j_hat * (ad + law.r_ave * x[2] - law.lam * ev)
        q = law.j_hat * law.beta * (law.eta + law.r_x * abs(x[2])) + (law.beta - 1.0) * abs(uh)
        x = d.Ad @ x + d.Bd * (uh - q * math.copysign(1.0, s))
    return out


def test_the_exact_solution_is_the_limit_of_the_literal_law():
    """Near TR (129 rad/s, ratio 1.435, where the switches are frequent), 0.05 s from rest: the
    literal law's error against the event solution halves with its step (first order: a relay
    sampled at h switches up to h late) and is a few 1e-7 rad at h = 0.5 us."""
    model, law = _setup(1.435)
    dt, n, w, a = 1e-4, 500, 129.0, 0.01
    sim = ContinuousSMC(model, law, dt, substeps=8)
    sim.start_point(w, a)
    exact = np.empty(n)
    for k in range(n):
        exact[k] = sim.theta_a
        sim.advance()
    assert sim.events > 5
    err = [float(np.max(np.abs(_literal(model, law, w, a, h, dt, n) - exact))) for h in (1e-6, 5e-7)]
    print(f"events {sim.events}; max |literal - exact|: h 1 us {err[0]:.3g} rad, h 0.5 us {err[1]:.3g} rad")
    assert 1.6 < err[0] / err[1] < 2.5
    assert err[1] < 1e-4 * a


def test_halving_the_event_grid_moves_nothing():
    model, law = _setup(1.435)
    plan = SweepPlan(dt_s=1e-4, frequencies_rad_s=(129.0, 201.0), amplitude=0.01, injection="reference",
                     refine=False, settle_periods=2.0, settle_s=0.02, measure_periods=3, max_settle_s=1.0)
    got = []
    for sub in (4, 8):
        res, sim = sweep_continuous(model, law, plan, substeps=sub)
        assert res.status == "complete", res.reason
        got.append(np.array([(p.gain_db, p.phase_deg) for p in res.points]))
    print("substeps 4 vs 8:", got[0].tolist(), got[1].tolist())
    assert np.max(np.abs(got[0][:, 0] - got[1][:, 0])) < 1e-3
    assert np.max(np.abs(got[0][:, 1] - got[1][:, 1])) < 1e-2


def test_it_slides_and_tracks_where_the_sliding_condition_holds():
    """A light load (ratio 0.01): the apparent inertia stays inside [J_a, J_a + J_L] and the
    solution slides on s = 0 most of the time; tracking is then exact to 1e-3 dB."""
    model, law = _setup(0.01)
    plan = SweepPlan(dt_s=1e-4, frequencies_rad_s=(20.0,), amplitude=0.01, injection="reference", refine=False,
                     settle_periods=2.0, settle_s=0.02, measure_periods=3)
    res, sim = sweep_continuous(model, law, plan, substeps=4)
    assert res.status == "complete"
    assert sim.slide_time_s / sim.time_s > 0.5
    assert abs(res.points[0].gain_db) < 1e-3 and abs(res.points[0].phase_deg) < 1e-2


def test_refuses_what_it_cannot_solve():
    from torsion.errors import LawError
    p = params_mod.load("lofaro2008")
    with pytest.raises(LawError, match="torque"):
        ContinuousSMC(ChainModel(p, "voltage"), SMCLaw(0.0023, 0.0056), 1e-4)


# --- the compiled solution against the interpreted one it replaced (tests/core/laws/_smc_continuous_reference.py)
def _table4_point(ratio):
    """(model, law, the row's w_ar and w_r of the model) for a Table 4 row."""
    model, law = _setup(ratio)
    return model, law, model.w_ar_rad_s, model.w_r_rad_s


@pytest.mark.parametrize("ratio", [2, 1.435, 0.5])
def test_compiled_samples_and_switch_times_equal_the_interpreted_solution(ratio):
    """From rest at TR (w_ar, where the switches are frequent), 0.3 s: th_a and the torque at every
    sample within 1e-9 of their largest value, the same switches at the same times to 1e-12 s
    relative, the same time sliding."""
    import _smc_continuous_reference as ref
    model, law, war, _ = _table4_point(ratio)
    n, a = 3000, 0.01
    new, old = ContinuousSMC(model, law, 1e-4, 4, record_switches=10_000), ref.ContinuousSMC(model, law, 1e-4, 4)
    new.start_point(war, a)
    old.start_point(war, a)
    y, u = new.block(n)
    y0, u0 = old.block(n)
    t, t0 = new.switch_times_s, np.array(old.switch_log)
    print(f"ratio {ratio}: {new.events} switches; max |dy| {np.max(np.abs(y - y0)):.3g} rad, |du| "
          f"{np.max(np.abs(u - u0)):.3g}, switch times {np.max(np.abs(t - t0) / t0):.3g} relative")
    assert new.events == old.events > 20
    assert np.max(np.abs(y - y0)) <= 1e-9 * np.max(np.abs(y0))
    assert np.max(np.abs(u - u0)) <= 1e-9 * np.max(np.abs(u0))
    assert np.max(np.abs(t - t0) / t0) <= 1e-12
    assert new.slide_time_s == pytest.approx(old.slide_time_s, rel=1e-9, abs=1e-15)
    assert new.time_s == pytest.approx(old.time_s, rel=1e-12)


@pytest.mark.parametrize("ratio", [2, 1.435, 0.5])
def test_compiled_sweep_equals_the_interpreted_sweep(ratio):
    """A short sweep of each Table 4 row (asymptote, band, w_ar, w_r; adaptive settling, short
    windows so the interpreted reference stays fast): the compiled solution fed in blocks gives each
    point's response to 1e-9 relative, after the same settling."""
    import _smc_continuous_reference as ref
    model, law, war, wr = _table4_point(ratio)
    plan = SweepPlan(dt_s=1e-4, frequencies_rad_s=(0.1 * war, 0.5 * war, war, wr), amplitude=0.01,
                     injection="reference", refine=False, settle_periods=2.0, settle_s=0.02, measure_periods=3,
                     max_settle_s=0.3, settle_tol=1e-5, output_limit=100.0)
    res, sim = sweep_continuous(model, law, plan, substeps=4)
    res0, sim0 = ref.sweep_reference(model, law, plan, substeps=4)
    assert res.status == res0.status == "complete"
    g, g0 = (np.array([p.estimate.response for p in r.points]) for r in (res, res0))
    print(f"ratio {ratio}: {sim.events} switches, settling {[p.spec.settle_samples for p in res.points]}; "
          f"max |G - G_ref| / |G_ref| {np.max(np.abs(g - g0) / np.abs(g0)):.3g}")
    assert [p.spec.settle_samples for p in res.points] == [p.spec.settle_samples for p in res0.points]
    assert np.max(np.abs(g - g0) / np.abs(g0)) <= 1e-9
    assert sim.events == sim0.events
    assert sim.time_s == pytest.approx(sim0.time_s, rel=1e-12)


def test_uncompiled_run_is_the_compiled_one():
    """TORSION_NUMBA=0 runs the same functions as plain Python: the same samples (to rounding)."""
    import subprocess
    import sys
    code = ("import numpy as np, sys; from torsion import params as P; from torsion.model import ChainModel; "
            "from torsion.laws.smc import SMCLaw; from torsion.laws.smc_continuous import ContinuousSMC; "
            "p = P.load('lofaro2008-jl0.0033'); "
            "s = ContinuousSMC(ChainModel(p, 'torque'), SMCLaw(p.inertias[0], sum(p.inertias), 0.3, 30000.0), "
            "1e-4, 4); s.start_point(129.0, 0.01); y, u = s.block(400); "
            "np.save(sys.argv[1], np.concatenate([y, u, [s.events]]))")
    import os
    import tempfile
    with tempfile.TemporaryDirectory() as d:
        got = []
        for flag in ("0", "1"):
            f = os.path.join(d, f"n{flag}.npy")
            subprocess.run([sys.executable, "-c", code, f], check=True, timeout=600,
                           env={**os.environ, "TORSION_NUMBA": flag})
            got.append(np.load(f))
    plain, compiled = got
    assert plain[-1] == compiled[-1] >= 3
    assert np.max(np.abs(plain - compiled)) <= 1e-12 * np.max(np.abs(compiled))
