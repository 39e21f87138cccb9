"""Plant simulation node: the m-inertia chain (optional motor electrics) paced by a
torsion.sim.PlantRunner (lockstep: State k + 1 once the Command answering k arrives; realtime: a
wall-clock tick, the last command held, 0 after ``command_timeout_s``) and wired to topics. One State
source per domain: another plant or rig driver on its ROS_DOMAIN_ID is refused in one line, exit 2.

    ros2 run torsion_plant plant --ros-args -p params:=lofaro2008 -p mode:=lockstep
"""
from __future__ import annotations

from typing import Any

from rclpy.node import Node

import torsion_ros as ros
from torsion import params as params_mod
from torsion.gate import CommandGate
from torsion.jsonio import write_json_atomic
from torsion.model import ChainModel
from torsion.sched import ask_fifo, scheduling_line
from torsion.sim import PlantSim
from torsion.sim.keys import PLANT_KEYS, PLANT_LIVE, check_plant_params
from torsion.sim.runner import PlantRunner
from torsion_msgs.msg import Command
from torsion_ros.foreign import Tally
from torsion_ros.params import ParamError, explain

CLASH_WAIT_S = 0.5   # wall s after it is built before a plant starts, looking for another State source

SCHEMA = ros.ParamSchema(PLANT_KEYS, live=PLANT_LIVE, check=lambda p: check_plant_params(p, ParamError))


class PlantNode(Node):
    def __init__(self, **node_kw: Any) -> None:
        super().__init__("plant", automatically_declare_parameters_from_overrides=False, **node_kw)
        p = self.p = SCHEMA.declare(self, apply=self.apply_params)
        try:
            model = ChainModel(params_mod.load(p["params"]), p["input"])
            sim = PlantSim(model, p["control_period_s"], p["integration_step_s"] or None)
            self.run = PlantRunner(sim, CommandGate(p["input"], p["command_limit"]), lockstep=p["mode"] == "lockstep",
                                   command_timeout_s=p["command_timeout_s"], duration_s=p["duration_s"])
        except ValueError as err:
            raise ValueError(explain(self, err, SCHEMA.entries)) from err
        self.refused, self.exit_code = Tally(self, ros.COMMAND_TOPIC), 0
        self.out = ros.PlantOutputs(self, model, sim.T, publish_clock=p["publish_clock"],
                                    joint_states_every=p["joint_states_every"])
        self.start_gate = ros.StartGate(self, self.out.state_pub, "plant", CLASH_WAIT_S)   # one State source per domain
        self.create_timer(0.05, self.out.look)     # /clock and JointState: written while read
        self.hot_subscriptions = [self.create_subscription(Command, ros.COMMAND_TOPIC, self.on_command, ros.CONTROL_QOS)]
        self.ticker: ros.TickThread | None
        self.tick_settings: dict[str, Any]
        self.ticker, self.tick_settings, self.scheduling = None, {}, "(asked in the tick thread)"
        if self.run.lockstep:
            self.create_timer(0.05, self.watch_lockstep)
        else:     # the tick (torsion_ros.every_period): a SCHED_FIFO thread with rt_priority, else the hot loop
            self.ticker, self.tick_settings["tick"] = ros.every_period(self, sim.T, self.tick_realtime, p["rt_priority"])
            if self.ticker is None:
                self.say_scheduling(*ask_fifo(p["rt_priority"], "rt_priority 0"))
        self.get_logger().info(self.run.describe(self.out.names))

    def apply_params(self, changed: set[str]) -> None:
        """A live change (torsion_ros.params), between two steps: the loop's executor turn."""
        p, run = self.p, self.run
        if "joint_states_every" in changed:
            self.out.set_joint_states_every(p["joint_states_every"])
        if "command_limit" in changed:       # a new saturation; the counters go on
            run.gate = run.gate.with_limit(p["command_limit"])
        if "duration_s" in changed:
            run.set_duration(p["duration_s"])
        run.command_timeout_s = p["command_timeout_s"]
        self.out.look()

    def publish_state(self) -> None:
        self.out.publish(self.run.sim, self.run.gate.counters, electrics=self.run.gate.input != "torque")

    def stepped(self) -> None:
        """After a step: State k + 1, or the end: its figures logged and written to ``stats_file``."""
        end = self.run.at_end()
        if end is None:
            if not self.run.done:
                self.publish_state()
            return
        lines, figs = self.run.end_figures(end, rt_scheduling=self.scheduling, **self.tick_settings)
        ros.log_lines(self.get_logger(), lines)
        if self.p["stats_file"]:
            write_json_atomic(self.p["stats_file"], figs)

    def say_scheduling(self, got: bool, how: str) -> None:
        self.scheduling = how
        ros.log_lines(self.get_logger(), [scheduling_line(self.p["rt_priority"], got, how)])

    # --- commands, timers ----------------------------------------------------
    def on_command(self, cmd: Command) -> None:
        v, stepped, lines = self.run.command(cmd.mode, cmd.value, cmd.state_index)
        if v is not None and v.reason:  # counted; said once per kind with who publishes, then summarised
            self.refused.note(v.kind, v.reason, level="warning" if v.accepted else "error")
        ros.log_lines(self.get_logger(), lines)
        if stepped:
            self.stepped()

    def on_fatal(self, err: Exception) -> None:
        """An escaped exception (this node's or another's in the same process): hold zero (the safe state)."""
        self.run.fault()

    @property
    def done(self) -> bool:
        return self.run.done

    def may_start(self, readers: int, commanders: bool = True) -> bool:
        """Start now (torsion_ros.StartGate)? Another State source on the domain: exit 2."""
        if self.run.done or not self.start_gate.open(readers, commanders):
            if self.start_gate.clashed:
                self.exit_code = 2
                self.run.fault()
            return False
        self.run.start()
        self.out.look()
        return True

    def watch_lockstep(self) -> None:
        if not self.run.started:
            if self.may_start(max(1, self.p["wait_for_subscribers"]), self.count_publishers(ros.COMMAND_TOPIC) > 0):
                self.publish_state()
            return
        again, lines = self.run.watch()
        ros.log_lines(self.get_logger(), lines)
        if again:
            self.publish_state()

    def tick_realtime(self) -> None:
        if self.run.done:
            return
        if not self.run.started:
            if self.may_start(self.p["wait_for_subscribers"]):
                if self.ticker is not None:
                    self.tick_settings["gil_switch_interval_s"] = self.ticker.switch_interval_s
                    self.say_scheduling(self.ticker.scheduling.startswith("SCHED_FIFO"), self.ticker.scheduling)
                self.get_logger().info(f"realtime clock started: {self.out.state_pub.get_subscription_count()} state "
                                       "reader(s) matched")
                self.publish_state()     # State 0 at the clock's start, as in lockstep; each later tick steps
            return
        ros.log_lines(self.get_logger(), self.run.tick())
        self.stepped()

    def close(self) -> None:
        """Before the node goes: let every subscriber (a recorder) acknowledge what was sent."""
        ros.wait_acked(self.out.publishers(), 5.0, self.get_logger())


def main(args: list[str] | None = None) -> int:
    return ros.run(PlantNode, args)
