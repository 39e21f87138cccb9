"""Multisine H1 cross-check against the stepped sine."""
import numpy as np
from fr_fixtures import lofaro, open_loop_sweep  # noqa: F401 (fixtures)

from torsion.fr import SweepPlan, gains_for
from torsion.fr.broadband import h1_estimate, multisine, simulate_multisine
from torsion.fr.simulate import simulate_sweep

DT_S = 1e-3


def test_h1_agrees_with_stepped_sine_where_coherent(lofaro):
    p, model = lofaro
    loop = gains_for(p, 20.0)
    ms = multisine(DT_S, 4096, 20.0, 1000.0, 60, 0.2, bin_multiple=4)
    u, y = simulate_multisine(model, ms, loop=loop, settle_periods=1, measure_periods=3)
    h = h1_estimate(u, y, ms)
    plan = SweepPlan(dt_s=DT_S, frequencies_rad_s=tuple(h["w_rad_s"]), amplitude=0.05, refine=False,
                     snap_tol=1e-9, measure_periods=1)
    res, _ = simulate_sweep(model, plan, loop=loop)
    a = res.arrays()
    np.testing.assert_allclose(a["w_rad_s"], h["w_rad_s"], rtol=1e-9)   # same frequencies
    ok = h["coherence"] > 0.99
    assert ok.sum() >= 0.9 * ok.size
    assert np.max(np.abs(h["gain_db"][ok] - a["gain_db"][ok])) < 0.5
    dph = (h["phase_deg"][ok] - a["phase_deg"][ok] + 180) % 360 - 180
    assert np.max(np.abs(dph)) < 3.0


def test_coherence_drops_when_not_settled(lofaro):
    """No settling period: the start-up transient is in the data and coherence says so."""
    p, model = lofaro
    ms = multisine(DT_S, 1024, 20.0, 1000.0, 30, 0.2)
    u, y = simulate_multisine(model, ms, loop=gains_for(p, 5.0), settle_periods=0, measure_periods=3)
    h = h1_estimate(u, y, ms)
    assert h["coherence"].min() < 0.99
