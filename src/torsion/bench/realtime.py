"""``torsion bench realtime``: free-running plant at 1 kHz for 10 s with a trivial controller.

Prints the plant's tick-period jitter |t_k - t_{k-1} - T| (p50, p99, max, in
microseconds), ``missed_periods`` (ticks that came a period or more late: skipped,
not bursted), the same figures for a plain rclpy timer (``--variants``), the plant
node's resident memory (RSS, MB) sampled during the run, and what scheduling the
plant got (``rt_scheduling``: it asks for SCHED_FIFO at ``--rt-priority``, as the rig
emulator does, and says when it cannot have it). The figures are the plant's own
(its ``stats_file`` JSON), not read from its log.

``--composed``: plant + trivial controller in one process (torsion_ros container),
``--repeat`` (3) interleaved repetitions with the two-process run; the jitter keys
are then the composed run's medians (with ``_min``/``_max``), the two-process ones
``two_process_*``, and ``with_recorder_*`` the composed run with the recorder in the
container (state and command). ``--outside`` adds a run of the composed run with the recorder
plus a recorder in another process (a reader outside the container, over DDS):
``outside_states`` / ``outside_received_fraction`` (of the States the container's own
recorder got; ``outside_contiguous``: its sample indices without a gap) and that run's
jitter (``outside_p99_jitter_us``, ...: the plant's and the controller's DDS writes for the
outside reader are on the ticks' path; measured at load 12-17: max 133 ms, 809 missed
periods in 10 s, against 9.7 ms and 35 in 6 s without it). ``--hog``: one
CPU-bound process pinned to the CPU the container is not on (2+ CPUs) for the composed
runs (``hog_cpu``). Floors (2-core machine): composed with the recorder p99 <= 100 us idle,
<= 150 us with the hog, no missed period (over 60 s: ``--seconds 60``). Beside the
figures: ``calib_scale`` (``torsion.bench.calib``) and the 1-minute load before and after.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from torsion.bench._proc import Proc, median_min_max, read_figures

P99_FLOOR_US = 100.0
P99_HOG_FLOOR_US = 150.0
KEYS = ("p50_jitter_us", "p99_jitter_us", "max_jitter_us", "missed_periods", "achieved_steps_per_s")
TOPICS = "state:torsion_msgs/msg/State,command:torsion_msgs/msg/Command"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seconds", type=float, default=10.0, help="run length, s (default 10)")
    p.add_argument("--rate-hz", type=float, default=1000.0, help="plant rate, Hz (default 1000)")
    p.add_argument("--rt-priority", type=int, default=10,
                   help="SCHED_FIFO priority the plant asks for (0 = normal scheduling; default 10)")
    p.add_argument("--variants", action="store_true", help="also measure a plain rclpy timer")
    p.add_argument("--composed", action="store_true", help="plant + controller in one container; medians")
    p.add_argument("--repeat", type=int, default=3, help="--composed: interleaved repetitions (default 3)")
    p.add_argument("--outside", action="store_true",
                   help="--composed: a recorder in another process also records the run's State")
    p.add_argument("--hog", action="store_true",
                   help="--composed: a CPU-bound process on the other CPU during the composed runs")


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


def _plant_params(seconds: float, rate_hz: float, rt_priority: int, stats: Path, readers: int = 1) -> dict[str, Any]:
    return {"mode": "realtime", "control_period_s": 1.0 / rate_hz, "duration_s": seconds, "rt_priority": rt_priority,
            "stats_file": str(stats), "wait_for_subscribers": readers}


def measure(seconds: float, rate_hz: float, env: dict[str, Any] | None = None, rt_priority: int = 10) -> dict[str, Any]:
    with tempfile.TemporaryDirectory(prefix="torsion-bench-realtime-") as tmp:
        stats = Path(tmp) / "ticks.json"
        with Proc("torsion_plant", "trivial_controller", params={"kp": 1.0, "kd": 0.01}, env=env), \
                Proc("torsion_plant", "plant", params=_plant_params(seconds, rate_hz, rt_priority, stats),
                     env=env) as plant:
            rss = _watch_rss(plant, seconds)
            plant.wait(30)
        return {**read_figures(stats, plant), "rss_mb": rss}


def _bag_states(bag: Path) -> tuple[int, bool]:
    from torsion.bag import field_arrays
    k = field_arrays(bag, "/state", ["sample_index"])["sample_index"]
    return int(k.size), bool(k.size > 0 and (k == range(int(k[0]), int(k[0]) + k.size)).all())


def measure_composed(seconds: float, rate_hz: float, rt_priority: int = 10, *, recorder: bool = False,
                     outside: bool = False, cpu: int | None = None) -> dict[str, Any]:
    import yaml
    with tempfile.TemporaryDirectory(prefix="torsion-bench-realtime-") as tmp:
        stats, bag, outside_bag = Path(tmp) / "ticks.json", Path(tmp) / "bag", Path(tmp) / "outside"
        readers = 1 + int(recorder) + int(outside)
        sections = {"plant": _plant_params(seconds, rate_hz, rt_priority, stats, readers),
                    "trivial_controller": {"kp": 1.0, "kd": 0.01}}
        nodes = ["trivial_controller", "plant"]
        if recorder:
            sections["recorder"] = {"bag": str(bag), "topics": TOPICS}
            nodes.insert(0, "recorder")
        pf = Path(tmp) / "params.yaml"
        pf.write_text(yaml.safe_dump({k: {"ros__parameters": v} for k, v in sections.items()}))
        out_rec = Proc("torsion_control", "recorder", params={"bag": str(outside_bag), "topics": TOPICS}) \
            if outside else None
        try:
            with Proc("torsion_ros", "container", args=[*nodes, "--ros-args", "--params-file", str(pf)],
                      cpu=cpu) as c:
                rss = _watch_rss(c, seconds)
                c.wait(60)
        finally:
            if out_rec is not None:
                out_rec.stop()
        out = {**read_figures(stats, c), "rss_mb": rss}
        if recorder:
            out["recorded_states"], out["recorded_contiguous"] = _bag_states(bag)
        if outside:
            out["outside_states"], out["outside_contiguous"] = _bag_states(outside_bag)
            out["outside_received_fraction"] = out["outside_states"] / max(1, out.get("recorded_states", 1))
        return out


class _Hog:
    """A CPU-bound process pinned to one CPU (the load of the floors: 'one CPU-bound process on the other core')."""

    def __init__(self, cpu: int) -> None:
        self.cpu = cpu
        self.popen = subprocess.Popen([sys.executable, "-c", "while True: pass"],
                                      preexec_fn=lambda: os.sched_setaffinity(0, {cpu}))

    def stop(self) -> None:
        self.popen.kill()
        self.popen.wait()


def run(args: argparse.Namespace) -> dict[str, Any]:
    from torsion.bench.calib import machine_scale
    out: dict[str, Any] = {"rate_hz": args.rate_hz, "seconds": args.seconds, "rt_priority": args.rt_priority,
                           "load_start": os.getloadavg()[0], "calib_scale": machine_scale()}
    if not args.composed:
        out.update(measure(args.seconds, args.rate_hz, rt_priority=args.rt_priority))
    else:
        cpus = sorted(os.sched_getaffinity(0))
        hog_cpu = cpus[-1] if args.hog and len(cpus) > 1 else None
        box_cpu = cpus[0] if hog_cpu is not None else None
        two, comp, rec, outs = [], [], [], []
        for _ in range(max(1, args.repeat)):
            two.append(measure(args.seconds, args.rate_hz, rt_priority=args.rt_priority))
            hog = _Hog(hog_cpu) if hog_cpu is not None else None
            try:
                comp.append(measure_composed(args.seconds, args.rate_hz, args.rt_priority, cpu=box_cpu))
                rec.append(measure_composed(args.seconds, args.rate_hz, args.rt_priority, recorder=True, cpu=box_cpu))
                if args.outside:
                    outs.append(measure_composed(args.seconds, args.rate_hz, args.rt_priority, recorder=True,
                                                 outside=True, cpu=box_cpu))
            finally:
                if hog is not None:
                    hog.stop()
        out["repetitions"] = len(comp)
        out["hog_cpu"] = hog_cpu
        for k in (*KEYS, "rss_mb"):
            out[k], out[f"{k}_min"], out[f"{k}_max"] = median_min_max([r[k] for r in comp])
            out[f"with_recorder_{k}"], _, out[f"with_recorder_{k}_max"] = median_min_max([r[k] for r in rec])
            out[f"two_process_{k}"] = median_min_max([r[k] for r in two])[0]
        out["rt_scheduling"] = comp[-1]["rt_scheduling"]
        out["with_recorder_states"] = min(r["recorded_states"] for r in rec)
        out["with_recorder_contiguous"] = all(r["recorded_contiguous"] for r in rec)
        if args.outside:
            out["outside_states"] = min(r["outside_states"] for r in outs)
            out["outside_received_fraction"] = min(r["outside_received_fraction"] for r in outs)
            out["outside_contiguous"] = all(r["outside_contiguous"] for r in outs)
            for k in KEYS:
                out[f"outside_{k}"] = median_min_max([r[k] for r in outs])[0]
        floor = P99_HOG_FLOOR_US if hog_cpu is not None else P99_FLOOR_US
        out["p99_floor_us"] = floor
        out["meets_floor"] = bool(out["with_recorder_p99_jitter_us"] <= floor
                                  and out["with_recorder_missed_periods_max"] == 0)
    if args.variants:
        v = measure(args.seconds, args.rate_hz, env={"TORSION_HOT_LOOP": "0"}, rt_priority=args.rt_priority)
        out.update({f"rclpy_timer_{k}": val for k, val in v.items()})
    out["load_end"] = os.getloadavg()[0]
    return out
