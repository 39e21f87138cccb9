"""Node ``rig_driver``: the physical rig (two AD4-B, one MVP 2001) on the plant's topics.

Publishes ``state`` (torsion_msgs/State, same meaning as the plant's: rad,
rad/s, rad/s^2; ``dt_s`` the measured sample period; ``motor_current`` NaN and
``current_measured`` false because the rig has no current sensor;
``motor_voltage`` the commanded duty x supply, not a measurement; ``torque``
NaN, unknown without current) and ``joint_states`` at the rate the serial
links achieve; ``diagnostics`` (diagnostic_msgs/DiagnosticArray) every
``diagnostics_period_s`` and on every fault. Subscribes ``command``
(torsion_msgs/Command, MODE_DUTY only).

position[0] is the actuator at the gearbox output:
``2 pi * motor_counts / (4 * motor_cpr * gear_ratio)``; position[1] the load:
``2 pi * load_counts / (4 * load_cpr)`` (see torsion.rig.encoder).
All serial I/O runs in the core's own threads (torsion.rig.driver); the
executor only gates commands and publishes diagnostics. One source of State per domain: a driver
that finds another State publisher (a plant, another driver) on its ROS_DOMAIN_ID within its first
second refuses to start (one line, exit 2) before it opens the serial ports; one that discovery
shows only later (Fast DDS can take a few seconds) within its first 10 s of running stops it
the same way, the drive left safe (disabled, zero duty).
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from sensor_msgs.msg import JointState

from torsion.rig.driver import DriverConfig, RigDriver, RigSample
from torsion.rig.errors import RigConfigError
from torsion_msgs.msg import Command, State
from torsion_ros import (
    COMMAND_TOPIC,
    CONTROL_QOS,
    JOINT_STATES_TOPIC,
    RECORDED_QOS,
    STATE_TOPIC,
    ClashWatch,
    ParamSchema,
    joint_names,
    log_lines,
    run,
    time_msg,
    wait_acked,
    wait_state_source_clash,
)
from torsion_ros.params import explain

#: wall s the driver looks for another State publisher (plant, driver) on its domain before it opens the rig
CLASH_WAIT_S = 1.0

_DOC = {
    "motor_port": "serial port of the motor-side AD4-B (path)", "load_port": "serial port of the load-side AD4-B",
    "drive_port": "serial port of the MVP 2001", "encoder_baud": "AD4-B baud (9600 after power-up)",
    "drive_baud": "MVP 2001 baud (DIP switch; 38400 recommended)", "node": "MVP node address 1..63",
    "motor_cpr": "motor encoder lines per rev (x4 counted)", "load_cpr": "load encoder lines per rev (x4 counted)",
    "gear_ratio": "motor encoder turns per actuator (gearbox output) turn",
    "byte3": "AD4 4th position byte: ignore | sign_extend", "checksum": "use the MVP checksum mode (CK 1)",
    "reply_timeout_s": "reply timeout, s (0 = 3 x wire time + 20 ms)",
    "command_timeout_s": "watchdog: no valid command this long -> duty 0 and DI, s",
    "duty_limit": "|duty| cap, 0..1 (also sent as SM)", "supply_voltage": "V at 100 % duty (for motor_voltage)",
    "velocity_window": "samples in the quadratic velocity/acceleration fit (>= 2)",
    "max_speed_rad_s": "reads implying a faster shaft are rejected as corrupt, rad/s",
    "period_s": "minimum cycle period, s (0 = as fast as the links allow)",
    "status_every_s": "drive ST poll period, s", "backoff_initial_s": "first reconnect delay, s",
    "backoff_max_s": "longest reconnect delay, s", "lost_after_timeouts": "consecutive timeouts that count as a lost port",
    "rt_priority": "SCHED_FIFO priority of the serial threads (0 = normal scheduling)",
}
SCHEMA = ParamSchema({
    **{f.name: (f.default, _DOC[f.name]) for f in dataclasses.fields(DriverConfig)},
    "units": ("oz-in", "State.units: unit system of the parameter set the rig is modelled with"),
    "diagnostics_period_s": (1.0, "diagnostics publish period, s"),
})


def _like(default: Any, value: Any) -> Any:
    """``value`` as the type of a DriverConfig field's default (every field has one: bool, int, float, str)."""
    return type(default)(value)


class RigDriverNode(Node):
    def __init__(self, **node_kw: Any) -> None:
        super().__init__("rig_driver", **node_kw)
        self.done, self.exit_code = False, 0
        p = SCHEMA.declare(self)
        cfg = DriverConfig(**{f.name: _like(f.default, p[f.name]) for f in dataclasses.fields(DriverConfig)})
        try:
            cfg.validate()
        except RigConfigError as err:
            raise ValueError(explain(self, err, SCHEMA.entries)) from err
        self.state_pub = self.create_publisher(State, STATE_TOPIC, RECORDED_QOS)
        # one source of State per domain: discovery of the others' endpoints takes a moment, so the
        # graph is looked at for up to CLASH_WAIT_S before the serial links are opened
        clash = wait_state_source_clash(self, STATE_TOPIC, CLASH_WAIT_S)
        if clash:
            raise ValueError(f"rig_driver: {clash}")
        # one seen only after the start (discovery slower than CLASH_WAIT_S) stops the driver: close()
        # leaves the drive safe (disabled, zero duty)
        self.clash_watch = ClashWatch(self, STATE_TOPIC, self.on_clash)
        self.js_pub = self.create_publisher(JointState, JOINT_STATES_TOPIC, 10)
        self.diag_pub = self.create_publisher(DiagnosticArray, "diagnostics", 10)
        self.create_subscription(Command, COMMAND_TOPIC, self.on_command, CONTROL_QOS)
        self.names = joint_names(2)
        self.units = str(p["units"])
        self.driver = RigDriver(cfg, self.on_sample, self.on_event)
        self.create_timer(float(p["diagnostics_period_s"]), self.publish_diagnostics)
        self.get_logger().info(
            f"rig driver: encoders {cfg.motor_port}, {cfg.load_port} at {cfg.encoder_baud} baud, drive {cfg.drive_port} "
            f"at {cfg.drive_baud} baud node {cfg.node}; link limit {cfg.link_limit_hz():.1f} Hz; "
            f"the rig has no current sensor: motor_current is NaN and current_measured false")
        self.driver.start()

    def on_command(self, msg: Command) -> None:
        why = self.driver.command(msg.mode, msg.value, msg.state_index)
        if why:
            self.get_logger().warn(f"command rejected: {why}", throttle_duration_sec=1.0)

    def on_sample(self, s: RigSample) -> None:  # called from the driver's cycle thread
        if not self.context.ok():  # shutting down (SIGINT): the driver is being stopped
            return
        stamp = time_msg(s.stamp_ns)
        nan, gc = math.nan, self.driver.gate.gate.counters
        msg = State(sample_index=s.index, dt_s=s.dt_s, units=self.units, position=list(s.position_rad),
                    velocity=list(s.velocity_rad_s), acceleration=list(s.acceleration_rad_s2), torque=nan,
                    motor_current=nan, motor_voltage=s.motor_voltage, current_measured=False,
                    rejected_commands=gc.rejected + gc.stale, saturated_commands=gc.saturated)
        msg.header.stamp = stamp
        self.state_pub.publish(msg)
        js = JointState(name=self.names, position=list(s.position_rad), velocity=list(s.velocity_rad_s),
                        effort=[nan, nan])
        js.header.stamp = stamp
        self.js_pub.publish(js)

    def on_clash(self, clash: str) -> None:
        if not self.done:
            self.get_logger().fatal(f"rig_driver: {clash}")
            self.exit_code, self.done = 2, True

    def on_event(self, level: str, text: str) -> None:  # from driver threads
        log = self.get_logger()  # one call site per severity (rclpy refuses to mix them)
        if not self.context.ok():
            return
        if level == "fatal":
            log.fatal(text)
            self.exit_code = 1
            self.done = True
        else:
            log_lines(log, [("warning" if level == "warn" else level, text)])
        if level in ("error", "warn", "fatal"):
            self.publish_diagnostics()

    def publish_diagnostics(self) -> None:
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        for h in self.driver.health():
            arr.status.append(DiagnosticStatus(
                level=bytes([h["level"]]), name=h["name"], message=h["message"], hardware_id="torsion_rig",
                values=[KeyValue(key=k, value=str(v)) for k, v in h["values"].items()]))
        self.diag_pub.publish(arr)

    def close(self) -> None:
        self.driver.stop()
        wait_acked((self.state_pub,), 2.0)      # a recorder that lags gets the last States


def main(args: list[str] | None = None) -> int:
    return run(RigDriverNode, args)
