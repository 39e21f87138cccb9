"""A simulated plant's outputs: State every sample, /clock and sensor_msgs/JointState while read.

:class:`PlantOutputs` publishes sample k of a :class:`torsion.sim.PlantSim` as torsion_msgs/State
(first: the controller's critical path starts there), then /clock (simulated time, for
use_sim_time nodes) and every ``joint_states_every``-th sample a JointState (for visualization
tools). /clock and JointState are written only while someone reads them (each write is on the
loop's critical path): ``look()`` counts their readers (the node calls it every 50 ms and before
its start). Message objects are reused; only their fields change.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

from rclpy.node import Node
from rclpy.publisher import Publisher
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from torsion_msgs.msg import State
from torsion_ros.msgs import fill_state, joint_names, set_stamp
from torsion_ros.qos import CLOCK_QOS, JOINT_STATES_TOPIC, RECORDED_QOS, STATE_TOPIC

if TYPE_CHECKING:
    from torsion.gate import GateCounters
    from torsion.model import ChainModel
    from torsion.sim import PlantSim


class PlantOutputs:
    def __init__(self, node: Node, model: ChainModel, dt_s: float, *, publish_clock: bool, joint_states_every: int) -> None:
        self.node, self.m = node, model.params.m
        self.names = joint_names(self.m)
        self.state_pub = node.create_publisher(State, STATE_TOPIC, RECORDED_QOS)
        self.clock_pub = node.create_publisher(Clock, "/clock", CLOCK_QOS) if publish_clock else None
        self.js_pub: Publisher | None = None
        self.msg = State(units=model.params.units, dt_s=dt_s, current_measured=model.has_current,
                         motor_current=math.nan, motor_voltage=math.nan)
        self.clock, self.js = Clock(), JointState(name=self.names, effort=[0.0] * self.m)
        self.clock_read = self.js_read = False
        self.every = 0
        self.set_joint_states_every(joint_states_every)

    def set_joint_states_every(self, every: int) -> None:
        """JointState every ``every`` samples from the next one (0: none)."""
        self.every = int(every)
        if self.every > 0 and self.js_pub is None:
            self.js_pub = self.node.create_publisher(JointState, JOINT_STATES_TOPIC, 10)
        self.look()

    def look(self) -> None:
        self.clock_read = self.clock_pub is not None and self.clock_pub.get_subscription_count() > 0
        self.js_read = self.js_pub is not None and self.every > 0 and self.js_pub.get_subscription_count() > 0

    def publish(self, sim: PlantSim, counters: GateCounters, electrics: bool) -> None:
        """Sample ``sim.k`` (its measurement, stamp t_k) with the command gate's ``counters``."""
        msg = self.msg
        st = msg.header.stamp
        set_stamp(st, sim.t_ns)
        msg.sample_index = sim.k
        fill_state(msg, sim.measurement(), electrics=electrics)
        msg.rejected_commands, msg.saturated_commands = counters.rejected, counters.saturated
        self.state_pub.publish(msg)
        if self.clock_read:
            self.clock.clock = st
            assert self.clock_pub is not None      # clock_read: look() found its readers
            self.clock_pub.publish(self.clock)
        if self.js_read and sim.k % self.every == 0:
            js = self.js
            js.header.stamp, js.position, js.velocity = st, msg.position, msg.velocity
            js.effort[0] = msg.torque
            assert self.js_pub is not None         # js_read: look() found its readers
            self.js_pub.publish(js)

    def publishers(self) -> tuple[Publisher, Publisher | None, Publisher | None]:
        return self.state_pub, self.js_pub, self.clock_pub
