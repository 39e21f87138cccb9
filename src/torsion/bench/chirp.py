"""``torsion bench chirp``: the chirp survey against the stepped sine, both through the nodes.

Runs the plant node and the analyzer node (two processes, lockstep, lofaro2008
th_a/T, 20..1000 rad/s, the weak loop at 20 rad/s) twice: the stepped sine as
``torsion_control/config/analyzer.yaml`` sets it (20 points per decade,
refinement of w_r and w_ar), and the periodic log chirp (``excitation:
chirp``, bins ``--resolution`` rad/s apart, one settling sweep and
``--sweeps`` measured). Prints each run's wall time (``*_sweep_wall_s``: the analyzer's first
sample to its result, the sweep itself; ``*_wall_s``: from the analyzer's start,
with process start-up and discovery, the same for both), the simulated time, their
ratios, and the chirp's difference from the stepped sine away from w_ar (more
than 5 % from it) where the chirp's coherence is >= 0.99: both are compared
with the exact ZOH model at their own frequencies and the chirp's error is
interpolated to the stepped frequencies (so the difference does not depend on
the two grids).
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

STEPPED = {"w_min_rad_s": 20.0, "w_max_rad_s": 1000.0, "points_per_decade": 20.0, "amplitude": 0.05,
           "settle_periods": 4.0, "settle_s": 0.5, "measure_periods": 4, "refine": True, "refine_tol": 1e-3}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--resolution", type=float, default=2.0, help="chirp bin spacing, rad/s (default 2)")
    p.add_argument("--sweeps", type=int, default=2, help="measured chirp sweeps (default 2)")
    p.add_argument("--timeout", type=float, default=900.0, help="wall-clock limit of each node sweep, s")


def _sweep(params: dict[str, Any], timeout: float) -> tuple[dict[str, Any], float]:
    with tempfile.TemporaryDirectory() as tmp:
        res_file = Path(tmp) / "result.json"
        full = {"injection": "plant_input", "input": "torque", "control_period_s": 1e-3, "loop_w_rad_s": 20.0,
                "result_file": str(res_file), "linger_s": 0.2, **params}
        # the discovery range and DDS profile are the environment's (scripts/_activate.sh: localhost, loopback
        # sockets); forcing LOCALHOST here brought back rmw's all-interface sockets
        env = {"ROS_DOMAIN_ID": str(claim_domain())}
        t0 = time.monotonic()
        with Proc("torsion_control", "analyzer", params=full, env=env) as an, \
                Proc("torsion_plant", "plant", params={"params": "lofaro2008", "joint_states_every": 0}, env=env):
            code = an.wait(timeout)
            wall = time.monotonic() - t0
            if code != 0:
                raise RuntimeError(f"analyzer exited {code}:\n{an.log()[-2000:]}")
        return json.loads(res_file.read_text()), wall


def run(args: argparse.Namespace) -> dict[str, Any]:
    import numpy as np

    from torsion.fit.response import sampled_response
    from torsion.model import ChainModel
    from torsion.params import load

    stepped, _ = _sweep(STEPPED, args.timeout)
    chirp, _ = _sweep({"excitation": "chirp", "w_min_rad_s": 20.0, "w_max_rad_s": 1000.0, "amplitude": 0.05,
                       "chirp_resolution_rad_s": args.resolution, "chirp_sweeps": args.sweeps}, args.timeout)
    mdl = ChainModel(load("lofaro2008"))

    def errors(res: dict[str, Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        w = np.array([p["w_rad_s"] for p in res["points"]])
        g = np.array([p["gain_db"] for p in res["points"]])
        c = np.array([p["coherence"] if p["coherence"] is not None else math.nan for p in res["points"]])
        return w, g - 20 * np.log10(np.abs(sampled_response(mdl, w, 1e-3))), c
    ws, es, _ = errors(stepped)
    wc, ec, cc = errors(chirp)
    at_s = np.interp(ws, wc, ec)
    coh_s = np.interp(ws, wc, cc)
    away = np.abs(np.log(ws / mdl.w_ar_rad_s)) > math.log(1.05)
    sel = away & (coh_s >= 0.99) & (ws >= wc[0]) & (ws <= wc[-1])
    diff = np.abs(at_s[sel] - es[sel])
    return {"stepped_sweep_wall_s": stepped["sweep_wall_s"], "stepped_wall_s": stepped["wall_s"],
            "stepped_simulated_s": stepped["elapsed_s"], "stepped_points": len(stepped["points"]),
            "chirp_sweep_wall_s": chirp["sweep_wall_s"], "chirp_wall_s": chirp["wall_s"],
            "chirp_simulated_s": chirp["elapsed_s"], "chirp_bins": len(chirp["points"]),
            "sweep_wall_ratio": chirp["sweep_wall_s"] / stepped["sweep_wall_s"],
            "wall_ratio": chirp["wall_s"] / stepped["wall_s"],
            "simulated_ratio": chirp["elapsed_s"] / stepped["elapsed_s"],
            "compared_points": int(sel.sum()), "away_from_w_ar_points": int(away.sum()),
            "max_difference_db": float(diff.max()) if diff.size else math.nan,
            "chirp_min_coherence": float(np.nanmin(cc)),
            "chirp_w_r_rad_s": chirp["w_r_rad_s"], "stepped_w_r_rad_s": stepped["w_r_rad_s"],
            "chirp_w_ar_rad_s": chirp["w_ar_rad_s"], "stepped_w_ar_rad_s": stepped["w_ar_rad_s"]}
