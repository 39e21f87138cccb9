"""Guards: a sweep of an unstable closed loop stops, commands zero, and says where and why."""
import math

import numpy as np
import pytest
from fr_fixtures import lofaro, open_loop_sweep  # noqa: F401 (fixtures)

from torsion.fr import SweepPlan, SweepStateError
from torsion.fr.simulate import simulate_sweep
from torsion.laws.p import PLaw

DT_S = 1e-3


def _unstable_p(model):
    # Torque-driven P loop on th_a, sampled at 1 ms with the ZOH: a high gain
    # is unstable (docs/laws.md: only sampling or delay destabilizes it). Check it.
    law = PLaw(kp=400.0, mode="torque")
    d = model.discretize(DT_S)
    A = d.Ad - np.outer(d.Bd, 400.0 * model.C[0])
    assert np.max(np.abs(np.linalg.eigvals(A))) > 1.0
    return law


def test_output_limit_trips_on_unstable_loop(lofaro):
    _, model = lofaro
    plan = SweepPlan(dt_s=DT_S, w_min_rad_s=20.0, w_max_rad_s=500.0, points_per_decade=5, amplitude=0.01,
                     injection="reference", output_limit=1.0, refine=False)
    res, rec = simulate_sweep(model, plan, controller=_unstable_p(model), record=True)
    assert res.status == "aborted"
    assert "output_limit" in res.reason and f"point {res.failed_point_index}" in res.reason
    assert "rad/s" in res.reason
    # zero command from the trip on, and no more excitation
    trip = int(np.argmax(np.abs(rec.output) > 1.0))
    assert np.all(rec.command[trip:] == 0.0)
    assert rec.k[-1] == trip


def test_divergence_guard_without_limits(lofaro):
    _, model = lofaro
    plan = SweepPlan(dt_s=DT_S, w_min_rad_s=20.0, w_max_rad_s=500.0, points_per_decade=5, amplitude=0.01,
                     injection="reference", refine=False, divergence_growth=100.0)
    res, _ = simulate_sweep(model, plan, controller=_unstable_p(model))
    assert res.status == "aborted" and "diverging" in res.reason and "point 0" in res.reason


def test_command_limit_guard(lofaro):
    from torsion.fr import gains_for
    p, model = lofaro
    plan = SweepPlan(dt_s=DT_S, frequencies_rad_s=(50.0, 100.0), amplitude=1.0, command_limit=0.5, refine=False)
    res, _ = simulate_sweep(model, plan, loop=gains_for(p, 20.0))
    assert res.status == "aborted" and "command_limit" in res.reason


def test_non_finite_output_aborts():
    from torsion.fr import SweepMachine
    sm = SweepMachine(SweepPlan(dt_s=DT_S, frequencies_rad_s=(100.0,), amplitude=1.0, refine=False))
    sm.excitation(0)
    sm.feed(0, 0.0, 0.0)
    sm.excitation(1)
    sm.feed(1, 0.1, math.nan)
    assert sm.aborted and "non-finite" in sm.result.reason
    assert sm.excitation(2) == 0.0


def test_samples_must_be_consecutive():
    from torsion.fr import SweepMachine
    sm = SweepMachine(SweepPlan(dt_s=DT_S, frequencies_rad_s=(100.0,), amplitude=1.0, refine=False))
    sm.excitation(5)
    sm.feed(5, 0.0, 0.0)
    with pytest.raises(SweepStateError, match="expected 6"):
        sm.excitation(7)


def test_amplitude_scheduling_keeps_output_near_target(lofaro):
    """output_target: each point's amplitude is the target over the previous point's gain (clipped),
    so a -40 dB/dec plant is driven harder as w rises and the output stays near the target."""
    from torsion.fr import gains_for
    p, model = lofaro
    target = 1e-3
    plan = SweepPlan(dt_s=DT_S, w_min_rad_s=20.0, w_max_rad_s=100.0, points_per_decade=10, amplitude=0.01,
                     output_target=target, amplitude_max=5.0, refine=False)
    res, _ = simulate_sweep(model, plan, loop=gains_for(p, 20.0))
    out = np.array([r.estimate.output_amplitude for r in res.points])
    amp = np.array([r.spec.amplitude for r in res.points])
    assert np.all(np.diff(amp[1:]) > 0)                       # amplitude grows with the falling gain
    # the command fundamental is smaller than the excitation (the weak loop), so allow a factor 2
    assert np.all((out[1:] > target / 2) & (out[1:] < 2 * target))
