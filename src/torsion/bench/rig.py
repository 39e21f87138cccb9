"""``torsion bench rig``: the rig driver's loop rate against the serial links' limit (docs/rig-protocols.md).

Runs the rig emulator in its own process (two AD4-B at 9600 baud, the MVP
2001 at 38400 baud by default, byte-timed) and the driver core in this one,
answering every sample with a duty command (a sine, as an open-loop sweep
would) straight from the sample callback, and measures the achieved cycle.

The link limit is computed from bytes per cycle and baud (8N1: 10 bits a
byte) on the busiest port: an encoder read is 1 request + 4 reply bytes on
each AD4-B port (both polled at once, so one of them sets the cycle), the
duty ``1 W 2047\\r`` 9 bytes on the drive port:
``link_limit_hz = 1 / max(5 * 10 / encoder_baud, 9 * 10 / drive_baud)``
(192 Hz at 9600/38400; the thesis managed 142 Hz). The adapter's turnaround
(emulator ``--encoder-turnaround-s``, 100 us by default, undocumented for the
real AD4-B) is not part of the limit, so ratio < 1 includes it.
Floor: ratio >= 0.9. ``loop_hz`` is samples over elapsed time (every stall of
the machine counts); ``median_loop_hz`` is the typical cycle. Jitter: p99 of
|period - median period|. The 1-minute load average is reported because a
shared 2-core machine stalls the loop for tens of ms now and then.
"""
from __future__ import annotations

import argparse
import math
import os
import time
from typing import Any

import numpy as np

from torsion.rig.driver import DriverConfig, RigDriver, RigSample
from torsion.rig.emulator import EmulatorProcess

FLOOR = 0.9
THESIS_HZ = 142.0


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--duration-s", type=float, default=10.0, help="measured run length, s (default 10)")
    p.add_argument("--encoder-baud", type=int, default=9600)
    p.add_argument("--drive-baud", type=int, default=38400)
    p.add_argument("--turnaround-s", type=float, default=100e-6, help="emulated AD4-B turnaround, s")
    p.add_argument("--rt-priority", type=int, default=5,
                   help="SCHED_FIFO priority of the driver's serial threads (0 = normal scheduling); "
                        "the emulator runs at 10")
    p.add_argument("--amplitude", type=float, default=0.05, help="duty sine amplitude")


def run(args: argparse.Namespace) -> dict[str, Any]:
    with EmulatorProcess("--encoder-baud", str(args.encoder_baud), "--drive-baud", str(args.drive_baud),
                         "--encoder-turnaround-s", str(args.turnaround_s)) as emu:
        cfg = DriverConfig(motor_port=emu.info["motor_encoder"], load_port=emu.info["load_encoder"],
                           drive_port=emu.info["drive"], encoder_baud=args.encoder_baud, drive_baud=args.drive_baud,
                           command_timeout_s=0.5, rt_priority=args.rt_priority)
        t_samples: list[float] = []
        holder: dict[str, Any] = {}

        def on_sample(s: RigSample) -> None:
            t_samples.append(s.t_s)
            holder["drv"].command(2, args.amplitude * math.sin(20.0 * s.t_s), s.index)

        drv = RigDriver(cfg, on_sample)
        holder["drv"] = drv
        drv.start()
        time.sleep(0.5)                       # connect and settle
        n0 = len(t_samples)
        time.sleep(args.duration_s)
        n1 = len(t_samples)
        drv.stop()
        trace = emu.trace()
    t = np.array(t_samples[n0:n1])
    per = np.diff(t)
    if per.size < 10:
        raise RuntimeError(f"the rig loop produced only {t.size} samples in {args.duration_s} s")
    med = float(np.median(per))
    loop_hz = float((t.size - 1) / (t[-1] - t[0]))
    limit = cfg.link_limit_hz()
    enc = dict(vars(drv.ports["motor_encoder"].counters))
    w_sent = sum(1 for r in trace if r.get("port") == "drive" and r.get("cmd") == "W")
    return {
        "loop_hz": loop_hz,
        "link_limit_hz": limit,
        "ratio": loop_hz / limit,
        "p99_jitter_us": float(np.percentile(np.abs(per - med), 99) * 1e6),
        "floor_ratio": FLOOR,
        "meets_floor": bool(loop_hz / limit >= FLOOR),
        "thesis_loop_hz": THESIS_HZ,
        "median_loop_hz": 1.0 / med,
        "median_ratio": (1.0 / med) / limit,
        "median_period_ms": med * 1e3,
        "p1_period_ms": float(np.percentile(per, 1) * 1e3),
        "p99_period_ms": float(np.percentile(per, 99) * 1e3),
        "max_period_ms": float(per.max() * 1e3),
        "wire_time_per_cycle_ms": 1e3 / limit,
        "encoder_turnaround_s": args.turnaround_s,
        "encoder_bytes_per_cycle": cfg.encoder_bytes_per_cycle,
        "drive_bytes_per_cycle": cfg.drive_bytes_per_cycle(),
        "encoder_baud": args.encoder_baud,
        "drive_baud": args.drive_baud,
        "samples": int(t.size),
        "missed_cycles": drv.counters.missed_cycles,
        "encoder_timeouts": enc["timeouts"],
        "drive_w_commands_sent": w_sent,
        "rt_priority": args.rt_priority,
        "load_average_1min": os.getloadavg()[0],   # other work on this machine stretches the tail
        "cpus": os.cpu_count(),
    }
