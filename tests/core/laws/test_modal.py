"""Whalley & Ebrahimi modal output feedback: the paper's example and random chains,
checked on the eigenvalues of the closed-loop matrix (not on the gains)."""
import numpy as np
import pytest

from torsion import params as params_mod
from torsion.errors import LawError
from torsion.laws import Measurement, Reference
from torsion.laws.modal import closed_loop_matrix, design_modal
from torsion.laws.simulate import simulate
from torsion.model import ChainModel


def _match(got: np.ndarray, want: np.ndarray) -> float:
    """Largest relative distance from each wanted eigenvalue to its nearest obtained one (one-to-one)."""
    got = list(got)
    worst = 0.0
    for w in sorted(want, key=lambda z: (z.imag, z.real)):
        i = int(np.argmin([abs(g - w) for g in got]))
        worst = max(worst, abs(got[i] - w) / abs(w))
        got.pop(i)
    return worst


def test_whalley_example_gains_and_poles():
    d = design_modal(params_mod.load("whalley2000"), [-1.0, -3.0], 0.5)
    np.testing.assert_allclose(d.H, [2.0, 1.0], rtol=1e-12)   # docs/misprints.md: the paper prints (2.0, -1.0)
    assert d.input_gain == pytest.approx(100.0)               # k_bar = J_1 (monic K = e_1)
    np.testing.assert_allclose(d.damping, [100.0, 100.0])     # c_k = 2 D J_k, the example's brakes
    assert d.drive_damping == pytest.approx(0.0, abs=1e-12)   # already in the plant
    np.testing.assert_allclose(d.damping_deficit, [0.0], atol=1e-12)
    want = np.concatenate([np.roots([1, 1, 3]), np.roots([1, 1, 1])])
    assert _match(d.closed_loop_eigenvalues, want) < 1e-9
    wd = sorted(abs(d.closed_loop_eigenvalues.imag))[::2]
    np.testing.assert_allclose(wd, [0.866, 1.658], atol=5e-4)  # the paper's damped frequencies


def test_whalley_example_transfer_functions():
    """th_1 = r/(s^2+s+3) and th_2 = r/((s^2+s+3)(s^2+s+1)): DC gains 1/3 and 1/3, from a lockstep run."""
    p = params_mod.load("whalley2000")
    law = design_modal(p, [-1.0, -3.0], 0.5).law()
    run = simulate(ChainModel(p), law, 0.01, 4000, lambda t: Reference(1.0))
    np.testing.assert_allclose(run["position"][-1], [1 / 3, 1 / 3], rtol=1e-3)


@pytest.mark.parametrize("m", [3, 4, 5, 6])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_chains_place_every_eigenvalue(m, seed):
    rng = np.random.default_rng(100 * m + seed)
    J = rng.uniform(0.5, 2.0, m)
    k = rng.uniform(0.5, 2.0, m - 1)
    D = rng.uniform(0.2, 1.0)
    base = params_mod.from_mapping({
        "units": "SI", "inertias": J.tolist(),
        "couplers": [{"stiffness": float(v), "damping": 0.0} for v in k],
        "damping": (2 * D * J).tolist(),
    })
    wn = np.sort(rng.uniform(0.3, 3.0, m))
    while np.min(np.diff(wn)) < 0.05:
        wn = np.sort(rng.uniform(0.3, 3.0, m))
    gamma = -(wn ** 2)
    d = design_modal(base, gamma, D)
    ev = np.linalg.eigvals(closed_loop_matrix(base, d.H, d.input_gain, d.drive_damping))
    want = np.concatenate([np.roots([1, 2 * D, -g]) for g in gamma])
    assert _match(ev, want) < 1e-6


def test_design_reports_damping_the_plant_lacks():
    p = params_mod.load("lofaro2008").to_si()
    d = design_modal(p, [-100.0 ** 2, -300.0 ** 2], 5.0)
    assert d.damping_deficit[0] == pytest.approx(2 * 5.0 * p.inertias[1] - p.damping[1])
    assert d.drive_damping == pytest.approx(2 * 5.0 * p.inertias[0] - p.damping[0])


@pytest.mark.parametrize("gamma, match", [([-1.0], "must list 2"), ([1.0, -3.0], "negative"),
                                          ([-1.0, -1.0], "distinct")])
def test_bad_gamma(gamma, match):
    with pytest.raises(LawError, match=match):
        design_modal(params_mod.load("whalley2000"), gamma, 0.5)


def test_law_applies_gains():
    d = design_modal(params_mod.load("whalley2000"), [-1.0, -3.0], 0.5)
    u = d.law().step(Measurement.of([0.1, 0.2], [0.5, 0.0]), Reference(1.0), 0.01)
    assert u == pytest.approx(100.0 * (1.0 - (2.0 * 0.1 + 1.0 * 0.2)), rel=1e-12)
