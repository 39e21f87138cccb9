"""``torsion bench realtime``: free-running plant at 1 kHz for 10 s with a trivial controller.

Prints the plant's tick-period jitter |t_k - t_{k-1} - T| (p50, p99, max, in
microseconds; ticks on absolute monotonic deadlines in the torsion_ros hot loop),
``missed_periods`` (ticks that came a period or more late: skipped, not bursted),
the same figures for a plain rclpy timer (``--variants``), the plant node's
resident memory (RSS, MB) sampled during the run, and what scheduling the plant
got (``rt_scheduling``: it asks for SCHED_FIFO at ``--rt-priority``, as the rig
emulator does, and says when it cannot have it).

``--composed``: plant + trivial controller in one process (torsion_ros container),
``--repeat`` (3) interleaved repetitions with the two-process run; the jitter keys
are then the composed run's medians (with ``_min``/``_max``), the two-process ones
``two_process_*``. Floor (idle machine): composed p99 < 200 us.
"""
from __future__ import annotations

import argparse
import re
import tempfile
import time
from pathlib import Path
from typing import Any

from torsion.bench._proc import Proc, figure, median_min_max

P99_FLOOR_US = 200.0
KEYS = ("p50_jitter_us", "p99_jitter_us", "max_jitter_us", "missed_periods", "achieved_steps_per_s")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seconds", type=float, default=10.0, help="run length, s (default 10)")
    p.add_argument("--rate-hz", type=float, default=1000.0, help="plant rate, Hz (default 1000)")
    p.add_argument("--rt-priority", type=int, default=10,
                   help="SCHED_FIFO priority the plant asks for (0 = normal scheduling; default 10)")
    p.add_argument("--variants", action="store_true", help="also measure a plain rclpy timer")
    p.add_argument("--composed", action="store_true", help="plant + controller in one container; medians")
    p.add_argument("--repeat", type=int, default=3, help="--composed: interleaved repetitions (default 3)")


def _figures(log: str) -> dict[str, Any]:
    out: dict[str, Any] = {k: figure(log, k if k != "achieved_steps_per_s" else "steps_per_s") for k in KEYS}
    m = re.findall(r"scheduling: ([^\n]+)", log)
    out["rt_scheduling"] = m[-1].strip() if m else "normal scheduling"
    return out


def _watch_rss(proc: Proc, seconds: float) -> float:
    import psutil
    rss = 0.0
    ps = psutil.Process(proc.pid)
    t_end = time.monotonic() + seconds + 60
    while proc.popen.poll() is None and time.monotonic() < t_end:
        try:
            rss = max(rss, ps.memory_info().rss / 2**20)
        except psutil.NoSuchProcess:
            break
        time.sleep(0.2)
    return rss


def _plant_params(seconds: float, rate_hz: float, rt_priority: int) -> dict[str, Any]:
    return {"mode": "realtime", "control_period_s": 1.0 / rate_hz, "duration_s": seconds, "rt_priority": rt_priority}


def measure(seconds: float, rate_hz: float, env: dict[str, Any] | None = None, rt_priority: int = 10) -> dict[str, Any]:
    with Proc("torsion_plant", "trivial_controller", params={"kp": 1.0, "kd": 0.01}, env=env), \
            Proc("torsion_plant", "plant", params=_plant_params(seconds, rate_hz, rt_priority), env=env) as plant:
        rss = _watch_rss(plant, seconds)
        plant.wait(30)
        log = plant.log()
    return {**_figures(log), "rss_mb": rss}


def measure_composed(seconds: float, rate_hz: float, rt_priority: int = 10) -> dict[str, Any]:
    import yaml
    with tempfile.TemporaryDirectory(prefix="torsion-bench-realtime-") as tmp:
        pf = Path(tmp) / "params.yaml"
        pf.write_text(yaml.safe_dump({"plant": {"ros__parameters": _plant_params(seconds, rate_hz, rt_priority)},
                                      "trivial_controller": {"ros__parameters": {"kp": 1.0, "kd": 0.01}}}))
        with Proc("torsion_ros", "container", args=["trivial_controller", "plant", "--ros-args",
                                                    "--params-file", str(pf)]) as c:
            rss = _watch_rss(c, seconds)
            c.wait(30)
            log = c.log()
    return {**_figures(log), "rss_mb": rss}


def run(args: argparse.Namespace) -> dict[str, Any]:
    out: dict[str, Any] = {"rate_hz": args.rate_hz, "seconds": args.seconds, "rt_priority": args.rt_priority}
    if not args.composed:
        out.update(measure(args.seconds, args.rate_hz, rt_priority=args.rt_priority))
    else:
        two, comp = [], []
        for _ in range(max(1, args.repeat)):
            two.append(measure(args.seconds, args.rate_hz, rt_priority=args.rt_priority))
            comp.append(measure_composed(args.seconds, args.rate_hz, args.rt_priority))
        out["repetitions"] = len(comp)
        for k in (*KEYS, "rss_mb"):
            out[k], out[f"{k}_min"], out[f"{k}_max"] = median_min_max([r[k] for r in comp])
            out[f"two_process_{k}"] = median_min_max([r[k] for r in two])[0]
        out["rt_scheduling"] = comp[-1]["rt_scheduling"]
        out["p99_floor_us"] = P99_FLOOR_US
        out["meets_floor"] = bool(out["p99_jitter_us"] < P99_FLOOR_US)
    if args.variants:
        v = measure(args.seconds, args.rate_hz, env={"TORSION_HOT_LOOP": "0"}, rt_priority=args.rt_priority)
        out.update({f"rclpy_timer_{k}": val for k, val in v.items()})
    return out
