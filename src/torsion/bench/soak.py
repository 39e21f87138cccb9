"""``torsion bench soak --minutes N``: a realtime 1 kHz composed run for N minutes, figures per minute.

One container process (torsion_plant ``soak_container``: the torsion_ros container plus a line of
process figures a minute) runs the recorder, a trivial controller and the plant (realtime, 1 kHz,
``duration_s`` = 60 N); an outside subscriber in another process (torsion_plant ``soak_probe``)
reads ``state`` and ``command`` as any other reader would. Per minute:

- ``rss_mib``, ``objects``: the container's resident memory and the objects its garbage collector
  tracks (``len(gc.get_objects())``);
- ``state``/``command`` recorded in the bag and received by the probe; ``lost_bag``/``lost_probe``:
  sample indices missing (a gap in ``sample_index`` / ``state_index``);
- ``p99_us``/``max_us``: |interval - 1 ms| of the States as the recorder logged them (the container's
  own receive time, in the plant's loop pass), and ``probe_p99_us`` as the outside reader got them.

Totals: bag size against the expected (the messages' CDR bytes plus MCAP's 31-byte message record
each), and the floors: RSS growth after the first minute <= 5 MiB, 0 messages lost, every minute's
p99 <= 2x the first minute's. On a shared machine the jitter figures carry its load (given as
``load_avg`` at the start and the end).
"""
from __future__ import annotations

import argparse
import math
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from torsion.bench._proc import Proc
from torsion.jsonio import read_json_lines

RSS_GROWTH_FLOOR_MIB = 5.0
P99_RATIO_FLOOR = 2.0
MESSAGE_RECORD_BYTES = 31    # MCAP message record: opcode 1, length 8, channel 2, sequence 4, log/publish times 16


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--minutes", type=float, default=60.0, help="run length, minutes (default 60)")
    p.add_argument("--rate-hz", type=float, default=1000.0, help="plant rate, Hz (default 1000)")
    p.add_argument("--period-s", type=float, default=60.0, help="figures every this many s (default 60: a minute)")
    p.add_argument("--rt-priority", type=int, default=0, help="SCHED_FIFO priority the plant asks for (default 0)")
    p.add_argument("--keep", help="keep the bag and the logs in this folder (default: a temporary one)")


def _periods(path: Path) -> list[dict[str, float]]:
    """A figures file (JSON Lines, a period a line) as numbers (a missing figure, JSON null, is nan)."""
    return [{k: math.nan if v is None else float(v) for k, v in row.items()} for row in read_json_lines(path)]


def _per_period(bag: Path, period_s: float, dt_s: float) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    from torsion.bag import field_arrays, info
    st = field_arrays(bag, "/state", ["sample_index"])
    cm = field_arrays(bag, "/command", ["state_index"])
    t = st["log_time_ns"]
    t0 = int(t[0]) if t.size else 0
    rows: list[dict[str, Any]] = []
    n_periods = int(np.ceil((int(t[-1]) - t0) / (period_s * 1e9))) if t.size else 0
    k, c = st["sample_index"].astype(np.int64), cm["state_index"].astype(np.int64)
    for i in range(n_periods):
        sel = (t >= t0 + i * period_s * 1e9) & (t < t0 + (i + 1) * period_s * 1e9)
        ts, ks = t[sel], k[sel]
        csel = (cm["log_time_ns"] >= t0 + i * period_s * 1e9) & (cm["log_time_ns"] < t0 + (i + 1) * period_s * 1e9)
        jit = np.abs(np.diff(ts) / 1e3 - dt_s * 1e6)
        rows.append({"state": int(ks.size), "command": int(csel.sum()),
                     "p99_us": float(np.percentile(jit, 99)) if jit.size else float("nan"),
                     "max_us": float(jit.max()) if jit.size else float("nan")})
    lost_state = int((k.max() + 1 - np.unique(k).size) if k.size else 0)
    lost_cmd = int((c.max() + 1 - np.unique(c).size) if c.size else 0)
    inf = info(bag)
    from torsion.bag import read_messages
    payload = sum(len(m.cdr) + MESSAGE_RECORD_BYTES for m in read_messages(bag))
    totals = {"bag_bytes": int(inf["size_bytes"]), "bag_expected_bytes": int(payload),
              "bag_size_ratio": inf["size_bytes"] / payload if payload else float("nan"),
              "bag_state": int(k.size), "bag_command": int(c.size), "lost_state": lost_state,
              "lost_command": lost_cmd, "state_first": int(k.min()) if k.size else -1,
              "state_last": int(k.max()) if k.size else -1}
    return rows, totals


def run(args: argparse.Namespace) -> dict[str, Any]:
    import yaml
    seconds = args.minutes * 60.0
    dt = 1.0 / args.rate_hz
    tmp_ctx = tempfile.TemporaryDirectory(prefix="torsion-bench-soak-") if not args.keep else None
    folder = Path(args.keep or tmp_ctx.name)  # type: ignore[union-attr]
    folder.mkdir(parents=True, exist_ok=True)
    bag = folder / "bag"
    pf = folder / "soak.yaml"
    topics = "state:torsion_msgs/msg/State,command:torsion_msgs/msg/Command"
    pf.write_text(yaml.safe_dump({
        "recorder": {"ros__parameters": {"bag": str(bag), "topics": topics}},
        "trivial_controller": {"ros__parameters": {"kp": 1.0, "kd": 0.01}},
        "plant": {"ros__parameters": {"mode": "realtime", "control_period_s": dt, "duration_s": seconds,
                                      "rt_priority": args.rt_priority, "wait_for_subscribers": 3,
                                      "joint_states_every": 0}}}))
    cont_file, probe_file = folder / "container_figures.jsonl", folder / "probe_figures.jsonl"
    for f in (cont_file, probe_file):
        f.unlink(missing_ok=True)
    env = {"TORSION_SOAK_EVERY_S": str(args.period_s), "TORSION_SOAK_FIGURES": str(cont_file)}
    load0 = os.getloadavg()
    t_wall = time.monotonic()
    try:
        with Proc("torsion_plant", "soak_probe", params={"every_s": args.period_s, "control_period_s": dt,
                                                         "figures_file": str(probe_file)},
                  log_dir=folder if args.keep else None) as probe:
            with Proc("torsion_plant", "soak_container", args=["recorder", "trivial_controller", "plant",
                                                                "--ros-args", "--params-file", str(pf)],
                      env=env, log_dir=folder if args.keep else None) as c:
                code = c.wait(seconds * 20 + 600)  # a loaded machine runs the realtime plant slower
                clog = c.log()
            probe.stop()
        if code != 0:
            raise RuntimeError(f"soak container exited {code}:\n{clog[-3000:]}")
        rows, totals = _per_period(bag, args.period_s, dt)
        cont, prb = _periods(cont_file), _periods(probe_file)
    finally:
        if tmp_ctx is not None:
            tmp_ctx.cleanup()
    for i, r in enumerate(rows):
        r["period"] = i + 1
        if i < len(cont):
            r["rss_mib"], r["objects"] = cont[i]["rss_mib"], int(cont[i]["objects"])
        if i < len(prb):
            r["probe_state"], r["probe_command"] = int(prb[i]["state"]), int(prb[i]["command"])
            r["lost_probe"] = int(prb[i]["state_gaps"] + prb[i]["command_gaps"])
            r["probe_p99_us"] = prb[i]["p99_us"]
    rss = [r["rss_mib"] for r in rows if "rss_mib" in r]
    p99 = [r["p99_us"] for r in rows]
    full = rows[:-1] if len(rows) > 1 and rows[-1]["state"] < 0.9 * args.period_s * args.rate_hz else rows
    out: dict[str, Any] = {"minutes": args.minutes, "rate_hz": args.rate_hz, "period_s": args.period_s,
                           "wall_s": time.monotonic() - t_wall, "load_avg_start": round(load0[0], 2),
                           "load_avg_end": round(os.getloadavg()[0], 2), **totals}
    out["probe_lost"] = int(sum(r.get("lost_probe", 0) for r in rows))
    out["probe_received_state"] = int(sum(p["state"] for p in prb))
    out["rss_growth_after_first_mib"] = (max(rss[1:]) - rss[0]) if len(rss) > 1 else float("nan")
    out["p99_max_ratio_to_first"] = (max(r["p99_us"] for r in full) / p99[0]) if p99 and p99[0] > 0 else float("nan")
    out["meets_rss_floor"] = bool(out["rss_growth_after_first_mib"] <= RSS_GROWTH_FLOOR_MIB)
    out["meets_loss_floor"] = bool(totals["lost_state"] == 0 and totals["lost_command"] == 0 and out["probe_lost"] == 0
                                   and totals["state_first"] == 0)
    out["meets_jitter_floor"] = bool(out["p99_max_ratio_to_first"] <= P99_RATIO_FLOOR)
    out["table"] = rows
    return out


def table_markdown(res: dict[str, Any]) -> str:
    """The per-period table as Markdown (what docs/faults.md shows)."""
    cols = ["period", "rss_mib", "objects", "state", "command", "p99_us", "max_us", "probe_state", "lost_probe",
            "probe_p99_us"]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in res["table"]:
        lines.append("| " + " | ".join(f"{r[c]:.1f}" if isinstance(r.get(c), float) else str(r.get(c, ""))
                                       for c in cols) + " |")
    return "\n".join(lines)
