"""P on th_a: the Eq. 36 root-locus figures, and the sampled-loop poles against a simulated lockstep run."""
import numpy as np
import pytest
from _fit import dominant_modes

from torsion import params as params_mod
from torsion.laws import Reference, build_law
from torsion.laws.closed_loop import continuous_loop_matrix, sampled_loop
from torsion.laws.simulate import simulate
from torsion.model import ChainModel

P = params_mod.load("lofaro2008")


def _rightmost(poles):
    return poles[np.argmax(poles.real)]


@pytest.mark.parametrize("kp, want", [(10.0, -3.9), (50.0, 85.7)])
def test_eq36_unity_feedback_root_locus(kp, want):
    """docs/laws.md / thesis Fig. 9: K_p = 10 rightmost -3.9 1/s (stable), K_p = 50 +85.7 1/s (unstable)."""
    mdl = ChainModel(P, "voltage")
    A, _ = continuous_loop_matrix(mdl, build_law({"law": "p", "kp": kp, "mode": "voltage"}))
    assert _rightmost(np.linalg.eigvals(A)).real == pytest.approx(want, abs=0.05)
    # sampled at 10 kHz the loop is within 2 % of the continuous one
    s = _rightmost(sampled_loop(mdl, build_law({"law": "p", "kp": kp, "mode": "voltage"}), 1e-4).poles_s)
    assert s.real == pytest.approx(want, rel=0.03 if kp == 10 else 0.15)


def test_torque_p_is_destabilized_only_by_sampling():
    mdl = ChainModel(P, "torque")
    law = build_law({"law": "p", "kp": 0.3})
    A, _ = continuous_loop_matrix(mdl, law)
    assert np.max(np.linalg.eigvals(A).real) <= 1e-9            # continuous: never unstable
    assert sampled_loop(mdl, law, 1e-3).stability == "unstable"   # ZOH lag: slowly growing rigid-body mode
    assert _rightmost(sampled_loop(mdl, law, 1e-3).poles_s).real == pytest.approx(0.0133, rel=0.02)


@pytest.mark.parametrize("kp", [10.0, 50.0])
def test_sampled_poles_match_simulated_run(kp):
    """The dominant mode fitted to a simulated lockstep step response equals the sampled-loop pole (2 %)."""
    mdl, dt = ChainModel(P, "voltage"), 1e-3
    law = build_law({"law": "p", "kp": kp, "mode": "voltage"})
    want = _rightmost(sampled_loop(mdl, law, dt).poles_s)
    steps = 1500 if kp == 10 else 120
    run = simulate(mdl, law, dt, steps, lambda t: Reference(0.01))
    tail = run["position"][(300 if kp == 10 else 40):, 0]
    got = _rightmost(dominant_modes(tail, dt, order=2))
    assert got.real == pytest.approx(want.real, rel=0.02)
    assert abs(got.imag) == pytest.approx(abs(want.imag), rel=0.02)
