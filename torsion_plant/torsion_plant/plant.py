"""Plant simulation node: the m-inertia chain (optional motor electrics) as a ROS 2 node.

Lockstep (default): publishes State k (stamp and /clock = k * control_period_s)
and advances to k + 1 only when the Command answering k arrives, so a run is
deterministic however slow the machine. Realtime: advances on a wall-clock
timer with the last command held, as a real drive does; after
``command_timeout_s`` without a valid command it holds zero (safe state).

    ros2 run torsion_plant plant --ros-args -p params:=lofaro2008 -p mode:=lockstep

One source of State per domain: a plant that finds another State publisher in the ROS graph (another
plant or a rig driver on its ROS_DOMAIN_ID) refuses to start, in one line, exit 2 (when built, and
again just before its first State, once discovery has had its time). A realtime run that has missed
more than 1 % of its periods so far says so while it runs (a warning at most every 5 s).
"""
from __future__ import annotations

import math
import os
import time

import numpy as np
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from torsion import params as params_mod
from torsion.model import ChainModel
from torsion.sim import CommandGate, PlantSim
from torsion_msgs.msg import Command, State
from torsion_ros import (
    CLOCK_QOS,
    COMMAND_TOPIC,
    CONTROL_QOS,
    JOINT_STATES_TOPIC,
    RECORDED_QOS,
    STATE_TOPIC,
    Every,
    ParamSchema,
    TickThread,
    fill_state,
    joint_names,
    run,
    set_stamp,
    state_source_clash,
    wait_acked,
)
from torsion_ros.foreign import Tally
from torsion_ros.params import ParamError, explain


def check(p: dict) -> None:
    """The plant's checks of its parameter values, at start-up and before a change at run time."""
    if p["mode"] not in ("lockstep", "realtime"):
        raise ParamError("mode", f"must be lockstep or realtime, got {p['mode']!r}")
    for name in ("joint_states_every", "duration_s", "command_limit", "wait_for_subscribers"):
        if not p[name] >= 0:
            raise ParamError(name, f"must be >= 0, got {p[name]!r}")
    if not p["command_timeout_s"] > 0:
        raise ParamError("command_timeout_s", f"must be > 0 s, got {p['command_timeout_s']!r}")


#: realtime: a warning while the run goes when more than 1 % of its periods were missed, at most this often (wall s)
MISSED_WARN_EVERY_S = 5.0
#: wall s after it is built before a plant starts, looking for another State source on its domain
CLASH_WAIT_S = 0.5

SCHEMA = ParamSchema({
    "params": ("lofaro2008", "parameter set: built-in name or YAML file (see `torsion model --help`)"),
    "input": ("torque", "plant input: torque (torque units) | voltage (V) | duty (-1..1)"),
    "mode": ("lockstep", "lockstep | realtime"),
    "control_period_s": (1e-3, "command update and State period, s"),
    "integration_step_s": (0.0, "ZOH sub-step, s; must divide control_period_s (0 = the period; exact either way)"),
    "command_timeout_s": (2.0, "wall-clock s without a valid command: lockstep pauses and says so, realtime holds 0"),
    "command_limit": (0.0, "saturation of |command| in the input's unit (0 = none; duty is always limited to 1)"),
    "joint_states_every": (10, "publish sensor_msgs/JointState every N samples (0 = never); it is for "
                               "visualization tools and costs the lockstep loop a DDS write on its critical path"),
    "duration_s": (0.0, "stop (exit 0) after this much simulated time, s (0 = run forever)"),
    "publish_clock": (True, "publish /clock (simulated time) for use_sim_time nodes"),
    "wait_for_subscribers": (1, "start once `state` has this many subscribers (matched readers), e.g. 2 for "
                                "controller + recorder, so a recorder misses nothing: lockstep publishes State 0 "
                                "(and waits for a command publisher too), realtime starts its clock (0: at once)"),
    "rt_priority": (0, "realtime: SCHED_FIFO priority of the tick (0 = normal scheduling); when refused "
                       "the plant says so and runs at normal priority"),
    "stats_file": ("", "realtime: write the tick figures (period jitter p50/p99/max in us, missed periods, "
                       "scheduling) to this JSON file at the end ('' = only the log line)"),
}, live={
    "joint_states_every": "from the next sample (0 stops JointState)",
    "command_limit": "from the next command (the saturation and rejection counters go on)",
    "command_timeout_s": "at once (the next watchdog look)",
    "duration_s": "from the next sample (a duration already passed ends the run at the next step)",
}, check=check)


def ask_realtime(priority: int) -> tuple[bool, str]:
    """SCHED_FIFO for the calling thread (the one hot loop of the process), as the rig emulator does."""
    if priority <= 0:
        return False, "normal scheduling (rt_priority 0)"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))
        return True, f"SCHED_FIFO priority {int(priority)}"
    except (OSError, AttributeError) as err:
        return False, f"normal scheduling: SCHED_FIFO priority {int(priority)} refused ({err})"


class PlantNode(Node):
    def __init__(self, **node_kw) -> None:
        super().__init__("plant", automatically_declare_parameters_from_overrides=False, **node_kw)
        p = SCHEMA.declare(self, apply=self.apply_params)
        try:
            model = ChainModel(params_mod.load(p["params"]), p["input"])
            self.sim = PlantSim(model, p["control_period_s"], p["integration_step_s"] or None)
            self.gate = CommandGate(p["input"], p["command_limit"])
        except ValueError as err:
            raise ValueError(explain(self, err, SCHEMA.entries)) from err
        self.refused = Tally(self, COMMAND_TOPIC)
        self.p, self.done, self.exit_code = p, False, 0
        self.k_end = self.end_sample()
        self.names = joint_names(model.params.m)
        self.units = model.params.units
        self.state_pub = self.create_publisher(State, STATE_TOPIC, RECORDED_QOS)
        clash = state_source_clash(self, STATE_TOPIC)   # checked again before the start (discovery takes a while)
        if clash:
            raise ValueError(f"plant: {clash}")
        self.js_pub = None
        self.clock_pub = self.create_publisher(Clock, "/clock", CLOCK_QOS) if p["publish_clock"] else None
        # /clock and JointState are written only while someone reads them (each write sits on the
        # loop's critical path); the reader counts are looked at every 50 ms and before the start
        self.clock_read = self.js_read = False
        self.create_timer(0.05, self.look_for_readers)
        self.hot_subscriptions = [self.create_subscription(Command, COMMAND_TOPIC, self.on_command, CONTROL_QOS)]
        self.m = model.params.m
        self.msg = State(units=self.units, dt_s=self.sim.T, current_measured=model.has_current,
                         motor_current=math.nan, motor_voltage=math.nan)
        self.msg.header.frame_id = ""
        self.clock = Clock()
        self.js = JointState(name=self.names, effort=[0.0] * self.m)
        self.apply_params({"joint_states_every"})
        self.last_valid_wall = self.wall_start = time.monotonic()
        # realtime: the clock starts once `state` has its readers (a free-running plant does not wait
        # for answers, so a reader matched late would miss the run's start; a real drive's recorder
        # is started first for the same reason)
        self.started = False
        # the graph is looked at for another State source until this wall time before the start: an
        # endpoint of another process is known only once discovery has run
        self.clash_clear_wall = time.monotonic() + CLASH_WAIT_S
        self.paused_said = False
        self.held = 0.0
        # realtime: periods missed so far (a tick a period or more late), warned while it runs
        self.missed, self.missed_said, self.missed_said_wall = 0, 0, 0.0
        if p["mode"] == "lockstep":
            self.create_timer(0.05, self.watch_lockstep)
        else:
            n = max(1, min(int(self.k_end if math.isfinite(self.k_end) else 600_000), 600_000))
            self.tick_wall = np.full(n + 1, np.nan)  # tick times for the jitter figures
            # With rt_priority: absolute-deadline ticks in a thread of their own (torsion_ros.TickThread:
            # SCHED_FIFO above the loop thread, a short GIL switch interval, collections between ticks);
            # without (normal scheduling: a thread would only compete with the loop thread for a core)
            # from the hot loop (Every); TORSION_TICK=thread|loop chooses; TORSION_HOT_LOOP=0: an rclpy timer
            how_tick = "rclpy timer" if os.environ.get("TORSION_HOT_LOOP", "1") == "0" else \
                os.environ.get("TORSION_TICK", "thread" if p["rt_priority"] > 0 else "loop")
            self.ticker = None
            if how_tick == "rclpy timer":
                self.create_timer(self.sim.T, self.tick_realtime)
            elif how_tick == "loop":
                self.hot_periodic = [Every(self.sim.T, self.tick_realtime)]
            else:
                self.ticker = self.hot_ticker = TickThread(self.sim.T, self.tick_realtime, priority=p["rt_priority"])
            self.tick_settings: dict = {"tick": how_tick}
            if self.ticker is None:
                got, how = ask_realtime(p["rt_priority"])
                self.scheduling = how
                self.say_scheduling(got)
            else:
                self.scheduling = "(asked in the tick thread)"
        self.look_for_readers()
        self.get_logger().info(
            f"plant {model.params.name} ({self.units}), input {p['input']}, {p['mode']}, "
            f"T = {self.sim.T:g} s, {model.params.m} inertias {self.names}, w_r = "
            + (f"{model.w_r_rad_s:.2f} rad/s" if model.params.m == 2 else "n/a"))

    def end_sample(self) -> float:
        return math.inf if self.p["duration_s"] <= 0 else int(round(self.p["duration_s"] / self.sim.T))

    def apply_params(self, changed: set[str]) -> None:
        """A live change (torsion_ros.params), between two steps: the loop's executor turn."""
        p = self.p
        if "joint_states_every" in changed and p["joint_states_every"] > 0 and self.js_pub is None:
            self.js_pub = self.create_publisher(JointState, JOINT_STATES_TOPIC, 10)
        if "command_limit" in changed:
            counters = self.gate.counters
            self.gate = CommandGate(p["input"], p["command_limit"])
            self.gate.counters = counters
        if "duration_s" in changed:
            self.k_end = self.end_sample()
        self.look_for_readers()

    # --- publishing ------------------------------------------------------
    def publish_state(self) -> None:
        """State k (+ /clock, JointState); message objects are reused, only fields change."""
        sim, msg = self.sim, self.msg
        meas = sim.measurement()
        t_ns = sim.t_ns
        st = msg.header.stamp
        set_stamp(st, t_ns)
        msg.sample_index = sim.k
        fill_state(msg, meas, electrics=self.gate.input != "torque")
        c = self.gate.counters
        msg.rejected_commands, msg.saturated_commands = c.rejected, c.saturated
        self.state_pub.publish(msg)  # first: the controller's critical path starts here
        if self.clock_read:
            self.clock.clock = st
            self.clock_pub.publish(self.clock)
        every = self.p["joint_states_every"]
        if self.js_read and sim.k % every == 0:
            js = self.js
            js.header.stamp = st
            js.position, js.velocity = msg.position, msg.velocity
            js.effort[0] = msg.torque
            self.js_pub.publish(js)

    def finish_if_done(self) -> bool:
        if self.sim.k >= self.k_end:
            wall = time.monotonic() - self.wall_start
            self.get_logger().info(
                f"duration reached: {self.sim.k} samples, t = {self.sim.t_s:.6g} s in {wall:.3f} s wall "
                f"(steps_per_s={self.sim.k / wall:.1f}); rejected {self.gate.counters.rejected}, "
                f"saturated {self.gate.counters.saturated}, stale {self.gate.counters.stale}")
            if self.p["mode"] == "realtime":
                self.report_ticks(wall)
            self.done = True
        return self.done

    def say_scheduling(self, got: bool) -> None:
        if got or self.p["rt_priority"] <= 0:
            self.get_logger().info(f"scheduling: {self.scheduling}")
        else:
            self.get_logger().warning(f"scheduling: {self.scheduling}; the period jitter will show it")

    def report_ticks(self, wall_s: float) -> None:
        """The realtime tick figures: log line and, with ``stats_file``, JSON (the benchmarks read that)."""
        per = np.diff(self.tick_wall[np.isfinite(self.tick_wall)])
        jit = np.abs(per - self.sim.T) * 1e6
        if not jit.size:
            return
        # a tick a period or more late was skipped (not bursted): count the periods lost
        missed = int(np.maximum(np.round(per / self.sim.T) - 1, 0).sum())
        figs = {"ticks": int(jit.size), "period_s": self.sim.T, "p50_jitter_us": float(np.percentile(jit, 50)),
                "p99_jitter_us": float(np.percentile(jit, 99)), "max_jitter_us": float(jit.max()),
                "missed_periods": missed, "achieved_steps_per_s": self.sim.k / wall_s,
                "rt_scheduling": self.scheduling, **self.tick_settings}
        self.get_logger().info(
            f"period jitter over {jit.size} ticks: p50_jitter_us={figs['p50_jitter_us']:.1f} "
            f"p99_jitter_us={figs['p99_jitter_us']:.1f} max_jitter_us={figs['max_jitter_us']:.1f} "
            f"missed_periods={missed}")
        if self.p["stats_file"]:
            from torsion.jsonio import dump_json
            with open(self.p["stats_file"], "w") as fh:
                fh.write(dump_json(figs))

    # --- commands ----------------------------------------------------------
    def on_command(self, cmd: Command) -> None:
        lock = self.p["mode"] == "lockstep"
        if lock and not self.started:
            return
        v = self.gate.check(cmd.mode, cmd.value, cmd.state_index, self.sim.k if lock else None)
        if v.reason:    # counted; said once per kind with who publishes, then summarised (torsion_ros.foreign)
            self.refused.note(v.kind, v.reason, level="warning" if v.accepted else "error")
        if not lock:
            if v.advance:
                self.held = v.value
                self.last_valid_wall = time.monotonic() if v.accepted else self.last_valid_wall
            return
        if not v.advance or self.done:
            return
        self.last_valid_wall = time.monotonic()
        if self.paused_said:
            self.get_logger().info(f"resumed at sample {self.sim.k}")
        self.paused_said = False
        self.sim.step(v.value)
        if not self.finish_if_done():
            self.publish_state()

    def on_fatal(self, err: Exception) -> None:
        """An escaped exception (this node's or another's in the same process): hold zero (the safe state)."""
        self.held = 0.0
        self.done = True

    # --- timers ------------------------------------------------------------
    def look_for_readers(self) -> None:
        self.clock_read = self.clock_pub is not None and self.clock_pub.get_subscription_count() > 0
        self.js_read = (self.js_pub is not None and self.p["joint_states_every"] > 0
                        and self.js_pub.get_subscription_count() > 0)

    def watch_lockstep(self) -> None:
        now = time.monotonic()
        if not self.started:
            if self.refuse_if_clash():    # looked at while waiting too: another source is a fault at once
                return
            if (self.state_pub.get_subscription_count() >= max(1, self.p["wait_for_subscribers"])
                    and self.count_publishers(COMMAND_TOPIC) > 0):
                self.started = True
                self.last_valid_wall = self.wall_start = now
                self.look_for_readers()
                self.publish_state()
            return
        if now - self.last_valid_wall > self.p["command_timeout_s"]:
            # Re-send State k every timeout while paused: a late DDS match must not stall the run for good.
            if not self.paused_said:
                self.get_logger().warning(
                    f"paused at sample {self.sim.k} (t = {self.sim.t_s:.6g} s): no command answering it within "
                    f"{self.p['command_timeout_s']:g} s; republishing it every {self.p['command_timeout_s']:g} s and waiting")
            self.paused_said = True
            self.last_valid_wall = now
            self.publish_state()

    def tick_realtime(self) -> None:
        if self.done:
            return
        if not self.started:
            n = self.state_pub.get_subscription_count()
            if self.refuse_if_clash() or n < self.p["wait_for_subscribers"]:
                return
            self.started = True
            self.last_valid_wall = self.wall_start = time.monotonic()
            self.look_for_readers()
            if self.ticker is not None:
                self.scheduling = self.ticker.scheduling
                self.tick_settings["gil_switch_interval_s"] = self.ticker.switch_interval_s
                self.say_scheduling(self.scheduling.startswith("SCHED_FIFO"))
            self.get_logger().info(f"realtime clock started: {n} state reader(s) matched")
            # State 0 (the initial state, at the clock's start) first, as in lockstep; each later tick steps
            # and publishes the next (the first tick stepped at once: sample 0 reached no reader)
            self.publish_state()
            return
        k = self.sim.k
        if k < self.tick_wall.size:
            now = self.tick_wall[k] = time.monotonic()
            if k and now - self.tick_wall[k - 1] >= 1.5 * self.sim.T:
                self.missed += int(round((now - self.tick_wall[k - 1]) / self.sim.T)) - 1
                if self.missed > 0.01 * k and now - self.missed_said_wall >= MISSED_WARN_EVERY_S:
                    self.get_logger().warning(
                        f"missed {self.missed} of {k + self.missed} periods so far "
                        f"({100.0 * self.missed / (k + self.missed):.1f} %, more than 1 %): this host does not keep "
                        f"the {self.sim.T:g} s period (load, scheduling)")
                    self.missed_said, self.missed_said_wall = self.missed, now
        if time.monotonic() - self.last_valid_wall > self.p["command_timeout_s"] and self.held != 0.0:
            self.get_logger().error(f"no valid command for {self.p['command_timeout_s']:g} s: holding 0 (safe state)")
            self.held = 0.0
        self.sim.step(self.held)
        if not self.finish_if_done():
            self.publish_state()

    def refuse_if_clash(self) -> bool:
        """True while the start must wait: another State publisher on the domain (another plant, a rig
        driver: one line, exit 2), or discovery has not had CLASH_WAIT_S yet."""
        if self.done:
            return True
        clash = state_source_clash(self, STATE_TOPIC)
        if clash:
            self.get_logger().fatal(clash)
            self.exit_code, self.done = 2, True
            return True
        return time.monotonic() < self.clash_clear_wall

    def close(self) -> None:
        """Before the node goes: let every subscriber (a recorder) acknowledge what was sent."""
        late = wait_acked((self.state_pub, self.js_pub, self.clock_pub), 5.0)
        if late:
            self.get_logger().warning(f"not acknowledged by every subscriber within 5 s: {late}")


def main(args=None) -> int:
    return run(PlantNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
