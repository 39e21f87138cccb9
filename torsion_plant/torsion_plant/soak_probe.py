"""Outside subscriber of ``torsion bench soak``: what a reader in another process receives, per minute.

Subscribes ``state`` and ``command`` (CONTROL_QOS, as the plant and the recorder) and prints, every
``every_s`` (60) from its first State and once more when stopped, one line per period::

    soak_probe period=3 state=60000 command=60000 state_gaps=0 command_gaps=0 p99_us=41.2 max_us=380.0

``state_gaps``/``command_gaps``: sample indices missing between consecutive messages (lost to this reader);
``p99_us``/``max_us``: |receive interval - control_period_s| of State in this process, microseconds.
With ``figures_file``, the same figures are appended to it as one JSON line a period (what the
benchmark reads).
"""
from __future__ import annotations

import time

import numpy as np
import numpy.typing as npt
from rclpy.node import Node

from torsion.jsonio import append_json_line
from torsion_msgs.msg import Command, State
from torsion_ros import run
from torsion_ros.qos import COMMAND_TOPIC, CONTROL_QOS, STATE_TOPIC


class SoakProbe(Node):
    def __init__(self) -> None:
        super().__init__("soak_probe")
        self.every_s = float(self.declare_parameter("every_s", 60.0).value)
        self.period_s = float(self.declare_parameter("control_period_s", 1e-3).value)
        self.figures_file = str(self.declare_parameter("figures_file", "").value)
        self.done = False
        self.hot_subscriptions = [self.create_subscription(State, STATE_TOPIC, self.on_state, CONTROL_QOS),
                                  self.create_subscription(Command, COMMAND_TOPIC, self.on_command, CONTROL_QOS)]
        self.t0: float | None = None
        self.period = 0
        self._reset()
        self.last_k: int | None = None
        self.last_c: int | None = None
        self.create_timer(0.5, self.on_timer)
        self.get_logger().info("soak probe listening")

    def _reset(self) -> None:
        self.n_state = self.n_cmd = self.gaps_state = self.gaps_cmd = 0
        self.rx: list[int] = []

    def on_state(self, s: State) -> None:
        now = time.monotonic_ns()
        if self.t0 is None:
            self.t0 = now / 1e9
        k = int(s.sample_index)
        if self.last_k is not None and k > self.last_k + 1:
            self.gaps_state += k - self.last_k - 1
        self.last_k = k
        self.n_state += 1
        self.rx.append(now)

    def on_command(self, c: Command) -> None:
        k = int(c.state_index)
        if self.last_c is not None and k > self.last_c + 1:
            self.gaps_cmd += k - self.last_c - 1
        self.last_c = k
        self.n_cmd += 1

    def on_timer(self) -> None:
        if self.t0 is not None and time.monotonic() - self.t0 >= (self.period + 1) * self.every_s:
            self.report()

    def report(self) -> None:
        # the ns intervals are exact in float64 (numpy's int64 / float division converts the same way)
        intervals_us: npt.NDArray[np.float64] = np.diff(np.asarray(self.rx, dtype=np.int64)).astype(np.float64) / 1e3
        d = np.abs(intervals_us - self.period_s * 1e6)
        p99 = float(np.percentile(d, 99)) if d.size else float("nan")
        mx = float(d.max()) if d.size else float("nan")
        self.period += 1
        figs = {"period": self.period, "state": self.n_state, "command": self.n_cmd, "state_gaps": self.gaps_state,
                "command_gaps": self.gaps_cmd, "p99_us": p99, "max_us": mx}
        print(" ".join(["soak_probe", *(f"{k}={v:.1f}" if isinstance(v, float) else f"{k}={v}" for k, v in figs.items())]),
              flush=True)
        if self.figures_file:
            append_json_line(self.figures_file, figs)
        last = self.rx[-1:] if self.rx else []
        self._reset()
        self.rx = last

    def close(self) -> None:
        if self.n_state or self.n_cmd:
            self.report()


def main(args: list[str] | None = None) -> int:
    return run(SoakProbe, args)
