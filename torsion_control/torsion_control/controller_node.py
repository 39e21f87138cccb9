"""The controller node shared by every law (one short executable per law calls ``main_for``).

    ros2 run torsion_control p_controller --ros-args --params-file <share>/torsion_control/config/p.yaml

Subscribes ``state`` (torsion_msgs/State) and ``reference`` (torsion_msgs/Reference),
publishes ``command`` (torsion_msgs/Command, answering each State's sample_index
in the law's mode) and ``controller_status`` (torsion_msgs/ControllerStatus,
latched). Topic names are relative so a namespace or a remap (e.g.
command:=command_raw) moves them. Parameters: torsion.laws.config NODE_KEYS
plus the law's LAW_KEYS (one YAML file per law in config/); unknown ones are
rejected. Only ``enabled`` may change at run time (true after false resets
the law and clears a fault); the others are read-only (torsion_ros.params). All decisions are torsion.laws.supervisor's.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any

from rclpy.exceptions import ParameterException
from rclpy.node import Node

from torsion.errors import TorsionError
from torsion.laws.config import LAW_KEYS, NODE_KEYS
from torsion.laws.supervisor import Decision, Supervisor
from torsion_msgs.msg import Command, ControllerStatus, Reference, State
from torsion_ros import (
    COMMAND_TOPIC,
    CONTROL_QOS,
    LATCHED_QOS,
    RECORDED_QOS,
    REFERENCE_TOPIC,
    STATE_TOPIC,
    ParamSchema,
    measurement,
    run,
    wait_acked,
)

if TYPE_CHECKING:
    from builtin_interfaces.msg import Time

STATUS_TOPIC = "controller_status"
MODE = {"torque": Command.MODE_TORQUE, "voltage": Command.MODE_VOLTAGE, "duty": Command.MODE_DUTY}


class ControllerNode(Node):
    def __init__(self, law: str, **node_kw: Any) -> None:
        super().__init__(f"{law}_controller", **node_kw)
        self.law_name = law
        try:
            self.p = ParamSchema({**NODE_KEYS, **LAW_KEYS[law]}, live={
                "enabled": "at once: false commands 0 (DISABLED), true after false resets the law and clears a fault"},
            ).declare(self, apply=self.apply_params)
            self.sup = Supervisor(law, self.p)
        except (ParameterException, TorsionError) as err:
            raise ValueError(f"{law}_controller: {err}") from err
        self.cmd = Command(mode=MODE[self.sup.mode])
        self.status = ControllerStatus(law=law)
        self.every = max(1, int(self.p["status_every"]))
        self.cmd_pub = self.create_publisher(Command, COMMAND_TOPIC, RECORDED_QOS)
        self.status_pub = self.create_publisher(ControllerStatus, STATUS_TOPIC, LATCHED_QOS)
        self.pending_stamp: Time | None = None
        self.last_stamp: Time | None = None
        # Reference first: in one process the hot loop drains the subscriptions in this order, and the
        # analyzer (before this node) has just published Reference k for State k; taken after State k,
        # State k would be answered with Reference k-1, one sample late (on the rig, without
        # reference_lockstep: a phase lag of w x one loop period against the designed closed loop)
        self.hot_subscriptions = [self.create_subscription(Reference, REFERENCE_TOPIC, self.on_reference, CONTROL_QOS),
                                  self.create_subscription(State, STATE_TOPIC, self.on_state, CONTROL_QOS)]
        self.publish_status()
        self.get_logger().info(f"{law} law, {self.sup.mode} command, {self.sup.state_name}, "
                               f"reference_lockstep {self.sup.reference_lockstep}")

    def on_state(self, s: State) -> None:
        d = self.sup.on_measurement(s.sample_index, s.dt_s, measurement(s), s.current_measured)
        if d is None:
            self.pending_stamp = s.header.stamp
        else:
            self.answer(d, s.header.stamp)

    def on_reference(self, r: Reference) -> None:
        d = self.sup.on_reference(r.sample_index, r.position, r.velocity, r.acceleration)
        if d is not None:
            self.answer(d, self.pending_stamp)

    def answer(self, d: Decision, stamp: Time | None) -> None:
        c = self.cmd
        if stamp is not None:
            c.header.stamp = stamp
            self.last_stamp = stamp
        c.state_index, c.value = d.sample_index, d.value
        self.cmd_pub.publish(c)
        if d.log:
            self.get_logger().error(f"FAULT, command held at 0: {d.log}")
        if d.changed or self.sup.steps % self.every == 0:
            self.publish_status()

    def publish_status(self) -> None:
        st, sup = self.status, self.sup
        if self.last_stamp is not None:
            st.header.stamp = self.last_stamp
        st.state, st.reason, st.steps, st.saturated = sup.state, sup.reason, sup.steps, sup.saturated
        st.last_command, st.error = float(sup.last_command), float(sup.error)
        self.status_pub.publish(st)

    def apply_params(self, changed: set[str]) -> None:
        """A live change (torsion_ros.params; only ``enabled`` is live), between two States."""
        if "enabled" in changed and self.sup.enable(self.p["enabled"]):
            self.get_logger().info(f"{'enabled' if self.p['enabled'] else 'disabled'}: {self.sup.state_name}")
            self.publish_status()

    def close(self) -> None:
        wait_acked((self.cmd_pub,), 2.0)        # a recorder that lags gets the last commands

    def on_fatal(self, err: Exception) -> None:
        """Escaped exception: zero command for the last sample, FAULT status with the reason."""
        self.sup.fault(f"{type(err).__name__}: {err}")
        if not self.context.ok():   # shutting down (SIGINT): nothing left to publish on
            return
        self.cmd.value = 0.0
        self.cmd_pub.publish(self.cmd)
        self.publish_status()


def main_for(law: str, args: list[str] | None = None) -> int:
    return run(lambda: ControllerNode(law), args)
