"""Open-loop stepped sine of lofaro2008 th_a/T against the analytic ZOH model."""
import math

import numpy as np
import pytest
from fr_fixtures import lofaro, open_loop_sweep  # noqa: F401 (fixtures)

from torsion.fr import SweepPlan
from torsion.fr.compare import compare, model_response
from torsion.fr.simulate import simulate_sweep

DT_S = 1e-3


def _errors(result, model):
    a = result.arrays()
    c = compare(a["w_rad_s"], a["gain_db"], a["phase_deg"], model_response(model, a["w_rad_s"], dt_s=DT_S))
    return a["w_rad_s"], c["gain_error_db"], c["phase_error_deg"]


def test_sweep_completes_over_whole_range(open_loop_sweep):
    plan, result, _ = open_loop_sweep
    assert result.status == "complete", result.reason
    w = result.arrays()["w_rad_s"]
    assert w.min() == pytest.approx(20.0, rel=0.01) and w.max() == pytest.approx(1000.0, rel=0.01)
    assert len(result.points) >= plan.grid().size


def test_matches_zoh_model_within_0p1_db_and_1_deg(open_loop_sweep, lofaro):
    _, result, _ = open_loop_sweep
    w, dg, dp = _errors(result, lofaro[1])
    away = np.abs(w / lofaro[1].w_ar_rad_s - 1) > 0.01
    assert away.sum() >= 30
    assert np.max(np.abs(dg[away])) < 0.1
    assert np.max(np.abs(dp[away])) < 1.0


def test_near_anti_resonance(open_loop_sweep, lofaro):
    """Within 1 % of w_ar the output is ~64 dB below the peak, so what is left of
    the previous point's transient weighs 1600 x more; adaptive settling (the
    last two periods must agree to settle_tol) keeps even these points close.
    The issue exempts them from 0.1 dB / 1 deg; we hold them to 0.5 dB / 3 deg."""
    _, result, _ = open_loop_sweep
    w, dg, dp = _errors(result, lofaro[1])
    near = np.abs(w / lofaro[1].w_ar_rad_s - 1) <= 0.01
    assert near.sum() >= 3       # the refinement puts points there
    assert np.max(np.abs(dg[near])) < 0.5
    assert np.max(np.abs(dp[near])) < 3.0


def test_resonance_and_anti_resonance_located(open_loop_sweep):
    _, result, _ = open_loop_sweep
    # docs/model.md: w_ar = 129.10, w_r = 201.44 rad/s; required within 0.2 %
    assert result.w_ar_rad_s == pytest.approx(129.10, rel=2e-3)
    assert result.w_r_rad_s == pytest.approx(201.44, rel=2e-3)
    # the refinement's final bracket is narrower than refine_tol (0.1 %)
    for ext in (result.peak, result.dip):
        lo, hi = ext.bracket_rad_s
        assert hi / lo - 1 < 1e-3 and lo <= ext.w_rad_s <= hi


def test_peak_to_dip(open_loop_sweep):
    _, result, _ = open_loop_sweep
    assert result.peak_to_dip_db == pytest.approx(64.17, abs=0.5)
    assert result.peak.gain_db == pytest.approx(-9.25, abs=0.1)
    assert result.dip.gain_db == pytest.approx(-73.42, abs=0.3)


def test_quality_figures_reported(open_loop_sweep):
    _, result, _ = open_loop_sweep
    a = result.arrays()
    assert np.all(a["coherence"] > 0.999)
    assert np.all(a["quality_db"] > 20.0)
    assert np.all(a["thd"] < 1e-3)      # linear plant: no harmonics


def test_weak_loop_is_what_keeps_open_loop_unbiased(lofaro):
    """Without the analyzer's stabilizing loop the double integrator's drift
    (a position ramp) leaks into the lock-in; with it, G = Y/U is exact."""
    from torsion.fr import gains_for
    p, model = lofaro
    plan = SweepPlan(dt_s=DT_S, frequencies_rad_s=(20.0, 40.0, 80.0, 300.0), amplitude=0.05, refine=False,
                     settle_tol=0.0)
    free, _ = simulate_sweep(model, plan, loop=None)
    _, dg_free, _ = _errors(free, model)
    held, _ = simulate_sweep(model, plan, loop=gains_for(p, 20.0))
    _, dg_held, dp_held = _errors(held, model)
    assert np.max(np.abs(dg_free)) > 1.0                 # biased by the ramp
    assert np.max(np.abs(dg_held)) < 0.01 and np.max(np.abs(dp_held)) < 0.1


def test_continuous_model_differs_near_nyquist_zoh_does_not(open_loop_sweep, lofaro):
    """The measured response is the ZOH one: at 1000 rad/s with dt = 1 ms the
    continuous G(jw) is off by the hold's half-sample delay (~28.6 deg)."""
    _, result, _ = open_loop_sweep
    a = result.arrays()
    top = a["w_rad_s"].argmax()
    cont = model_response(lofaro[1], a["w_rad_s"][top:top + 1])
    c = compare(a["w_rad_s"][top:top + 1], a["gain_db"][top:top + 1], a["phase_deg"][top:top + 1], cont)
    half_sample_deg = math.degrees(a["w_rad_s"][top] * DT_S / 2)
    assert abs(c["phase_error_deg"][0] + half_sample_deg) < 2.0
