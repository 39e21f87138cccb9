"""Sweep plans: grids, snapping to whole periods, and rejection of bad plans with clear messages."""
import math

import numpy as np
import pytest

from torsion.fr import PlanError, SweepPlan, plan_from_mapping


def test_log_grid_ends_and_density():
    plan = SweepPlan(dt_s=1e-3, w_min_rad_s=20.0, w_max_rad_s=1000.0, points_per_decade=20)
    w = plan.grid()
    assert w[0] == pytest.approx(20.0) and w[-1] == pytest.approx(1000.0)
    # log10(50) = 1.699 decades at 20/decade -> 35 intervals, constant ratio
    assert w.size == 35
    np.testing.assert_allclose(np.diff(np.log10(w)), math.log10(50) / 34, rtol=1e-12)


@pytest.mark.parametrize("w", [20.0, 129.1, 201.44, 777.7, 1000.0])
def test_snap_gives_whole_periods_in_whole_samples(w):
    plan = SweepPlan(dt_s=1e-3)
    ws, periods, n = plan.snap(w)
    # N dt w = 2 pi P exactly, and the snap moves w by less than half a sample per window
    assert n * 1e-3 * ws == pytest.approx(2 * math.pi * periods, rel=1e-12)
    assert abs(ws / w - 1) <= 0.5 / n + 1e-12
    assert periods >= plan.measure_periods


def test_snap_with_tolerance():
    plan = SweepPlan(dt_s=1e-3, snap_tol=1e-4)
    ws, periods, n = plan.snap(201.44, 1e-4)
    assert abs(ws / 201.44 - 1) <= 1e-4


def test_amplitude_schedule_log_log():
    plan = SweepPlan(dt_s=1e-3, amplitude_schedule=((10.0, 1.0), (1000.0, 0.01)))
    assert plan.amplitude_at(100.0) == pytest.approx(0.1, rel=1e-12)   # log-log midpoint
    assert plan.amplitude_at(1.0) == pytest.approx(1.0)                # held beyond the ends
    assert plan.amplitude_at(2000.0) == pytest.approx(0.01)


@pytest.mark.parametrize("kwargs, match", [
    (dict(w_min_rad_s=500.0, w_max_rad_s=100.0), r"w_min_rad_s < w_max_rad_s.*500.*100"),
    (dict(w_min_rad_s=100.0, w_max_rad_s=100.0), r"w_min_rad_s < w_max_rad_s"),
    (dict(w_max_rad_s=4000.0), r"Nyquist.*3141.59"),
    (dict(frequencies_rad_s=(10.0, 3200.0)), r"frequencies_rad_s\[1\].*Nyquist"),
    (dict(amplitude=0.0), r"amplitude.*zero"),
    (dict(amplitude_schedule=((10.0, 1.0), (100.0, 0.0))), r"amplitude_schedule\[1\].*zero"),
    (dict(amplitude=-1.0), r"amplitude.*> 0"),
    (dict(measure_periods=0), r"measure_periods.*>= 1"),
    (dict(injection="torque"), r"injection.*plant_input"),
    (dict(points_per_decade=0), r"points_per_decade.*> 0"),
    (dict(settle_s=float("nan")), r"settle_s.*finite"),
    (dict(dt_s=0.0), r"dt_s.*> 0"),
    # the elements of the lists go through the same one number check (torsion.checks.number)
    (dict(frequencies_rad_s=(10.0, "fast")), r"^plan field 'frequencies_rad_s\[1\]' must be a number, got 'fast'$"),
    (dict(frequencies_rad_s=(10.0, -5.0)), r"^plan field 'frequencies_rad_s\[1\]' must be > 0, got -5.0$"),
    (dict(amplitude_schedule=((10.0, 1.0), (float("nan"), 0.5))), r"amplitude_schedule\[1\] w_rad_s' must be finite"),
])
def test_bad_plans_rejected(kwargs, match):
    args = dict(dt_s=1e-3)
    args.update(kwargs)
    with pytest.raises(PlanError, match=match):
        SweepPlan(**args)


def test_plan_error_is_a_value_error():
    with pytest.raises(ValueError):
        SweepPlan(dt_s=1e-3, amplitude=0.0)


def test_plan_from_mapping_rejects_unknown_and_takes_flat_schedule():
    with pytest.raises(PlanError, match="unknown plan field.*w_min"):
        plan_from_mapping({"dt_s": 1e-3, "w_min": 10.0})
    plan = plan_from_mapping({"dt_s": 1e-3, "amplitude_schedule": [10.0, 1.0, 100.0, 0.5]})
    assert plan.amplitude_schedule == ((10.0, 1.0), (100.0, 0.5))


def test_near_nyquist_warns():
    with pytest.warns(UserWarning, match="half the Nyquist"):
        SweepPlan(dt_s=1e-3, w_min_rad_s=100.0, w_max_rad_s=2000.0)


def test_plan_takes_float_literals_and_refuses_other_strings():
    """The one number check (torsion.checks): a float literal (YAML 1.1 reads 1e-3 as a string) is the number."""
    assert SweepPlan(dt_s="1e-3").dt_s == 1e-3
    assert SweepPlan(dt_s="1e-3").points() == SweepPlan(dt_s=1e-3).points()
    with pytest.raises(PlanError, match=r"^plan field 'settle_s' must be a number, got 'long'$"):
        SweepPlan(dt_s=1e-3, settle_s="long")
    with pytest.raises(PlanError, match=r"^plan field 'settle_s' must be a number, got True$"):
        SweepPlan(dt_s=1e-3, settle_s=True)
