"""``torsion bench live``: the live view beside a realtime 1 kHz run, its CPU and what one client misses.

A run is a free-running plant (``--rate-hz``, realtime, ``--seconds``) and the trivial controller,
each a process of its own (as ``torsion bench realtime``). Repeated ``--repeat`` times, interleaved:

1. without the live view;
2. with the ``foxglove`` node in a process of its own and one WebSocket client (this process,
   :mod:`torsion.bench._ws`) subscribed before the plant starts to what the shipped layout shows
   (``/state``, ``/command``, ``/reference``, ``/sweep_progress``, ``/bode``); the plant starts once
   the controller's and the live view's State readers are matched.

CPU: user + system time of each process over the same window of each run (from 1 s after the
plant's clock started to 1 s before its end; start-up imports excluded), as % of one core. Figures
(medians over the repetitions): ``run_cpu_percent`` (plant + controller without the live view),
``with_live_run_cpu_percent`` (the same two processes with it), ``live_cpu_percent`` (the foxglove
node), ``extra_cpu_ratio`` = (plant + controller + foxglove with) / (plant + controller without) - 1
(floor: <= 0.10); and per repetition the States the plant published (``published_states``: its
"duration reached: N samples"), the live view took from DDS (``live_took_states``, its stats_file)
and the client received (distinct sample indices): ``state_dropped`` = taken - received, what the
server dropped at this client (floor: 0), ``state_not_taken`` = published - taken (DDS matching at
the start, the last sample at the plant's exit), ``state_gaps`` (missing sample indices between the
first and the last received).
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path
from typing import Any

from torsion.bench._proc import Proc, median_min_max, peek_figures, read_figures, wait_in_log, wait_until
from torsion.bench.realtime import _plant_params

EXTRA_CPU_FLOOR = 0.10
LAYOUT_TOPICS = ["/state", "/command", "/reference", "/sweep_progress", "/bode"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seconds", type=float, default=10.0, help="run length, s (default 10)")
    p.add_argument("--rate-hz", type=float, default=1000.0, help="plant rate, Hz (default 1000)")
    p.add_argument("--repeat", type=int, default=3, help="interleaved repetitions of each (default 3)")
    p.add_argument("--rt-priority", type=int, default=10, help="SCHED_FIFO priority the plant asks for (default 10)")


def _cpu_s(procs: list[Proc]) -> list[float]:
    import psutil
    out = []
    for p in procs:
        t = psutil.Process(p.pid).cpu_times()
        out.append(t.user + t.system + t.children_user + t.children_system)
    return out


def _one(seconds: float, rate_hz: float, rt_priority: int, live: bool) -> dict[str, Any]:
    from torsion.bench._ws import FoxgloveClient
    procs: list[Proc] = []
    client = None
    tmp = tempfile.TemporaryDirectory(prefix="torsion-bench-live-")
    try:
        if live:
            live_file = Path(tmp.name) / "live.json"
            fox = Proc("torsion_control", "foxglove", params={"port": 0, "control_period_s": 1.0 / rate_hz,
                                                               "stats_file": str(live_file)})
            procs.append(fox)
            port = int(wait_until(fox, lambda: (peek_figures(live_file) or {}).get("port"),   # once it serves
                                  f"port in {live_file}", 120))
            client = FoxgloveClient(port)
            client.read_advertise(set(LAYOUT_TOPICS))
            client.subscribe(LAYOUT_TOPICS)
        ctl = Proc("torsion_plant", "trivial_controller", params={"kp": 1.0, "kd": 0.01})
        params = _plant_params(seconds, rate_hz, rt_priority, Path(tmp.name) / "ticks.json", readers=2 if live else 1)
        plant = Proc("torsion_plant", "plant", params=params)
        procs += [ctl, plant]
        wait_in_log(plant, r"realtime clock started", 120)
        t0 = time.monotonic()
        window = max(0.5, seconds - 2.0)
        time.sleep(1.0)
        c0, w0 = _cpu_s(procs), time.monotonic()
        time.sleep(max(0.0, t0 + 1.0 + window - time.monotonic()))
        c1, w1 = _cpu_s(procs), time.monotonic()
        plant.wait(seconds + 60)
        out: dict[str, Any] = {}
        pct = [100.0 * (b - a) / (w1 - w0) for a, b in zip(c0, c1)]
        run_pct = sum(pct[-2:])
        out["run_cpu_percent"] = run_pct
        if live and client is not None:
            client.quiet_for(1.0)
            ctl.stop()
            fox = procs[0]
            fox.stop()
            ts = client.typestore()
            k = sorted({int(ts.deserialize_cdr(p, "torsion_msgs/msg/State").sample_index)
                        for _, p in client.messages["/state"]})
            published = int(read_figures(Path(tmp.name) / "ticks.json", plant)["samples"])   # its stats_file
            taken = read_figures(live_file, fox).get("per_topic", {}).get("/state")   # its stats_file
            out.update(live_cpu_percent=pct[0], received_states=len(k),
                       state_gaps=(k[-1] - k[0] + 1 - len(k)) if k else None,
                       first_state=k[0] if k else None, last_state=k[-1] if k else None,
                       live_took_states=int(taken) if taken is not None else None, published_states=published)
            took = out["live_took_states"]
            out["state_dropped"] = None if took is None else took - len(k)
            out["state_not_taken"] = None if (took is None or published is None) else published - took
        return out
    finally:
        if client is not None:
            client.close()
        for p in reversed(procs):
            p.stop()
        tmp.cleanup()


def run(args: argparse.Namespace) -> dict[str, Any]:
    without, with_live = [], []
    for _ in range(max(1, args.repeat)):
        without.append(_one(args.seconds, args.rate_hz, args.rt_priority, live=False))
        with_live.append(_one(args.seconds, args.rate_hz, args.rt_priority, live=True))
    out: dict[str, Any] = {"rate_hz": args.rate_hz, "seconds": args.seconds, "repetitions": len(without)}
    out["run_cpu_percent"], out["run_cpu_percent_min"], out["run_cpu_percent_max"] = median_min_max(
        r["run_cpu_percent"] for r in without)
    out["with_live_run_cpu_percent"] = median_min_max(r["run_cpu_percent"] for r in with_live)[0]
    out["live_cpu_percent"], out["live_cpu_percent_min"], out["live_cpu_percent_max"] = median_min_max(
        r["live_cpu_percent"] for r in with_live)
    ratios = [(w["run_cpu_percent"] + w["live_cpu_percent"]) / o["run_cpu_percent"] - 1.0
              for o, w in zip(without, with_live)]
    out["extra_cpu_ratio"], out["extra_cpu_ratio_min"], out["extra_cpu_ratio_max"] = median_min_max(ratios)
    out["state_dropped"] = [r["state_dropped"] for r in with_live]
    out["state_not_taken"] = [r["state_not_taken"] for r in with_live]
    out["first_last_state"] = [(r["first_state"], r["last_state"]) for r in with_live]
    out["state_gaps"] = [r["state_gaps"] for r in with_live]
    out["received_states"] = [r["received_states"] for r in with_live]
    out["published_states"] = [r["published_states"] for r in with_live]
    out["live_took_states"] = [r["live_took_states"] for r in with_live]
    out["extra_cpu_floor"] = EXTRA_CPU_FLOOR
    out["meets_floor"] = bool(out["extra_cpu_ratio"] <= EXTRA_CPU_FLOOR
                              and all(d == 0 for d in out["state_dropped"]) and not any(out["state_gaps"]))
    return out
