"""``torsion bench record``: State messages per second the recorder node records without loss.

The free-running publisher is the player node publishing a bag of ``--count``
torsion_msgs/State messages (sample_index 0..N-1, keep-last 100 reliable, as
the plant's CONTROL_QOS) with log times spaced for a target rate; a bag
spaced 1 ns apart is played as fast as the player can go. In the same run:

1. ``publisher_max_msgs_per_s``: the publisher alone (no recorder), as fast as it goes.
2. The recorder node (typed /state subscription, raw take loop) records the
   publisher at its maximum, then at lower target rates (``--rates``) until a
   run loses nothing (count N and contiguous sample indices in the bag).

Figures: ``lossless_msgs_per_s`` (highest achieved publish rate of a run
with no loss), per-run ``runs`` (target, achieved, recorded, lost), the
recorder's CPU over the lossless run (``recorder_cpu_percent``: user+system
time / wall time of that run, 100 = one core; ``recorder_cpu_us_per_msg``) and
its RSS (``recorder_rss_mib``), and ``floor_msgs_per_s`` = min(20000,
publisher max). The recorder runs at normal niceness unless ``--niceness``.
The publisher uses Fast DDS synchronous publication unless
``--publication-mode ASYNCHRONOUS`` (rmw_fastrtps' default), whose keep-last
writer drops samples its sender thread has not yet sent when published in a
burst: those are lost to every reader, however fast (see the report).
"""
from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

from torsion.bench._proc import Proc, peek_figures, read_figures, wait_in_log

FLOOR_MSGS_PER_S = 20000.0


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--count", type=int, default=40000, help="State messages per run (default 40000)")
    p.add_argument("--rates", default="40000,30000,20000,15000,10000,5000",
                   help="target rates to try below the publisher's maximum, msgs/s (comma-separated)")
    p.add_argument("--publisher-depth", type=int, default=1000,
                   help="keep-last depth of the publisher (default 1000, as the plant's CONTROL_QOS); a lost "
                        "packet is only repaired while the writer still holds the sample")
    p.add_argument("--niceness", type=int, default=0, help="recorder niceness (negative needs root)")
    p.add_argument("--keep", action="store_true", help="keep the bags (printed as bag_dir)")
    p.add_argument("--publication-mode", default="SYNCHRONOUS", choices=["SYNCHRONOUS", "ASYNCHRONOUS"],
                   help="RMW_FASTRTPS_PUBLICATION_MODE of the publisher (default SYNCHRONOUS: an asynchronous "
                        "keep-last writer drops samples its sender thread has not sent yet)")


def _state_bag(path: Path, count: int, spacing_ns: int, depth: int = 100) -> None:
    import math

    import numpy as np

    from torsion.bag import BagWriter, MessageTypes
    mt = MessageTypes()
    name = mt.ensure("torsion_msgs/msg/State")
    T = mt.typestore.types
    Header, Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    with BagWriter(path, types=mt) as bag:
        bag.add_topic("/state", name, qos={"depth": depth})  # the player publishes with the recorded QoS
        for k in range(count):
            t_ns = k * 1_000_000
            msg = T[name](header=Header(stamp=Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9), frame_id=""),
                          sample_index=k, dt_s=1e-3, units="oz-in", position=np.array([0.001 * k, 0.0]),
                          velocity=np.zeros(2), acceleration=np.zeros(2), torque=0.0, motor_current=math.nan,
                          motor_voltage=math.nan, current_measured=False, rejected_commands=0,
                          saturated_commands=0)
            bag.write("/state", 1_000_000_000 + k * spacing_ns, bytes(mt.typestore.serialize_cdr(msg, name)))


def _recorded(counts: Path) -> int:
    """The recorder's count so far (its stats_file, rewritten every stats_period_s); 0 before the first."""
    return int((peek_figures(counts) or {}).get("recorded_messages", 0))


def _run_with_recorder(bag: Path, out_dir: Path, count: int, niceness: int, pub_env: dict[str, Any]) -> dict[str, Any]:
    import psutil

    from torsion.bag import field_arrays
    rec_bag = out_dir / f"rec_{bag.name}"
    counts = out_dir / f"recorded_{bag.name}.json"
    params = {"bag": str(rec_bag), "topics": "/state:torsion_msgs/msg/State", "stats_period_s": 0.2,
              "discovery_period_s": 0.1, "stats_file": str(counts)}
    if niceness:
        params["niceness"] = niceness
    with Proc("torsion_control", "recorder", params=params) as rec:
        wait_in_log(rec, r"recording /state", 30)
        played = out_dir / f"played_{bag.name}.json"
        with Proc("torsion_control", "player", params={
                "bag": str(bag), "rate": 1.0, "publish_clock": False, "wait_for_subscribers_s": 30.0,
                "start_delay_s": 1.0, "stats_file": str(played)}, env=pub_env) as player:
            wait_in_log(rec, r"matched /state: 1 publisher", 30)
            ps = psutil.Process(rec.pid)
            cpu0 = ps.cpu_times()
            player.wait(300)
            f = read_figures(played, player)
            achieved, wall = f["played_messages"] / f["wall_s"], float(f["wall_s"])
        # let the recorder drain what is queued, then stop it
        last, still = -1, 0
        while still < 3:
            time.sleep(0.2)
            n = _recorded(counts)
            still = still + 1 if n == last else 0
            last = n
        cpu1 = ps.cpu_times()
        rss = ps.memory_info().rss
        rec.stop()
    recorded = int(read_figures(counts, rec)["recorded_messages"])
    contiguous = False
    if recorded:
        k = field_arrays(rec_bag, "/state", ["sample_index"])["sample_index"]
        contiguous = bool(k.size == count and (k == range(count)).all())
    cpu_s = (cpu1.user + cpu1.system) - (cpu0.user + cpu0.system)
    return {"achieved_msgs_per_s": achieved, "recorded": recorded, "lost": count - recorded,
            "lossless": recorded == count and contiguous, "recorder_cpu_s": cpu_s, "publish_wall_s": wall,
            "recorder_rss_mib": rss / 2**20}


def run(args: argparse.Namespace) -> dict[str, Any]:
    count = int(args.count)
    out_dir = Path(tempfile.mkdtemp(prefix="torsion-bench-record-"))
    try:
        fast = out_dir / "fast"
        _state_bag(fast, count, 1, args.publisher_depth)
        # 1. the publisher alone
        pub_env = {"RMW_FASTRTPS_PUBLICATION_MODE": args.publication_mode}
        with Proc("torsion_control", "player", params={"bag": str(fast), "rate": 1.0, "publish_clock": False,
                                                        "stats_file": str(out_dir / "played.json")},
                  env=pub_env) as player:
            player.wait(300)
            f = read_figures(out_dir / "played.json", player)
            pub_max = f["played_messages"] / f["wall_s"]
        # 2. with the recorder: at the publisher's maximum, then lower target rates until lossless
        runs = []
        targets = [0.0] + sorted({float(r) for r in args.rates.split(",") if r.strip()}, reverse=True)
        best = None
        for target in targets:
            if target and target >= pub_max:
                continue
            bag = fast if not target else out_dir / f"r{int(target)}"
            if target:
                _state_bag(bag, count, int(round(1e9 / target)), args.publisher_depth)
            r = _run_with_recorder(bag, out_dir, count, args.niceness, pub_env)
            r["target_msgs_per_s"] = target or "max"
            runs.append(r)
            if r["lossless"]:
                best = r
                break
        floor = min(FLOOR_MSGS_PER_S, pub_max)
        out = {"count": count, "publisher_max_msgs_per_s": pub_max, "floor_msgs_per_s": floor,
               "lossless_msgs_per_s": best["achieved_msgs_per_s"] if best else 0.0,
               "meets_floor": bool(best and best["achieved_msgs_per_s"] >= floor),
               "recorder_cpu_percent": 100.0 * best["recorder_cpu_s"] / best["publish_wall_s"] if best else None,
               "recorder_cpu_us_per_msg": 1e6 * best["recorder_cpu_s"] / count if best else None,
               "recorder_rss_mib": best["recorder_rss_mib"] if best else None,
               "niceness": args.niceness, "publication_mode": args.publication_mode,
               "publisher_depth": args.publisher_depth,
               "runs": [dict(r) for r in runs]}
        if args.keep:
            out["bag_dir"] = str(out_dir)
        return out
    finally:
        if not args.keep:
            shutil.rmtree(out_dir, ignore_errors=True)
