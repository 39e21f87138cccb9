"""The lock-in estimator on synthetic signals with known answers."""
import math

import numpy as np
import pytest

from torsion.fr import EstimateError, estimate_point
from torsion.fr.lockin import unwrap_deg

DT = 1e-3


def _window(w, periods):
    n = int(round(2 * math.pi * periods / (w * DT)))
    w = 2 * math.pi * periods / (n * DT)
    return w, np.arange(n) * DT


def test_exact_gain_phase_with_offset_and_harmonics():
    w, t = _window(150.0, 8)
    u = 2.0 * np.sin(w * t) + 5.0                      # offset is orthogonal over whole periods
    y = 0.5 * np.sin(w * t - math.radians(30)) + 0.05 * np.sin(3 * w * t) - 7.0
    e = estimate_point(u, y, w, DT, 8)
    assert e.gain_db == pytest.approx(20 * math.log10(0.25), abs=1e-9)
    assert e.phase_deg == pytest.approx(-30.0, abs=1e-9)
    assert e.thd == pytest.approx(0.1, rel=1e-9)        # 0.05 / 0.5 third harmonic
    # residual = the harmonic: ratio rms(0.5)/rms(0.05) = 20 dB
    assert e.quality_db == pytest.approx(20.0, abs=1e-6)
    assert e.coherence == pytest.approx(1.0, abs=1e-6)   # harmonics leak slightly into per-period fits


def test_coherence_drops_with_a_drifting_gain():
    w, t = _window(100.0, 10)
    u = np.sin(w * t)
    y = (1 + 2 * t / t[-1]) * np.sin(w * t)            # gain grows over the window: not steady state
    e = estimate_point(u, y, w, DT, 10)
    assert e.coherence < 0.99


def test_noise_lowers_quality():
    rng = np.random.default_rng(1)
    w, t = _window(100.0, 10)
    u = np.sin(w * t)
    y = np.sin(w * t) + 0.1 * rng.standard_normal(t.size)
    e = estimate_point(u, y, w, DT, 10)
    # fundamental rms 0.707 over noise rms 0.1 -> ~17 dB
    assert 14.0 < e.quality_db < 20.0
    assert abs(e.gain_db) < 0.2


@pytest.mark.parametrize("u, y, match", [
    (np.zeros(100), np.ones(100), "no fundamental"),
    (np.ones(10), np.ones(11), "equal length"),
    (np.array([1.0, np.nan, 1.0, 2.0]), np.ones(4), "non-finite"),
])
def test_estimator_errors(u, y, match):
    with pytest.raises(EstimateError, match=match):
        estimate_point(u, y, 100.0, DT, 1)


def test_unwrap_along_sweep():
    p = unwrap_deg(np.array([179.5, -170.0, 175.0, 10.0]))
    # first value near +-180 is put at -180's side; steps never exceed 180
    np.testing.assert_allclose(p, [-180.5, -170.0, -185.0, -350.0])
