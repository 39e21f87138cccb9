"""Sliding-mode control: tracking inside the boundary layer, 10 kHz stability, and the law's algebra."""
import math

import numpy as np
import pytest

from torsion import params as params_mod
from torsion.errors import LawError
from torsion.laws import Measurement, Reference, build_law
from torsion.laws.simulate import simulate
from torsion.laws.smc import SMCLaw
from torsion.laws.trajectory import Trajectory
from torsion.model import ChainModel

BASE = params_mod.load("lofaro2008")
DT = 1e-4   # the thesis' 10 kHz loop


def _plant(ratio):
    return BASE.replace(inertias=(0.0023, 0.0023 * ratio))


@pytest.mark.parametrize("ratio", [0.5, 1.435, 2.0])
def test_tracks_a_sine_inside_the_boundary_layer(ratio, capsys):
    p = _plant(ratio)
    law = build_law({"law": "smc", "params": "lofaro2008", "j_max": 0.0023 * (1 + ratio)})
    traj = Trajectory("sine", amplitude=0.01, w_rad_s=20.0)
    steps = 3000
    d = law.sampled(DT)
    s, phi, err = [], [], []
    mdl = ChainModel(p)
    run = simulate(mdl, _Recorder(law, s, phi), DT, steps, traj.at)
    err = run["position"][:, 0] - run["reference"]
    settled = slice(1000, steps)    # after 0.1 s
    s, phi = np.array(s)[settled], np.array(phi)[settled]
    bound = phi.max() / d.lambda_d
    with capsys.disabled():
        print(f"\n  J_L:J_a {ratio}: max|s/phi_eff| {np.max(np.abs(s) / phi):.3f}, max|error| "
              f"{np.max(np.abs(err[settled])):.3g} rad, bound phi_eff/lambda_d {bound:.3g} rad")
    assert np.all(np.abs(s) <= phi)                       # inside the boundary layer
    assert np.max(np.abs(err[settled])) <= bound          # so the error is inside its bound


class _Recorder:
    """Wraps a law to record its sliding variable and effective boundary layer per step."""

    def __init__(self, law, s, phi):
        self.law, self.s, self.phi, self.needs = law, s, phi, law.needs

    def step(self, meas, ref, dt):
        u = self.law.step(meas, ref, dt)
        self.s.append(self.law.diagnostics["s"])
        self.phi.append(self.law.diagnostics["phi_eff"])
        return u


@pytest.mark.parametrize("ratio", [0.5, 1.435, 2.0])
def test_stable_at_10_khz(ratio):
    """lambda dt = 3: the bare continuous law would be unstable (its velocity term alone moves the
    actuator 4.7x its velocity error per sample); the sampled form stays bounded for 2 s of a sine
    between w_ar and w_r, where the coupler torque is the largest unmodelled term."""
    law = build_law({"law": "smc", "j_max": 0.0023 * (1 + ratio)})
    run = simulate(ChainModel(_plant(ratio)), law, DT, 20000, Trajectory("sine", amplitude=0.01, w_rad_s=150.0).at)
    err = run["position"][:, 0] - run["reference"]
    assert np.all(np.isfinite(run["command"])) and len(run["command"]) == 20000
    early, late = np.max(np.abs(err[5000:10000])), np.max(np.abs(err[15000:]))
    assert late <= 1.05 * early            # no growth
    assert late < 0.1 * 0.01               # error below 10 % of the amplitude
    assert np.max(np.abs(run["command"][500:])) < 20.0   # after the first 50 ms (initial s = -1.5 rad/s kick)


def test_continuous_limit_is_the_spec_law():
    """At dt -> 0 the sampled law is u = u_hat - Q sat(s/phi) with the formulas of docs/laws.md (eta + F)."""
    law = SMCLaw(0.0023, 0.0056, eta=0.3, lam=30000.0, phi=2.0, damping=0.01)
    meas = Measurement.of([0.01, 0.0], [0.5, 0.0])
    ref = Reference(0.0100001, 0.49, 3.0)
    u = law.step(meas, ref, 1e-12)
    jh, beta = math.sqrt(0.0023 * 0.0056), math.sqrt(0.0056 / 0.0023)
    r_min, r_max = 0.01 / 0.0056, 0.01 / 0.0023
    f_hat, F = -0.5 * (r_min + r_max) * 0.5, abs(r_max - r_min) * 0.5
    ev, e = 0.5 - 0.49, 0.01 - 0.0100001
    s = ev + 30000.0 * e
    u_hat = jh * (3.0 - f_hat - 30000.0 * ev)
    Q = jh * beta * (0.3 + F) + (beta - 1) * abs(u_hat)
    assert u == pytest.approx(u_hat - Q * max(-1, min(1, s / 2.0)), rel=1e-6)


def test_unsampleable_bounds_are_rejected():
    law = SMCLaw(0.001, 1.0, lam=30000.0)   # beta = 31.6
    with pytest.raises(LawError, match="cannot be sampled stably"):
        law.step(Measurement.of([0.0, 0.0]), Reference(), 1e-4)


#: Table 4 (eta 0.3, lambda 30000): ratio -> (TR mag change dB, TR phase change deg, closed-loop dB separation)
TABLE4 = {2.0: (24.652, 130.840, 0.0), 1.435: (10.200, 23.770, 0.0), 0.5: (0.012, 1.815, 0.0)}


def _sinestream(ratio, ws, amplitude=0.01):
    """th_a / x_d by lock-in over whole periods after settling, simulated lockstep at 10 kHz."""
    p = _plant(ratio)
    mdl = ChainModel(p)
    out = []
    for w in ws:
        law = build_law({"law": "smc", "j_max": 0.0023 * (1 + ratio)})
        per = 2 * np.pi / w
        nper = max(3, int(np.ceil(0.1 / per)))
        n = int(round((max(0.1, 5 * per) + nper * per) / DT))
        run = simulate(mdl, law, DT, n, Trajectory("sine", amplitude, w).at)
        sel = run["t_s"] >= run["t_s"][-1] - nper * per
        e = np.exp(-1j * w * run["t_s"][sel])
        out.append((run["position"][sel, 0] @ e) / (run["reference"][sel] @ e))
    return np.array(out)


def test_table4_closed_loop_response(capsys):
    """Closed-loop th_a / x_d around TR (0.01 rad sines, 12 points over [w_ar/2, 2 w_r]) against Table 4.
    The sampled law tracks far better than the thesis reports at ratios 2 and 1.435 (its Simulink sign()
    law at lambda dt = 3); asserted: tracking within 3 dB / 20 deg and a closed-loop separation near 0."""
    rows = {}
    for ratio in TABLE4:
        mdl = ChainModel(_plant(ratio))
        ws = np.geomspace(mdl.w_ar_rad_s / 2, 2 * mdl.w_r_rad_s, 12)
        G = _sinestream(ratio, ws)
        db, ph = 20 * np.log10(np.abs(G)), np.degrees(np.angle(G))
        rows[ratio] = (db.max() - db.min(), ph.max() - ph.min(), abs(db[0] - db[-1]))
    with capsys.disabled():
        print("\n  ratio  TR mag pp dB (thesis)  TR phase pp deg (thesis)  CL separation dB (thesis)")
        for r, (m, p, s) in rows.items():
            t = TABLE4[r]
            print(f"  {r:6g}  {m:6.2f} ({t[0]:6.3f})        {p:6.2f} ({t[1]:7.3f})           {s:5.2f} ({t[2]:.0f})")
    for m, p, s in rows.values():
        assert m < 3.0 and p < 20.0 and s < 1.0
