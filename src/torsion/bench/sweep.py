"""``torsion bench sweep``: a 40-point open-loop stepped-sine sweep through the nodes, and its estimator cost.

Runs the plant node and the analyzer node (two processes, lockstep, lofaro2008
th_a/T, 20..1000 rad/s, 40 log-spaced points, no refinement) and prints points
per minute and simulated seconds per wall second of the sweep; then the same
sweep's estimator cost alone, offline: the wall time of
``torsion.fr.lockin.estimate_point`` per point on the same windows (from a
core simulation of the same plan), and of the whole core sweep state machine
per sample.
"""
from __future__ import annotations

import argparse
import json
import math
import tempfile
import time
from pathlib import Path
from typing import Any

from torsion.bench._proc import Proc, claim_domain


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--points", type=int, default=40, help="grid points (default 40)")
    p.add_argument("--settle-s", type=float, default=0.3, help="settling per point, s (default 0.3)")
    p.add_argument("--timeout", type=float, default=600.0, help="wall-clock limit of the node sweep, s")


def _plan_kw(args: argparse.Namespace) -> dict[str, Any]:
    ppd = (args.points - 1) / math.log10(1000.0 / 20.0)
    return {"w_min_rad_s": 20.0, "w_max_rad_s": 1000.0, "points_per_decade": ppd, "amplitude": 0.05,
            "settle_s": args.settle_s, "refine": False}


def run(args: argparse.Namespace) -> dict[str, Any]:
    import numpy as np

    from torsion.fr import SweepPlan, estimate_point, gains_for
    from torsion.fr.simulate import simulate_sweep
    from torsion.model import ChainModel
    from torsion.params import load

    kw = _plan_kw(args)
    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        res_file = Path(tmp) / "result.json"
        params = {**kw, "refine": False, "injection": "plant_input", "input": "torque", "control_period_s": 1e-3,
                  "loop_w_rad_s": 20.0, "result_file": str(res_file), "linger_s": 0.2}
        # the discovery range and DDS profile are the environment's (scripts/_activate.sh: localhost, loopback
        # sockets); forcing LOCALHOST here brought back rmw's all-interface sockets
        env = {"ROS_DOMAIN_ID": str(claim_domain())}
        t0 = time.monotonic()
        with Proc("torsion_control", "analyzer", params=params, env=env) as an, \
                Proc("torsion_plant", "plant", params={"params": "lofaro2008", "joint_states_every": 0}, env=env):
            code = an.wait(args.timeout)
            wall = time.monotonic() - t0
            if code != 0:
                raise RuntimeError(f"analyzer exited {code}:\n{an.log()[-2000:]}")
        res = json.loads(res_file.read_text())
    n = len(res["points"])
    sweep_wall = float(res["wall_s"])
    out.update({"points": n, "simulated_s": res["elapsed_s"], "sweep_wall_s": sweep_wall,
                "total_wall_s_with_startup": wall, "points_per_min": n / sweep_wall * 60.0,
                "sim_s_per_wall_s": res["elapsed_s"] / sweep_wall})
    # Offline: the estimator alone on the same windows.
    p = load("lofaro2008")
    plan = SweepPlan(dt_s=1e-3, **kw)
    t = time.perf_counter()
    core, rec = simulate_sweep(ChainModel(p), plan, loop=gains_for(p, 20.0), record=True)
    assert rec is not None  # record=True
    core_wall = time.perf_counter() - t
    windows = []
    for spec in {r.spec.index: r.spec for r in core.points}.values():
        sel = rec.measuring & (rec.point_index == spec.index)
        windows.append((rec.command[sel], rec.output[sel], spec.w_rad_s, spec.periods))
    reps = 5
    t = time.perf_counter()
    for _ in range(reps):
        for u, y, w, per in windows:
            estimate_point(u, y, w, 1e-3, per)
    est = (time.perf_counter() - t) / (reps * len(windows))
    samples = int(np.mean([u.size for u, *_ in windows]))
    out.update({"estimator_ms_per_point": est * 1e3, "estimator_mean_window_samples": samples,
                "core_sweep_us_per_sample": core_wall / rec.k.size * 1e6,
                "core_sweep_sim_s_per_wall_s": core.elapsed_s / core_wall})
    return out
