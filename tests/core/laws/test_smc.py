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
    """At dt -> 0 the sampled law is u = u_hat - Q sat(s/phi) with the SPEC formulas (eta + F)."""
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
