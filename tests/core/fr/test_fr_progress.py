"""Sweep progress (issue 13): the planned total of points, the wall-clock ETA, a report at least every
progress_every_s of wall time within a long point; and the machine's parts: settling search,
period fits, block feeding."""
import math

import numpy as np
import pytest
from fr_fixtures import lofaro  # noqa: F401 (fixture)

from torsion.fr import SweepMachine, SweepPlan, gains_for
from torsion.fr.lockin import period_fits
from torsion.fr.refine import golden_steps
from torsion.fr.simulate import simulate_sweep
from torsion.fr.windows import max_extra_periods, settle_search
from torsion.sim import PlantSim

DT_S = 1e-3


class FakeClock:
    """Wall time tied to the simulated samples: ``ratio`` wall seconds per simulated second."""

    def __init__(self, ratio: float) -> None:
        self.ratio, self.k = ratio, 0

    def __call__(self) -> float:
        return self.k * DT_S * self.ratio


def run_open_loop(model, p, plan, clock, progress_every_s=10.0):
    """The lockstep open-loop sweep, sample by sample, with the machine's clock driven by the samples."""
    sweep = SweepMachine(plan, clock=clock, progress_every_s=progress_every_s)
    sim, loop, events, k = PlantSim(model, DT_S), gains_for(p, 20.0), [], 0
    while not sweep.finished:
        clock.k = k
        meas = sim.measurement()
        r = sweep.excitation(k)
        u = loop.command(r, meas.position[0], meas.velocity[0])
        sweep.feed(k, u, meas.position[0], command=u)
        sim.step(u)
        events += sweep.pop_events()
        k += 1
    return sweep, [e for kind, e in events if kind == "progress"]


def test_progress_gives_the_planned_total_not_a_growing_count(lofaro):
    """From the first report on, the total counts the refinement the plan will take (golden-section
    steps per bracket), so the counter never reads "36/36", "37/37"."""
    p, model = lofaro
    plan = SweepPlan(dt_s=DT_S, w_min_rad_s=20.0, w_max_rad_s=1000.0, points_per_decade=10, amplitude=0.05,
                     settle_s=0.3)
    sweep, prog = run_open_loop(model, p, plan, FakeClock(1.0))
    res = sweep.result
    assert res.status == "complete" and res.peak and res.dip
    base = len(plan.grid())
    grid = plan.grid()
    planned0 = base + 2 * golden_steps(max(grid[i + 1] / grid[i - 1] for i in range(1, grid.size - 1)), 1e-3)
    assert prog[0].point_count == planned0 > base
    running = [pr for pr in prog if pr.phase not in ("done", "aborted")]
    assert all(pr.point_index + 1 <= pr.point_count for pr in running)
    # the total is planned, not counted: it moves by at most 2 over the whole sweep, and ends at
    # the number of points measured
    counts = {pr.point_count for pr in prog}
    assert max(counts) - min(counts) <= 2, sorted(counts)
    assert prog[-1].point_count == len(res.points)
    # the counter of the last refinement point is below its total while the base grid runs
    assert sum(pr.point_index + 1 == pr.point_count for pr in running) <= 3


def test_eta_is_in_wall_clock_seconds(lofaro):
    """ETA: the simulated time left at the measured wall seconds per simulated second (here 2.5)."""
    p, model = lofaro
    plan = SweepPlan(dt_s=DT_S, frequencies_rad_s=(30.0, 60.0, 120.0, 240.0), amplitude=0.05, settle_s=0.5,
                     refine=False)
    _, prog = run_open_loop(model, p, plan, FakeClock(2.5))
    timed = [pr for pr in prog if pr.elapsed_wall_s >= 1.0 and pr.phase not in ("done", "aborted")]
    assert timed
    for pr in timed:
        assert pr.elapsed_wall_s == pytest.approx(2.5 * pr.elapsed_s, rel=0.01)
        assert pr.eta_wall_s == pytest.approx(2.5 * pr.eta_s, rel=0.01)
    # before a second of wall time the rate is not known yet: NaN, not a guess
    assert math.isnan(prog[0].eta_wall_s)
    # ETA at the last point's start is its length (no refinement planned): its plan scaled by what
    # the points before it took against theirs (adaptive settling), within 15 % of what it took
    last = [pr for pr in prog if pr.phase == "settling"][-1]
    spec = plan.points()[-1]
    took = prog[-1].elapsed_s - last.elapsed_s
    assert last.eta_s >= spec.total_samples * DT_S * 0.999
    assert last.eta_s == pytest.approx(took, rel=0.15)


def test_a_long_point_reports_at_least_every_progress_interval(lofaro):
    """A point of 30 simulated seconds at 1 wall s per simulated s: a report at least every 10 s."""
    p, model = lofaro
    plan = SweepPlan(dt_s=DT_S, frequencies_rad_s=(50.0,), amplitude=0.05, settle_s=30.0, refine=False)
    _, prog = run_open_loop(model, p, plan, FakeClock(1.0))
    walls = [pr.elapsed_wall_s for pr in prog]
    assert max(np.diff(walls)) <= 10.0 + 64 * DT_S
    beats = [pr for pr in prog if pr.heartbeat]
    assert len(beats) >= 2 and all(pr.phase == "settling" and pr.point_index == 0 for pr in beats)


def test_settle_search_finds_the_first_settled_candidate():
    """Sequential: n = 0, 1, 2 ... Seekable: linear up to n_lin, then doubling and bisection: the same
    answer for a monotone criterion, with far fewer tests past n_lin."""
    def drive(gen, first):
        tests, n = [], next(gen)
        try:
            while True:
                tests.append(n)
                n = gen.send(n >= first)
        except StopIteration as stop:
            return stop.value, tests
    for first in (0, 3, 16, 17, 40, 333, 999, 5000):
        seq, t_seq = drive(settle_search(1000), first)
        fast, t_fast = drive(settle_search(1000, 16), first)
        want = min(first, 1000)
        assert seq == fast == want, (first, seq, fast)
        assert t_seq == list(range(want + 1))
        assert len(t_fast) <= 17 + 2 * math.ceil(math.log2(1000)) + 1
    # settling stays within max_settle_s: (settle + n P) dt <= max
    n = max_extra_periods(400, 63, 1e-3, 5.0)
    assert (400 + n * 63) * 1e-3 <= 5.0 < (400 + (n + 1) * 63) * 1e-3
    assert max_extra_periods(6000, 63, 1e-3, 5.0) == 0


def test_period_fits_are_exact_on_strided_subsets():
    rng = np.random.default_rng(3)
    w, dt, P = 37.0, 1e-4, 1698
    n = np.arange(2 * P)
    ph = w * dt * n
    X = [0.7 - 0.2j, -1.3 + 0.4j]
    x = np.concatenate([0.5 + np.real(X[0] * np.exp(1j * ph[:P])), -2.0 + np.real(X[1] * np.exp(1j * ph[P:]))])
    for stride in (1, 7, 113):
        got = period_fits(x, ph, (slice(0, P, stride), slice(P, 2 * P, stride)))
        np.testing.assert_allclose(got, X, rtol=1e-9)
    idx = np.sort(rng.choice(P, 50, replace=False))
    np.testing.assert_allclose(period_fits(x, ph, [idx]), [X[0]], rtol=1e-9)


def test_block_fed_machine_equals_sample_fed_with_adaptive_settling(lofaro):
    """The block simulation feeds the same machine: same settling decisions, same points (a loop whose
    transients outlast the planned settling so that adaptive settling works)."""
    from torsion.fr.blocksim import open_loop_with_weak_loop, sweep_linear
    p, model = lofaro
    loop = gains_for(p, 5.0, zeta=0.2)
    plan = SweepPlan(dt_s=DT_S, frequencies_rad_s=(20.0, 129.0, 201.0, 600.0), amplitude=0.05, settle_s=0.0,
                     settle_periods=2.0, settle_tol=1e-4, refine=False)
    per, _ = simulate_sweep(model, plan, loop=loop)
    blk = sweep_linear(open_loop_with_weak_loop(model, DT_S, loop), plan)
    assert [r.spec.settle_samples for r in per.points] == [r.spec.settle_samples for r in blk.points]
    assert any(r.spec.settle_samples > plan.point(0, r.w_rad_s).settle_samples for r in per.points)
    np.testing.assert_allclose(blk.arrays()["gain_db"], per.arrays()["gain_db"], rtol=0, atol=1e-9)
    # per sample, the sample that finds the sweep done is counted too
    assert blk.elapsed_s == pytest.approx(per.elapsed_s - DT_S, rel=1e-12)


def test_eta_counts_what_adaptive_settling_takes(lofaro):
    """Issue 18: "ETA 3 s at 16.9 s of a 55.9 s run". With adaptive settling the points take far more
    than their planned minimum (2 periods here, up to max_settle_s 3); the ETA scales the work left by
    what the finished points took against their plan, so from the third point on it is the wall time
    actually left within 30 % (the plan alone gave about half of it)."""
    p, model = lofaro
    plan = SweepPlan(dt_s=DT_S, frequencies_rad_s=tuple(np.geomspace(25.0, 60.0, 8)), amplitude=0.05,
                     settle_s=0.02, settle_periods=2.0, settle_tol=1e-6, max_settle_s=3.0, refine=False)
    sweep, prog = run_open_loop(model, p, plan, FakeClock(2.0))
    assert sweep.result.status == "complete"
    end_wall = prog[-1].elapsed_wall_s
    planned = sum(pt.total_samples for pt in plan.points()) * DT_S * 2.0
    assert end_wall > 1.5 * planned      # the case: settling took far more than planned
    starts = [pr for pr in prog if pr.phase == "settling" and pr.point_index >= 2 and not pr.heartbeat]
    assert len(starts) >= 5
    for pr in starts:
        left = end_wall - pr.elapsed_wall_s
        assert pr.eta_wall_s == pytest.approx(left, rel=0.3), (pr.point_index, pr.eta_wall_s, left)
