"""The closed-form linear-loop sweep equals the sample-by-sample one (same plan, estimator, refinement)."""
from fr_fixtures import lofaro, open_loop_sweep  # noqa: F401 (fixtures)
import numpy as np
import pytest

from torsion.fr import EstimateError, SweepPlan, gains_for
from torsion.fr.blocksim import open_loop_with_weak_loop, reference_loop, sweep_linear
from torsion.fr.simulate import simulate_sweep
from torsion.laws.p import PLaw

DT_S = 1e-3


def test_open_loop_block_equals_per_sample(lofaro, open_loop_sweep):
    p, model = lofaro
    plan, per_sample, _ = open_loop_sweep
    block = sweep_linear(open_loop_with_weak_loop(model, DT_S, gains_for(p, 20.0)), plan)
    a, b = per_sample.arrays(), block.arrays()
    np.testing.assert_allclose(b["w_rad_s"], a["w_rad_s"], rtol=1e-12)
    assert np.max(np.abs(b["gain_db"] - a["gain_db"])) < 1e-6
    assert np.max(np.abs(b["phase_deg"] - a["phase_deg"])) < 1e-5
    assert block.w_r_rad_s == pytest.approx(per_sample.w_r_rad_s, rel=1e-9)


def test_reference_loop_block_equals_per_sample(lofaro):
    _, model = lofaro
    law = PLaw(kp=2.0, kd=0.05)
    plan = SweepPlan(dt_s=DT_S, w_min_rad_s=20.0, w_max_rad_s=800.0, points_per_decade=6, amplitude=0.01,
                     injection="reference", refine=False)
    from torsion.laws.base import Reference

    # sampled_loop drives reference.position only (its derivatives held at 0): do the same here
    def position_only(meas, ref, dt_s):
        return law.step(meas, Reference(position=ref.position), dt_s)
    law.reset()
    per, _ = simulate_sweep(model, plan, controller=position_only)
    blk = sweep_linear(reference_loop(model, law, DT_S), plan)
    assert np.max(np.abs(per.arrays()["gain_db"] - blk.arrays()["gain_db"])) < 1e-6


def test_unstable_loop_refused(lofaro):
    _, model = lofaro
    with pytest.raises(EstimateError, match="unstable"):
        reference_loop(model, PLaw(kp=400.0), DT_S)
