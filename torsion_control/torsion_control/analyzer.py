"""Frequency-response analyzer node: a torsion.fr.session.AnalyzerSession (stepped sine or chirp, the
injection, the weak loop; docs/analyzer.md) wired to topics: ``state``, ``command_raw``,
``controller_status`` and ``diagnostics`` in; ``excitation``, ``command`` or ``reference``,
``sweep_progress``, ``frequency_point``, ``frequency_response`` and ``result_file`` out.

    ros2 run torsion_control analyzer --ros-args --params-file share/torsion_control/config/analyzer.yaml
"""
from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from rclpy.publisher import Publisher
from std_msgs.msg import Header

import torsion_ros as ros
from torsion.fr.keys import ANALYZER_KEYS, ANALYZER_LIVE
from torsion.fr.session import AnalyzerSession, check_params
from torsion.model import MODE_OF_INPUT
from torsion.sim import CONTROLLER_OUTPUT, PLANT_INPUT, REFERENCE
from torsion_msgs import msg
from torsion_ros.params import ParamError, explain

SCHEMA = ros.ParamSchema(ANALYZER_KEYS, live=ANALYZER_LIVE, check=lambda p: check_params(p, ParamError))


class Analyzer(Node):
    exit_code = property(lambda self: self.ses.exit_code)   # 3 after an aborted sweep (torsion_ros.run exits with it)
    def __init__(self, **node_kw: Any) -> None:
        super().__init__("analyzer", automatically_declare_parameters_from_overrides=False, **node_kw)
        p = self.p = SCHEMA.declare(self, apply=lambda changed: self.ses.apply(self.p, changed, ParamError))
        try:
            self.ses = ses = AnalyzerSession.from_params(p, ParamError)
        except ValueError as err:
            raise ValueError(explain(self, err, SCHEMA.entries)) from err
        self.stamp: Time | None = None       # the last State's stamp
        self.sweep, self.inj, self.done = ses.machine, ses.inj, False
        self.cmd, self.ref = msg.Command(mode=MODE_OF_INPUT[p["input"]]), msg.Reference()
        self.exc = msg.Excitation(injection=self.inj.code, header=Header(frame_id=ses.frame_id))   # offline: the same estimator
        self.cmd_pub = self.create_publisher(msg.Command, ros.COMMAND_TOPIC, ros.RECORDED_QOS)
        self.exc_pub = self.create_publisher(msg.Excitation, "excitation", ros.RECORDED_QOS)
        self.event_pubs: dict[str, tuple[Publisher, Callable[[Any, Header], Any]]] = {   # a machine event: its topic and message
            "progress": (self.create_publisher(msg.SweepProgress, "sweep_progress", ros.LATCHED_QOS), ros.progress_msg),
            "point": (self.create_publisher(msg.FrequencyPoint, "frequency_point", ros.CONTROL_QOS),
                      lambda ev, h: ros.point_msg(ev, h, self.sweep.input_name, self.sweep.output_name)),
            "done": (self.create_publisher(msg.FrequencyResponse, "frequency_response", ros.LATCHED_QOS),
                     ros.response_msg)}
        self.ref_pub = self.create_publisher(msg.Reference, ros.REFERENCE_TOPIC, ros.RECORDED_QOS) if self.inj is REFERENCE else None
        ros.wait_for_subscribers([self.exc_pub, self.ref_pub or self.cmd_pub], p["wait_subscribers"])
        hot = [(msg.State, ros.STATE_TOPIC, self.on_state)] + (
            [(msg.Command, "command_raw", self.on_command_raw)] if self.inj is CONTROLLER_OUTPUT else [])
        self.hot_subscriptions = [self.create_subscription(t, n, cb, ros.CONTROL_QOS) for t, n, cb in hot]
        if self.inj is not PLANT_INPUT:      # a controller is in the loop: its faults end the sweep
            self.create_subscription(msg.ControllerStatus, "controller_status", self.on_controller_status, ros.LATCHED_QOS)
        self.create_subscription(DiagnosticArray, "diagnostics", self.on_diagnostics, 10)   # the plant's faults
        self.hold = ros.StartHold(self, ros.STATE_TOPIC, p["start_delay_s"], p["wait_subscribers"])
        self.create_timer(0.1, self.on_timer)
        self.get_logger().info(ses.describe())

    # --- per sample -----------------------------------------------------------
    def on_state(self, s: msg.State) -> None:
        if self.hold.hold(s):
            return
        self.stamp = s.header.stamp      # the run's time (simulated in lockstep): progress, points, result
        a = self.ses.state(s.sample_index, ros.measurement(s), s.dt_s,
                           ros.stamp_ns(s.header.stamp) if self.ses.stamps else None)
        if a is None:
            return
        if a.repeat:     # republished by a paused lockstep plant: the answer again (a late controller missed it)
            self.get_logger().warning(f"State {a.k} republished by the plant: answer re-sent")
        else:
            ros.fill_excitation(self.exc, s.header.stamp, a)
            self.exc_pub.publish(self.exc)
        if a.reference is not None:
            ros.fill_reference(self.ref, s.header.stamp, a.k, a.reference)
            assert self.ref_pub is not None      # a reference answer: the reference injection, which has one
            self.ref_pub.publish(self.ref)
        elif a.command is not None and (not a.repeat or self.inj is PLANT_INPUT):
            self.publish_command(s.header.stamp, a.k, a.command)
        self.drain()

    def on_command_raw(self, c: msg.Command) -> None:
        u = self.ses.controller(c.state_index, c.value)
        if u is not None:
            self.publish_command(c.header.stamp, c.state_index, u)
            self.drain()

    def publish_command(self, stamp: Time | None, k: int, u: float) -> None:
        ros.fill_command(self.cmd, stamp, k, u)
        self.cmd_pub.publish(self.cmd)

    def on_controller_status(self, st: msg.ControllerStatus) -> None:
        if st.state == msg.ControllerStatus.STATE_FAULT:
            self.ses.controller_fault(st.law, st.reason)
            self.drain()

    def on_diagnostics(self, d: DiagnosticArray) -> None:
        for st in d.status:
            if line := self.ses.plant_status(st.name, st.level in (DiagnosticStatus.ERROR, DiagnosticStatus.STALE), st.message):
                self.get_logger().warning(line)

    # --- events ----------------------------------------------------------------
    def drain(self) -> None:
        for kind, ev in self.sweep.pop_events():
            pub, to_msg = self.event_pubs[kind]
            pub.publish(to_msg(ev, Header(stamp=self.stamp) if self.stamp is not None else Header()))  # last State's time
            lines, result = self.ses.event(kind, ev, self.p["refine"])
            ros.log_lines(self.get_logger(), lines)
            if result is not None:
                self.write_result(result)

    def write_result(self, result: dict[str, Any]) -> None:
        err = self.ses.write(self.p["result_file"], result)
        if err:
            self.get_logger().error(err)

    # --- start, linger, stop ------------------------------------------------------
    def on_timer(self) -> None:
        if (s := self.hold.release()) is not None:
            if not self.ses.stamps:
                self.on_state(s)      # lockstep: the plant waits for this answer (stamps: start from the next State)
            return
        if self.ses.started and self.sweep.heartbeat():
            self.drain()       # no State for progress_every_s (a stalled plant): say where the sweep is
        if self.ses.finished_wall is not None and time.monotonic() - self.ses.finished_wall >= self.p["linger_s"]:
            self.done = True
        elif self.hold.kick_due():     # a first State we never saw: answer sample 0 with zero
            if self.ref_pub is not None and self.ref_pub.get_subscription_count() > 0:
                self.ref_pub.publish(msg.Reference(sample_index=0))
            elif self.inj is PLANT_INPUT and self.cmd_pub.get_subscription_count() > 0:
                self.publish_command(None, 0, 0.0)

    def close(self) -> None:
        """Before the node goes: lagging subscribers get the tail (excitation, command, reference); a sweep
        stopped before its end leaves its points so far in ``result_file`` as ``interrupted``."""
        if self.ses.finished_wall is None and self.ses.started:
            self.write_result(self.ses.partial("interrupted", "stopped before the sweep's end"))
        ros.wait_acked((self.exc_pub, self.cmd_pub, self.ref_pub, *(p for p, _ in self.event_pubs.values())), 5.0, self.get_logger())

    def on_fatal(self, err: Exception) -> None:
        if self.inj.uses_command:
            self.publish_command(None, self.cmd.state_index, 0.0)


def main(args: list[str] | None = None) -> int:
    return ros.run(Analyzer, args)
