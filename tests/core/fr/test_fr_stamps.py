"""Stamp-based (non-uniform sampling) frequency-response estimate and sweep (timebase 'stamps')."""
from __future__ import annotations

import math

import numpy as np
import pytest

from torsion.fr import SweepPlan, SweepStateError, gains_for
from torsion.fr.lockin import estimate_point, estimate_point_t
from torsion.fr.sweep import SweepMachine
from torsion.model import ChainModel
from torsion.params import load


def jittered_times(n, dt_s, rng, jitter_s=0.7e-3, grid_s=None):
    """Sample times with the rig's kind of jitter: nominal dt plus a one-sided exponential
    delay (p99 about 4.6 x jitter_s) and a little symmetric noise; optionally on a grid."""
    d = dt_s + rng.exponential(jitter_s / 3, n) + rng.uniform(-0.1e-3, 0.1e-3, n)
    if grid_s:
        d = np.maximum(1, np.round(d / grid_s)) * grid_s
    return np.concatenate([[0.0], np.cumsum(d[:-1])])


def test_uniform_case_equals_the_lock_in_estimate():
    dt, w, P = 1e-3, 2 * math.pi * 5 / (400 * 1e-3), 5     # 400 samples hold exactly 5 periods
    n = np.arange(400)
    t = n * dt
    u = 0.3 * np.sin(w * t + 0.2) + 0.02 * np.cos(3 * w * t) + 1.5
    y = -2.0 * np.sin(w * t - 1.1) + 0.1 * np.sin(2 * w * t) - 4.0
    a = estimate_point(u, y, w, dt, P)
    b = estimate_point_t(t, u, y, w, P)
    assert abs(b.response / a.response - 1) < 1e-9
    assert b.thd == pytest.approx(a.thd, rel=1e-6)
    assert b.coherence == pytest.approx(a.coherence, abs=1e-9)
    assert b.dt_median_s == pytest.approx(dt) and b.samples == 400


def test_jittered_times_through_a_known_model_recover_gain_and_phase():
    """Continuous sine into th_a' / T of lofaro2008-damped (bounded: the velocity of a free chain
    under a sine torque is a sine plus a constant), sampled at jittered times, ~7 ms."""
    rng = np.random.default_rng(3)
    model = ChainModel(load("lofaro2008-damped"), "torque")
    import scipy.signal
    sys_ = scipy.signal.StateSpace(model.A, model.B, model.C[[model.output_index("velocity[0]")]],
                                   model.D[[model.output_index("velocity[0]")]])
    h = 2e-5
    for w in (12.0, 35.0, 60.0):
        P = 6
        t_settle = 4.0
        t_end = t_settle + P * 2 * math.pi / w + 0.05
        grid = np.arange(0.0, t_end, h)
        u_g = 0.05 * np.sin(w * grid)
        _, y_g, _ = scipy.signal.lsim(sys_, u_g, grid)
        ts = t_settle + jittered_times(2000, 7e-3, rng)
        ts = ts[ts < t_settle + P * 2 * math.pi / w]
        y = np.interp(ts, grid, y_g)
        u = 0.05 * np.sin(w * ts)
        est = estimate_point_t(ts, u, y, w, P)
        G = model.frequency_response(np.array([w]), "velocity[0]")[0]
        err_db = est.gain_db - 20 * math.log10(abs(G))
        err_deg = (est.phase_deg - math.degrees(np.angle(G)) + 180) % 360 - 180
        # residual transient of the damped resonance after 4 s and interpolation on the 20 us
        # grid: both far below 0.02 dB / 0.1 deg
        assert abs(err_db) < 0.02 and abs(err_deg) < 0.1, (w, err_db, err_deg)
        assert est.quality_db > 40 and est.coherence > 0.999
        assert 7e-3 < est.dt_median_s < 7.5e-3 and est.dt_max_s > est.dt_median_s


def run_stamp_sweep(model, plan, loop, rng, grid_s=1e-4, jitter_s=0.7e-3, t_max_s=60.0, period_s=None):
    """Sweep a model sampled at jittered times (multiples of grid_s), command held (exact ZOH)
    from each sample to the next: what the rig does with zero latency."""
    d = model.discretize(grid_s)
    Ad, Bd = d.Ad, d.Bd.reshape(-1)
    i_pos, i_vel = model.output_index("position[0]"), model.output_index("velocity[0]")
    C = model.C
    # Phi_n = Ad^n, Gam_n = sum_{i<n} Ad^i Bd for the step counts used
    powers = {}

    def step(n):
        if n not in powers:
            Phi = np.linalg.matrix_power(Ad, n)
            Gam = sum(np.linalg.matrix_power(Ad, i) @ Bd for i in range(n))
            powers[n] = (Phi, Gam)
        return powers[n]
    sweep = SweepMachine(plan)
    sweep.rec = []
    x = np.zeros(model.A.shape[0])
    t, k = 0.0, 0
    while not sweep.finished and t < t_max_s:
        yv = C @ x
        r = sweep.excitation(k, t)
        u = loop.command(r, yv[i_pos], yv[i_vel])
        cur = sweep.current
        sweep.rec.append((k, t, r, sweep.measuring, cur.index if cur else 0, cur.w_rad_s if cur else 0.0,
                          u, yv[i_pos]))
        sweep.feed(k, u, yv[i_pos], command=u, t_s=t)
        n = max(1, int(round(((period_s or plan.dt_s) + rng.exponential(jitter_s / 3)) / grid_s)))
        Phi, Gam = step(n)
        x = Phi @ x + Gam * u
        t += n * grid_s
        k += 1
    return sweep


def test_stamp_sweep_of_a_jittered_zoh_plant_matches_the_discrete_model():
    rng = np.random.default_rng(7)
    p = load("lofaro2008")
    model = ChainModel(p, "duty")
    plan = SweepPlan(dt_s=7e-3, frequencies_rad_s=(10.0, 20.0, 40.0, 60.0), amplitude=0.05, settle_s=1.5,
                     measure_periods=4, refine=False, timebase="stamps")
    sweep = run_stamp_sweep(model, plan, gains_for(p, 5.0, 1.0, "duty"), rng)
    res = sweep.result
    assert res is not None and res.status == "complete", res and res.reason
    assert len(res.points) == 4
    dts = [pt.estimate.dt_median_s for pt in res.points]
    # the held command over [t_k, t_k+1): the exact ZOH discretization at the mean period
    # (the mean, not the median: the hold's delay is half the mean interval)
    for pt in res.points:
        w = pt.w_rad_s
        T = 7e-3 + 0.7e-3 / 3           # mean of the simulated intervals (rounding to 0.1 ms is unbiased)
        dd = model.discretize(T)
        z = np.exp(1j * w * T)
        c = model.C[model.output_index("position[0]")]
        Gd = c @ np.linalg.solve(z * np.eye(dd.Ad.shape[0]) - dd.Ad, dd.Bd.reshape(-1))
        err_db = pt.gain_db - 20 * math.log10(abs(Gd))
        err_deg = (pt.estimate.phase_deg - math.degrees(np.angle(Gd)) + 180) % 360 - 180
        # jitter (0.23 ms std about a 7.2 ms mean) perturbs the equivalent hold: second order in
        # w x jitter (<= 1e-4 at 60 rad/s) for the gain, first order averaged out for the phase;
        # bound 0.1 dB and 0.5 deg
        assert abs(err_db) < 0.1 and abs(err_deg) < 0.5, (w, err_db, err_deg)
        assert pt.estimate.quality_db > 30
    assert all(6.9e-3 < d < 7.6e-3 for d in dts), dts


def test_stamps_plausibility_aborts_on_a_slow_loop_and_on_stamps_going_back():
    p = load("lofaro2008")
    model = ChainModel(p, "duty")
    plan = SweepPlan(dt_s=2e-3, frequencies_rad_s=(10.0,), amplitude=0.05, settle_s=0.2, refine=False,
                     timebase="stamps", dt_factor=2.0)
    # the loop really runs at ~7 ms: a factor 3.6 from the nominal 2 ms
    sweep = run_stamp_sweep(model, plan, gains_for(p, 5.0, 1.0, "duty"), np.random.default_rng(1), t_max_s=10,
                            period_s=7e-3)
    assert sweep.aborted and "median sample time" in sweep.result.reason, sweep.result
    s = SweepMachine(SweepPlan(dt_s=7e-3, frequencies_rad_s=(10.0,), amplitude=0.05, refine=False,
                               timebase="stamps"))
    s.excitation(0, 1.0)
    s.feed(0, 0.0, 0.0, t_s=1.0)
    assert s.excitation(1, 1.0) == 0.0 and s.aborted and "not after" in s.result.reason
    with pytest.raises(SweepStateError, match="time stamp"):
        SweepMachine(SweepPlan(dt_s=7e-3, frequencies_rad_s=(10.0,), amplitude=0.05,
                               timebase="stamps")).excitation(0)
    with pytest.raises(Exception, match="timebase"):
        SweepPlan(dt_s=7e-3, timebase="wall")


def test_offline_recompute_of_a_stamp_run_equals_the_online_points():
    from torsion.fr.offline import STAMPS_MARK, recompute
    rng = np.random.default_rng(11)
    p = load("lofaro2008")
    model = ChainModel(p, "duty")
    plan = SweepPlan(dt_s=7e-3, frequencies_rad_s=(15.0, 45.0), amplitude=0.05, settle_s=1.0,
                     measure_periods=4, refine=False, timebase="stamps")
    sweep = run_stamp_sweep(model, plan, gains_for(p, 5.0, 1.0, "duty"), rng)
    assert sweep.result.status == "complete"
    k, t, r, meas, pidx, w, u, y = (np.array(c) for c in zip(*sweep.rec))
    t_ns = np.round((t + 1000.0) * 1e9).astype(np.int64)     # stamps with an arbitrary origin
    exc = {"sample_index": k, "injection": np.zeros(k.size, int), "point_index": pidx, "w_rad_s": w,
           "amplitude": np.full(k.size, 0.05), "value": r, "measuring": meas, "header.stamp": t_ns,
           "header.frame_id": np.array([STAMPS_MARK] * k.size)}
    st = {"sample_index": k, "dt_s": np.concatenate([[7e-3], np.diff(t)]), "position[0]": y, "header.stamp": t_ns}
    off = recompute(exc, {"state_index": k, "value": u}, st)
    assert off["timebase"] == "stamps" and len(off["points"]) == 2
    for a, b in zip(off["points"], sweep.result.points):
        assert a["w_rad_s"] == b.w_rad_s
        # the same samples and estimator; stamps rounded to 1 ns
        assert abs(a["gain_db"] - b.gain_db) < 1e-5 and abs(a["phase_deg"] - b.phase_deg) < 1e-4
    # without the mark, the varying dt_s alone selects the stamp estimator
    exc.pop("header.frame_id")
    assert recompute(exc, {"state_index": k, "value": u}, st)["timebase"] == "stamps"


def test_a_gap_in_the_stamps_and_a_fault_note_mark_the_points_and_measure_them_again():
    """Issue 21 item 6: a plant fault marks the point it disturbs (PointResult.faults) and measures it
    again from the next sample (remeasured); the sweep goes on. A gap longer than gap_limit_s (no
    sample: an encoder port gone) is one, a missed cycle (2 periods) is not; SweepMachine.note (the
    analyzer: the driver's ERROR diagnostics) is one, each reason listed once. The gap point's first
    window would have held 1 sample: measured again, it holds a whole window."""
    from torsion.fr.windows import gap_limit_s
    dt = 7e-3
    plan = SweepPlan(dt_s=dt, frequencies_rad_s=(10.0, 20.0, 40.0, 60.0), amplitude=0.05, settle_s=0.3,
                     measure_periods=3, refine=False, timebase="stamps")
    s = SweepMachine(plan)
    t, k, done = 0.0, 0, set()
    y = {}
    while not s.finished:
        cur, meas = s.current, s.measuring
        i = cur.index if cur is not None else -1
        if i == 0 and meas and "miss" not in done:
            t, _ = t + dt, done.add("miss")               # one missed cycle: the rig's normal jitter
        if i == 1 and meas and "gap" not in done:
            t, _ = t + 2.0, done.add("gap")               # no sample for 2.007 s: longer than the window
        if i == 2 and meas and "note" not in done:
            done.add("note")
            for _ in range(3):                            # the same status again: listed once
                s.note("rig/drive: drive: 5 status replies in a row timed out")
        r = s.excitation(k, t)
        # the plant: y = r / 2, but r / 4 while a fault is "on" (the sample after the gap, point 2's note)
        y[k] = 0.25 * r if ("gap" in done and "gap_fed" not in done) or ("note" in done and "note_fed" not in done) \
            else 0.5 * r
        s.feed(k, r, y[k], t_s=t)
        done.update({"gap_fed"} if "gap" in done else set(), {"note_fed"} if "note" in done else set())
        t += dt
        k += 1
    res = s.result
    assert res.status == "complete" and len(res.points) == 4, res.reason
    faults = [p.faults for p in res.points]
    assert faults[0] == () and res.points[0].remeasured == 0
    assert len(faults[1]) == 1 and faults[1][0].startswith(f"no sample for {2.0 + dt:.3f} s"), faults[1]
    assert faults[2] == ("rig/drive: drive: 5 status replies in a row timed out",)
    assert [p.remeasured for p in res.points] == [0, 1, 1, 0] and faults[3] == ()
    d = res.as_dict()
    assert d["affected_points"] == [1, 2] and d["points"][0]["faults"] == [] and d["points"][1]["remeasured"] == 1
    # measured again after the fault, every point is the clean plant's y = r / 2 (-6.02 dB), not the faulted
    assert all(abs(p.gain_db - 20 * math.log10(0.5)) < 1e-9 for p in res.points)
    assert 2 * dt < gap_limit_s(dt) < 2.0
