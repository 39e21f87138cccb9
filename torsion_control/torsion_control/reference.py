"""Reference publisher: a step or a sine (with exact first and second derivatives) on ``reference``.

    lockstep: true   answer every State k with Reference(sample_index = k, trajectory at t_k = stamp),
                     for controllers with reference_lockstep: true (deterministic closed loop); the
                     latest one is re-sent every resend_s of wall time, so a controller whose
                     subscription matched late is not left waiting
    lockstep: false  publish at rate_hz on the node's clock (sim time with use_sim_time), sample_index 0
"""
from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from torsion.errors import TorsionError
from torsion.laws.trajectory import Trajectory
from torsion_msgs.msg import Reference, State
from torsion_ros import CONTROL_QOS, RECORDED_QOS, REFERENCE_TOPIC, STATE_TOPIC, ParamSchema, run, stamp_ns
from torsion_ros.params import ParamError


def trajectory(p: dict[str, Any]) -> Trajectory:
    try:
        return Trajectory(p["kind"], p["amplitude"], p["w_rad_s"], p["offset"], p["start_s"])
    except TorsionError as err:
        raise ValueError(f"reference: {err}") from err


def check(p: dict[str, Any]) -> None:
    """The reference's checks, at start-up and before a change at run time."""
    trajectory(p)
    if not p["lockstep"] and not p["rate_hz"] > 0:
        raise ParamError("rate_hz", f"must be > 0, got {p['rate_hz']!r}")


if TYPE_CHECKING:
    from builtin_interfaces.msg import Time

TRAJECTORY = "from the next sample (the new trajectory at the same time t: a sine keeps its time origin)"
SCHEMA = ParamSchema({
    "kind": ("step", "step | sine"),
    "amplitude": (0.1, "step height or sine amplitude, rad"),
    "w_rad_s": (10.0, "sine frequency, rad/s"),
    "offset": (0.0, "constant added, rad"),
    "start_s": (0.0, "trajectory start time, s (before it: offset)"),
    "lockstep": (True, "answer each State with the reference for its sample (else free-running at rate_hz)"),
    "rate_hz": (100.0, "free-running publish rate, Hz"),
    "resend_s": (0.25, "lockstep: re-send the latest reference after this much wall time without a new state, s"),
}, live=dict.fromkeys(("kind", "amplitude", "w_rad_s", "offset", "start_s"), TRAJECTORY), check=check)


class ReferenceNode(Node):
    def __init__(self, **node_kw: Any) -> None:
        super().__init__("reference", **node_kw)
        p = self.p = SCHEMA.declare(self, apply=self.apply_params)
        self.traj = trajectory(p)
        self.msg = Reference()
        self.pub = self.create_publisher(Reference, REFERENCE_TOPIC, RECORDED_QOS)
        if p["lockstep"]:
            self.hot_subscriptions = [self.create_subscription(State, STATE_TOPIC, self.on_state, CONTROL_QOS)]
            self.last_wall: float | None = None
            self.create_timer(p["resend_s"], self.resend, clock=Clock(clock_type=ClockType.STEADY_TIME))
        else:
            self.t0: int | None = None
            self.create_timer(1.0 / p["rate_hz"], self.on_timer)
        self.get_logger().info(f"{self.traj} ({'lockstep' if p['lockstep'] else 'free-running'})")

    def apply_params(self, changed: set[str]) -> None:
        """A live change (torsion_ros.params), between two States: the trajectory from then on."""
        self.traj = trajectory(self.p)
        self.get_logger().info(f"{self.traj}")

    def publish(self, k: int, t_s: float, stamp: Time) -> None:
        r = self.traj.at(t_s)
        m = self.msg
        m.header.stamp = stamp
        m.sample_index, m.position, m.velocity, m.acceleration = k, r.position, r.velocity, r.acceleration
        self.pub.publish(m)

    def on_state(self, s: State) -> None:
        self.publish(s.sample_index, stamp_ns(s.header.stamp) * 1e-9, s.header.stamp)
        self.last_wall = time.monotonic()

    def resend(self) -> None:
        if self.last_wall is not None and time.monotonic() - self.last_wall >= self.get_parameter("resend_s").value:
            self.pub.publish(self.msg)

    def on_timer(self) -> None:
        now = self.get_clock().now()
        sim = self.get_parameter("use_sim_time").value
        if self.t0 is None:
            self.t0 = 0 if sim else now.nanoseconds
        self.publish(0, (now.nanoseconds - self.t0) * 1e-9, now.to_msg())


def main(args: list[str] | None = None) -> int:
    return run(ReferenceNode, args)
