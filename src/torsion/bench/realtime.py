"""``torsion bench realtime``: free-running plant at 1 kHz for 10 s with a trivial controller.

Prints the plant's tick-period jitter |t_k - t_{k-1} - T| (p50, p99, max, in
microseconds; ticks on absolute monotonic deadlines in the torsion_ros hot loop), the
same figures for a plain rclpy timer (``--variants``), and the plant node's
resident memory (RSS, MB) sampled during the run.
"""
from __future__ import annotations

import time

from torsion.bench._proc import Proc, figure


def add_arguments(p) -> None:
    p.add_argument("--seconds", type=float, default=10.0, help="run length, s (default 10)")
    p.add_argument("--rate-hz", type=float, default=1000.0, help="plant rate, Hz (default 1000)")
    p.add_argument("--variants", action="store_true", help="also measure a plain rclpy timer")


def measure(seconds: float, rate_hz: float, env: dict | None = None) -> dict:
    import psutil
    pp = {"mode": "realtime", "control_period_s": 1.0 / rate_hz, "duration_s": seconds}
    rss = 0.0
    with Proc("torsion_plant", "trivial_controller", params={"kp": 1.0, "kd": 0.01}, env=env), \
            Proc("torsion_plant", "plant", params=pp, env=env) as plant:
        proc = psutil.Process(plant.pid)
        t_end = time.monotonic() + seconds + 60
        while plant.popen.poll() is None and time.monotonic() < t_end:
            try:
                rss = max(rss, proc.memory_info().rss / 2**20)
            except psutil.NoSuchProcess:
                break
            time.sleep(0.2)
        plant.wait(30)
        log = plant.log()
    return {"p50_jitter_us": figure(log, "p50_jitter_us"), "p99_jitter_us": figure(log, "p99_jitter_us"),
            "max_jitter_us": figure(log, "max_jitter_us"), "achieved_steps_per_s": figure(log, "steps_per_s"),
            "rss_mb": rss}


def run(args) -> dict:
    out = {"rate_hz": args.rate_hz, "seconds": args.seconds, **measure(args.seconds, args.rate_hz)}
    if args.variants:
        v = measure(args.seconds, args.rate_hz, env={"TORSION_HOT_LOOP": "0"})
        out.update({f"rclpy_timer_{k}": val for k, val in v.items()})
    return out
