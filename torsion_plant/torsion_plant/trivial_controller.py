"""Trivial feedback node for tests and benchmarks: answers every State k with
Command(k, mode, -kp * position[0] - kd * velocity[0] + offset). Not a
remedy for anything; it exists so the plant can be driven in lockstep
without the controller suite.
"""
from __future__ import annotations

from typing import Any

from rclpy.node import Node

from torsion_msgs.msg import Command, State
from torsion_ros import COMMAND_TOPIC, CONTROL_QOS, STATE_TOPIC, ParamSchema, run

SCHEMA = ParamSchema({
    "kp": (0.0, "position gain, command units per rad"),
    "kd": (0.0, "velocity gain, command units per rad/s"),
    "offset": (0.0, "constant added to the command (a torque step when kp = kd = 0), command units"),
    "mode": (0, "Command.mode: 0 torque, 1 voltage, 2 duty"),
    "executor": ("single", "single | events"),
}, live=dict.fromkeys(("kp", "kd", "offset"), "from the next State"))


class TrivialController(Node):
    def __init__(self, **node_kw: Any) -> None:
        super().__init__("trivial_controller", **node_kw)
        self.p = SCHEMA.declare(self)
        self.pub = self.create_publisher(Command, COMMAND_TOPIC, CONTROL_QOS)
        self.cmd = Command(mode=self.p["mode"])
        self.hot_subscriptions = [self.create_subscription(State, STATE_TOPIC, self.on_state, CONTROL_QOS)]

    def on_state(self, s: State) -> None:
        c = self.cmd
        c.header.stamp = s.header.stamp
        c.state_index = s.sample_index
        c.value = -self.p["kp"] * s.position[0] - self.p["kd"] * s.velocity[0] + self.p["offset"]
        self.pub.publish(c)

    def on_fatal(self, err: Exception) -> None:
        """An escaped exception: zero command for the last sample (the safe state)."""
        if self.context.ok():
            self.cmd.value = 0.0
            self.pub.publish(self.cmd)


def main(args: list[str] | None = None) -> int:
    return run(TrivialController, args)
