"""Naive rclpy ping-pong, the baseline of `torsion bench lockstep`.

With ``hot:=true`` both sides are served by the hot loop (torsion_ros.loop)
instead: the same messages without the executor's overhead, i.e. the
transport's own floor.

Two processes: ``pingpong --ros-args -p role:=ping -p count:=N`` publishes
std_msgs/Float64 on ``ping`` and waits for the answer on ``pong`` before the
next; ``role:=pong`` answers each. The plain executor (what ``rclpy.spin`` does), default QoS: the
"naive code" figure of docs/ros-setup.md. Ping prints ``round_trips_per_s=...`` (and writes it to
``stats_file`` as JSON when given).
"""
from __future__ import annotations

import time

from rclpy.node import Node
from std_msgs.msg import Float64

from torsion.jsonio import write_json_atomic
from torsion_ros import run


class PingPong(Node):
    def __init__(self) -> None:
        super().__init__("pingpong")
        self.role = self.declare_parameter("role", "pong").value
        self.count = self.declare_parameter("count", 5000).value
        self.hot = self.declare_parameter("hot", False).value  # serve ping/pong from the hot loop
        self.stats_file = self.declare_parameter("stats_file", "").value
        self.n, self.done = 0, False
        if self.role == "ping":
            self.pub = self.create_publisher(Float64, "ping", 10)
            self.sub = self.create_subscription(Float64, "pong", self.on_pong, 10)
            self.timer = self.create_timer(0.05, self.kick)
        else:
            self.pub = self.create_publisher(Float64, "pong", 10)
            self.sub = self.create_subscription(Float64, "ping", self.pub.publish, 10)
        if self.hot:
            self.hot_subscriptions = [self.sub]

    def kick(self) -> None:
        if self.pub.get_subscription_count() and self.count_publishers("pong"):
            self.timer.cancel()
            self.t0 = time.monotonic()
            self.pub.publish(Float64(data=0.0))

    def on_pong(self, msg: Float64) -> None:
        self.n += 1
        if self.n >= self.count:
            dt = time.monotonic() - self.t0
            print(f"round_trips_per_s={self.n / dt:.1f}", flush=True)
            if self.stats_file:
                write_json_atomic(self.stats_file, {"round_trips_per_s": self.n / dt, "round_trips": self.n})
            self.done = True
            return
        self.pub.publish(Float64(data=float(self.n)))


def main(args: list[str] | None = None) -> int:
    # hot false: no hot subscription, so the loop is plain executor.spin_once (what rclpy.spin does)
    return run(PingPong, args)
