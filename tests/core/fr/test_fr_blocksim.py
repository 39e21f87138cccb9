"""The closed-form linear-loop sweep equals the sample-by-sample one (same plan, estimator, refinement)."""
import numpy as np
import pytest
from fr_fixtures import lofaro, open_loop_sweep  # noqa: F401 (fixtures)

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


def test_weak_loop_is_the_one_closed_loop_assembly(lofaro):
    """The open-loop block simulation is sampled_loop of the weak loop as a static law, excited at the
    plant input: the same matrices as Ad - Bd K, u = r - K x."""
    p, model = lofaro
    loop = gains_for(p, 20.0)
    ll = open_loop_with_weak_loop(model, DT_S, loop)
    d = model.discretize(DT_S)
    K = np.zeros(model.n_states)
    K[0], K[p.m] = loop.kp, loop.kd
    assert np.array_equal(ll.A, d.Ad - np.outer(d.Bd, K)) and np.array_equal(ll.B, d.Bd)
    assert np.array_equal(ll.cu, -K) and ll.du == 1.0 and np.array_equal(ll.cy, model.C[0])


def test_controller_output_loop_block_equals_per_sample(lofaro):
    """Loop gain L = -C/U by the block simulation (the injection's pair on the loop's rows) and by the
    sample-by-sample sweep agree."""
    from torsion.fr.blocksim import loop_of
    from torsion.laws.closed_loop import sampled_loop
    _, model = lofaro
    law = PLaw(kp=2.0, kd=0.05)
    plan = SweepPlan(dt_s=DT_S, w_min_rad_s=20.0, w_max_rad_s=800.0, points_per_decade=6, amplitude=0.01,
                     injection="controller_output", refine=False)
    per, _ = simulate_sweep(model, plan, controller=law)
    blk = sweep_linear(loop_of(sampled_loop(model, law, DT_S, "controller_output")), plan)
    assert per.status == blk.status == "complete"
    assert np.max(np.abs(per.arrays()["gain_db"] - blk.arrays()["gain_db"])) < 1e-6
    # and it is the loop broken at the plant input
    sl = sampled_loop(model, law, DT_S)
    L = sl.loop_response(blk.arrays()["w_rad_s"])
    assert np.max(np.abs(20 * np.log10(np.abs(L)) - blk.arrays()["gain_db"])) < 0.02
