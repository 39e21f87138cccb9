"""Encoder geometry, 24-bit unwrapping and the velocity/acceleration estimator."""
import math

import numpy as np
import pytest

from torsion.rig.ad4 import COUNTER_MODULUS
from torsion.rig.encoder import LOAD_GEOMETRY, MOTOR_GEOMETRY, EncoderGeometry, PolyEstimator, Unwrapper
from torsion.rig.errors import RigConfigError


def test_geometry_counts_per_rad_with_gearbox():
    # 4 x 1024 counts per armature turn, 6.75 armature turns per actuator turn
    assert MOTOR_GEOMETRY.counts_per_rad == pytest.approx(4 * 1024 * 6.75 / (2 * math.pi), rel=1e-12)
    assert LOAD_GEOMETRY.counts_per_rad == pytest.approx(10000 / (2 * math.pi), rel=1e-12)
    assert MOTOR_GEOMETRY.counts(2 * math.pi + 0.5 * MOTOR_GEOMETRY.rad_per_count) == 27648  # one turn, mid-count
    assert MOTOR_GEOMETRY.counts(-1e-9) == -1          # floor: quantization is one-sided
    assert MOTOR_GEOMETRY.angle_rad(27648) == pytest.approx(2 * math.pi, rel=1e-12)


def test_bad_geometry_rejected():
    with pytest.raises(RigConfigError, match="geometry"):
        EncoderGeometry(cpr=0)


@pytest.mark.parametrize("speed_counts_per_read", [1, 1000, 3_000_000, -3_000_000, (1 << 23) - 1, -(1 << 23)])
def test_unwrap_constant_speed_across_many_wraps(speed_counts_per_read):
    u = Unwrapper()
    start = COUNTER_MODULUS - 5
    for k in range(200):
        true = start + k * speed_counts_per_read
        got = u.update(true % COUNTER_MODULUS)
    # the first read maps to the signed range: start -> -5
    assert got == -5 + 199 * speed_counts_per_read


def test_unwrap_rejects_implausible_delta_and_keeps_state():
    u = Unwrapper(max_delta=100)
    assert u.update(10) == 10
    assert u.update(50) == 50
    assert u.update(5000) is None and u.rejected == 1
    assert u.update(120) == 120


def test_estimator_exact_for_constant_acceleration_non_uniform_times():
    est = PolyEstimator(5)
    rng = np.random.default_rng(1)
    t = np.cumsum(0.005 + 0.002 * rng.random(20))
    x0, v0, a = 0.3, -2.0, 7.0
    for tk in t:
        v, acc = est.update(tk, x0 + v0 * tk + 0.5 * a * tk * tk)
    assert v == pytest.approx(v0 + a * t[-1], abs=1e-9)
    assert acc == pytest.approx(a, abs=1e-6)


def test_estimator_sine_error_matches_documented_bound():
    # w T = 0.1: documented velocity gain +1.4 %, phase -0.13 deg
    T, w = 0.005, 20.0
    est = PolyEstimator(5)
    t = np.arange(400) * T
    v = np.array([est.update(tk, math.sin(w * tk))[0] for tk in t])[50:]
    true = w * np.cos(w * t[50:])
    A = np.column_stack([np.cos(w * t[50:]), np.sin(w * t[50:])])
    c, *_ = np.linalg.lstsq(A, v, rcond=None)
    gain = math.hypot(*c) / w
    phase = math.degrees(math.atan2(-c[1], c[0]))
    assert gain == pytest.approx(1.014, abs=0.002)
    assert abs(phase) < 0.3
    assert np.max(np.abs(v - true)) < 0.03 * w


def test_estimator_window_validation():
    with pytest.raises(RigConfigError, match="window"):
        PolyEstimator(1)
