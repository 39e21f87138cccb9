"""Frequency-response analyzer node: a stepped-sine sweep (torsion.fr.SweepMachine) or a chirp survey
(torsion.fr.ChirpMachine) wired to topics.

Excitation (parameter ``excitation``): ``stepped`` (default; the stepped sine: one frequency at a time,
settled, refined at w_r and w_ar) or ``chirp`` (the fast survey: a periodic logarithmic chirp from
w_min_rad_s to w_max_rad_s, ``chirp_settle_sweeps`` sweeps to reach periodic steady state, then
``chirp_sweeps`` measured sweeps; H1 and coherence on every DFT bin of the sweep, bins
``chirp_resolution_rad_s`` apart; timebase samples only; see torsion.fr.chirp). A chirp run's
Excitation messages carry header.frame_id "excitation=chirp ..." (the chirp's numbers) so that
``torsion bode`` recomputes it offline with the same estimator.

Injection points (parameter ``injection``; the command and the response's pair are torsion.sim.Injection's):
  plant_input        open loop: answers every State k with Command(k) = excitation - weak PD loop
                     (torsion.fr.loop: keeps the free plant's double integrator from drifting; G = Y/U)
  reference          closed loop: publishes Reference(sample_index = k) for every State k; a controller
                     with reference_lockstep answers; response = output / reference
  controller_output  loop gain: takes the controller's Command on ``command_raw`` (remap it there), adds
                     the excitation, publishes ``command``; response L = -controller / command

Timebase (parameter ``timebase``): ``samples`` (default; a lockstep plant with a fixed period: the
first State's dt_s must equal ``control_period_s``) or ``stamps`` (a plant sampled at the rate it
achieves, e.g. the rig driver: the excitation is A sin(w t) with t the State's header stamp since
the point start, windows in seconds, a least-squares estimate at the actual sample times,
``control_period_s`` the nominal period; see torsion.fr.windows). With ``stamps`` the Excitation
messages carry header.frame_id "timebase=stamps" so an offline recompute uses the same estimator.
For the rig use ``input: duty`` (it accepts only MODE_DUTY).

Publishes ``excitation`` (torsion_msgs/Excitation, every sample, the raw input for offline Bode),
``sweep_progress`` (SweepProgress, also logged), ``frequency_point`` (one per point) and
``frequency_response`` (final). A guard trip stops the excitation, commands zero (plant_input,
controller_output) or a zero reference, and the final result says which point and why; in closed loop
(reference, controller_output) a FAULT on the controller's ``controller_status`` aborts the same way,
with the controller's reason (a faulted law commands 0: the loop under test is gone). Exits when
done (after ``linger_s``), so scripts can chain.

``result_file``: rewritten after every measured point with status ``running`` and the points so far
(written to a temporary file beside it, then renamed over it: a reader never sees half a file), so a
killed or interrupted sweep loses at most the point in progress; stopped by SIGINT/SIGTERM before the
end, status ``interrupted``; at the end the final result (``complete`` or ``aborted``).

    ros2 run torsion_control analyzer --ros-args --params-file share/torsion_control/config/analyzer.yaml
"""
from __future__ import annotations

import math
import os
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from std_msgs.msg import Header

from torsion import params as params_mod
from torsion.fr import INJECTIONS, StabilizingLoop, SweepMachine, SweepResult, gains_for
from torsion.fr.chirp import ChirpMachine, ChirpPlan
from torsion.fr.keys import ANALYZER_KEYS
from torsion.fr.plan import PLAN_KEYS
from torsion.fr.plan import stepped_plan as core_stepped_plan
from torsion.jsonio import dump_json
from torsion.sim import CONTROLLER_OUTPUT, PLANT_INPUT, REFERENCE, signal_getter
from torsion_msgs.msg import (
    Command,
    ControllerStatus,
    Excitation,
    FrequencyPoint,
    FrequencyResponse,
    Reference,
    State,
    SweepProgress,
)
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
    stamp_ns,
    stop_requested,
    wait_acked,
)
from torsion_ros.params import ParamError, explain

MODES = {"torque": Command.MODE_TORQUE, "voltage": Command.MODE_VOLTAGE, "duty": Command.MODE_DUTY}

ENTRIES = ANALYZER_KEYS   # one schema (torsion.fr.keys): torsion sweep checks run files against it


def stepped_plan(p: dict):
    """The stepped sweep's plan from the node's parameters (torsion.fr.plan.stepped_plan; ParamError names a
    bad field)."""
    return core_stepped_plan(p, error=ParamError)


def check(p: dict) -> None:
    """The analyzer's checks of its parameter values, at start-up and before a change at run time."""
    if p["injection"] not in INJECTIONS:
        raise ParamError("injection", f"must be one of {sorted(INJECTIONS)}, got {p['injection']!r}")
    if p["input"] not in MODES:
        raise ParamError("input", f"must be one of {sorted(MODES)}, got {p['input']!r}")
    if p["excitation"] not in ("stepped", "chirp"):
        raise ParamError("excitation", f"must be stepped or chirp, got {p['excitation']!r}")
    if p["excitation"] == "stepped":
        stepped_plan(p)
    if not p["progress_every_s"] > 0:
        raise ParamError("progress_every_s", f"must be > 0 s, got {p['progress_every_s']!r}")
    if not p["linger_s"] >= 0:
        raise ParamError("linger_s", f"must be >= 0 s, got {p['linger_s']!r}")


#: what may change while a stepped sweep runs: how each point is excited, settled and guarded (from
#: the next point on; the guards at once), not which points there are
NEXT_POINT = "stepped sweep: from the next point on (the point being measured keeps its own)"
LIVE = {**{k: NEXT_POINT for k in ("amplitude", "amplitude_schedule", "output_target", "amplitude_max",
                                   "settle_periods", "settle_s", "settle_tol", "max_settle_s")},
        **{k: "stepped sweep: at once (the guard of the point being measured too)"
           for k in ("output_limit", "command_limit", "divergence_growth")},
        "progress_every_s": "at once", "linger_s": "at once (while the sweep runs)"}
SCHEMA = ParamSchema(ENTRIES, live=LIVE, check=check)


class Analyzer(Node):
    def __init__(self, **node_kw) -> None:
        super().__init__("analyzer", automatically_declare_parameters_from_overrides=False, **node_kw)
        p = self.p = SCHEMA.declare(self, apply=self.apply_params)
        try:
            self.build(p)
        except ValueError as err:
            raise ValueError(explain(self, err, SCHEMA.entries)) from err

    def build(self, p: dict) -> None:
        self.inj = INJECTIONS[p["injection"]]       # torsion.sim.Injection: the command and the response's pair
        if p["excitation"] == "chirp":
            plan = ChirpPlan(dt_s=p["control_period_s"], w_min_rad_s=p["w_min_rad_s"], w_max_rad_s=p["w_max_rad_s"],
                             amplitude=p["amplitude"], resolution_rad_s=p["chirp_resolution_rad_s"],
                             settle_periods=p["chirp_settle_sweeps"], measure_periods=p["chirp_sweeps"],
                             injection=p["injection"], output_limit=p["output_limit"],
                             command_limit=p["command_limit"], timebase=p["timebase"])
            self.sweep = ChirpMachine(plan, output_name=p["output"], input_name=self.inj.input_name)
        else:
            self.sweep = self.stepped_sweep(p)
        plan = self.sweep.plan
        self.chirp = isinstance(plan, ChirpPlan)
        if self.inj is PLANT_INPUT:
            self.loop = (gains_for(params_mod.load(p["params"]), p["loop_w_rad_s"], p["loop_zeta"], p["input"])
                         if p["loop_w_rad_s"] > 0 else StabilizingLoop(p["loop_kp"], p["loop_kd"]))
        self.out_get = signal_getter(p["output"])      # of torsion_ros.measurement(State)
        self.done, self.exit_code, self.finished_wall = False, 0, None
        self.y_of: dict[int, float] = {}
        self.raw_of: dict[int, Command] = {}
        self.cmd = Command(mode=MODES[p["input"]])
        self.exc = Excitation(injection=self.inj.code)
        self.stamps = p["timebase"] == "stamps"
        if self.stamps:
            self.exc.header.frame_id = "timebase=stamps"     # offline recompute: the stamp estimator
        elif self.chirp:
            self.exc.header.frame_id = plan.frame_id()       # offline recompute: the same chirp, the same H1
        self.t0_ns = None
        self.stamp = None
        self.ref = Reference()
        self.cmd_pub = self.create_publisher(Command, COMMAND_TOPIC, RECORDED_QOS)
        self.exc_pub = self.create_publisher(Excitation, "excitation", RECORDED_QOS)
        self.prog_pub = self.create_publisher(SweepProgress, "sweep_progress", LATCHED_QOS)
        self.point_pub = self.create_publisher(FrequencyPoint, "frequency_point", CONTROL_QOS)
        self.result_pub = self.create_publisher(FrequencyResponse, "frequency_response", LATCHED_QOS)
        self.ref_pub = self.create_publisher(Reference, REFERENCE_TOPIC, RECORDED_QOS) if self.inj is REFERENCE else None
        self.wait_for_subscribers([self.exc_pub, self.ref_pub if self.ref_pub else self.cmd_pub], p["wait_subscribers"])
        subs = [self.create_subscription(State, STATE_TOPIC, self.on_state, CONTROL_QOS)]
        if self.inj is CONTROLLER_OUTPUT:
            subs.append(self.create_subscription(Command, "command_raw", self.on_command_raw, CONTROL_QOS))
        self.hot_subscriptions = subs
        if self.inj is not PLANT_INPUT:      # a controller is in the loop: its faults end the sweep
            self.create_subscription(ControllerStatus, "controller_status", self.on_controller_status, LATCHED_QOS)
        # the plant's own word on faults (the rig driver's diagnostics): the points they disturb are marked
        self.create_subscription(DiagnosticArray, "diagnostics", self.on_diagnostics, 10)
        self.noted: set[tuple[int, str]] = set()
        self.wall0 = time.monotonic()
        self.seen_state = False
        self.sweep_wall0 = math.nan
        self.kicks = 0
        self.held, self.held_wall = None, None
        self.create_timer(0.1, self.on_timer)
        what = (f"chirp {self.inj.name}: {self.sweep.base_count} bins" if self.chirp
                else f"sweep {self.inj.name}: {self.sweep.base_count} points")
        self.get_logger().info(
            f"{what} {plan.grid()[0]:.4g}..{plan.grid()[-1]:.4g} rad/s, {'sweeps' if self.chirp else 'base grid'} "
            f"{plan.duration_s():.1f} s simulated, output {p['output']}, dt {plan.dt_s:g} s, timebase {p['timebase']}")

    def stepped_sweep(self, p: dict) -> SweepMachine:
        return SweepMachine(stepped_plan(p), output_name=p["output"], input_name=self.inj.input_name,
                            progress_every_s=p["progress_every_s"])

    def apply_params(self, changed: set[str]) -> None:
        """A live change (torsion_ros.params), between two samples: the new plan for the points not
        started yet (refinement probes included), the guards at once."""
        sw = self.sweep
        if changed & set(PLAN_KEYS + ("amplitude_schedule", "amplitude_max")):
            if self.chirp:
                raise ValueError(f"{sorted(changed)}: a chirp survey's excitation is fixed for the run "
                                 "(excitation: stepped takes these at the next point)")
            plan = stepped_plan(self.p)
            sw.plan = sw.schedule.plan = plan
            sw.schedule.queued[:] = [plan.point(q.index, q.w_target_rad_s) for q in sw.schedule.queued]
        sw.progress_every_s = float(self.p["progress_every_s"])

    def wait_for_subscribers(self, pubs, n: int) -> None:
        """Block until every publisher has n subscribers (graph updates need no spinning)."""
        end = time.monotonic() + 20.0
        while n > 0 and not stop_requested() and any(pb.get_subscription_count() < n for pb in pubs):
            if time.monotonic() > end:
                raise ValueError(f"wait_subscribers: fewer than {n} subscriber(s) on "
                                 f"{[pb.topic_name for pb in pubs]} after 20 s")
            time.sleep(0.05)

    # --- per sample -----------------------------------------------------------
    def on_state(self, s: State) -> None:
        if self.held is not None or (not self.seen_state and not self.ready_to_start()):
            self.held = self.held or s
            self.held_wall = self.held_wall or time.monotonic()
            return
        k = s.sample_index
        self.stamp = s.header.stamp      # the run's time (simulated in lockstep): progress, points, result
        nxt = self.sweep.next_sample
        if nxt is not None and k < nxt:
            # A State republished by a paused lockstep plant: already answered. Re-send the answer
            # for the last sample (a controller that joined late may have missed our reference;
            # a duplicate command is only counted as stale by the plant).
            if k == nxt - 1:
                if self.inj is REFERENCE:
                    self.ref_pub.publish(self.ref)
                elif self.inj is PLANT_INPUT:
                    self.cmd_pub.publish(self.cmd)
                self.get_logger().warning(f"State {k} republished by the plant: answer re-sent")
            return
        t = None
        if self.stamps:
            if self.t0_ns is None:
                self.t0_ns = stamp_ns(s.header.stamp)
            t = (stamp_ns(s.header.stamp) - self.t0_ns) * 1e-9
        if not self.seen_state:
            self.seen_state = True
            self.sweep_wall0 = time.monotonic()      # the sweep's own wall time starts at its first sample
            if not self.stamps and abs(s.dt_s - self.sweep.plan.dt_s) > 1e-9 * self.sweep.plan.dt_s:
                self.sweep.abort(f"State.dt_s = {s.dt_s:g} s but control_period_s = {self.sweep.plan.dt_s:g} s")
        meas = measurement(s)
        y = self.out_get(meas)
        r = self.sweep.excitation(k, t) if self.stamps else self.sweep.excitation(k)
        self.publish_excitation(s, k, r)      # before feed: feed may close the point
        inj = self.inj
        if inj is PLANT_INPUT:
            u = self.loop.command(r, meas.position[0], meas.velocity[0]) if not self.sweep.finished else 0.0
            self.sweep.feed(k, *inj.pair(r, y, u, None), command=u, t_s=t)
            self.publish_command(s, 0.0 if self.sweep.aborted else u)
        elif inj is REFERENCE:
            self.sweep.feed(k, *inj.pair(r, y, None, None), t_s=t)
            sw, ref = self.sweep, self.ref
            rr = inj.reference(r, sw.rate, sw.accel)
            ref.header.stamp = s.header.stamp
            ref.sample_index = k
            ref.position, ref.velocity, ref.acceleration = rr.position, rr.velocity, rr.acceleration
            self.ref_pub.publish(ref)
        else:
            self.y_of[k] = y
            self.join(k)
        self.drain()

    def on_controller_status(self, st: ControllerStatus) -> None:
        """A faulted law commands 0 from then on: the loop under test is gone, so the sweep aborts and
        says why instead of measuring the open plant and calling it complete."""
        if st.state == ControllerStatus.STATE_FAULT and not self.sweep.finished:
            self.sweep.abort(f"{st.law or 'the'} controller is in FAULT: {st.reason or 'no reason given'}")
            self.drain()

    def on_diagnostics(self, msg: DiagnosticArray) -> None:
        """An ERROR or STALE status from the plant (the rig driver: a port lost, the drive not answering,
        no data) while the sweep runs marks the point in progress and measures it again from the next
        sample (SweepMachine.note: every such status, while the fault lasts, starts it again; logged once
        per status name and point); the sweep goes on (the driver has made the drive safe and reconnects)."""
        if not self.seen_state or self.sweep.finished:
            return
        cur = self.sweep.current
        for st in msg.status:
            if st.level in (DiagnosticStatus.ERROR, DiagnosticStatus.STALE):
                self.sweep.note(f"{st.name}: {st.message}")
                key = (cur.index if cur is not None else -1, st.name)
                if key not in self.noted:
                    self.noted.add(key)
                    self.get_logger().warning(f"point {key[0]} disturbed, measured again: {st.name}: {st.message}")

    def on_command_raw(self, c: Command) -> None:
        self.raw_of[c.state_index] = c
        self.join(c.state_index)

    def join(self, k: int) -> None:
        """controller_output: State k and the controller's command for k both in: answer."""
        if k not in self.y_of or k not in self.raw_of:
            return
        y = self.y_of.pop(k)
        c = self.raw_of.pop(k)
        r = self.sweep.value
        u = self.inj.command(r, c.value)
        self.sweep.feed(k, *self.inj.pair(r, y, u, c.value), command=u)
        st = self.cmd.header.stamp
        st.sec, st.nanosec = c.header.stamp.sec, c.header.stamp.nanosec
        self.cmd.state_index = k
        self.cmd.value = 0.0 if self.sweep.aborted else u
        self.cmd_pub.publish(self.cmd)
        self.drain()

    def publish_command(self, s: State, u: float) -> None:
        c = self.cmd
        c.header.stamp = s.header.stamp
        c.state_index = s.sample_index
        c.value = float(u)
        self.cmd_pub.publish(c)

    def publish_excitation(self, s: State, k: int, r: float) -> None:
        e, sw = self.exc, self.sweep
        e.header.stamp = s.header.stamp
        e.sample_index = k
        cur = sw.current
        e.point_index = cur.index if cur else 0
        e.w_rad_s = cur.w_rad_s if cur else 0.0
        e.amplitude = cur.amplitude if cur else 0.0
        e.value = float(r)
        e.measuring = sw.measuring
        self.exc_pub.publish(e)

    # --- events ----------------------------------------------------------------
    def drain(self) -> None:
        if not self.sweep.events:
            return
        for kind, ev in self.sweep.pop_events():
            getattr(self, f"on_{kind}")(ev)

    def header(self) -> Header:
        """Header of the progress, point and result messages: the time of the last State (simulated
        time in lockstep, as the State's own stamp)."""
        h = Header()
        if self.stamp is not None:
            h.stamp = self.stamp
        return h

    def on_progress(self, pr) -> None:
        self.prog_pub.publish(SweepProgress(header=self.header(), point_index=pr.point_index, point_count=pr.point_count,
                                            w_rad_s=float(pr.w_rad_s), phase=pr.phase, eta_s=float(pr.eta_s),
                                            elapsed_s=float(pr.elapsed_s), eta_wall_s=float(pr.eta_wall_s),
                                            elapsed_wall_s=float(pr.elapsed_wall_s)))
        if pr.phase in ("settling", "refining") or pr.heartbeat or (self.chirp and pr.phase == "measuring"):
            self.get_logger().info(progress_line(pr))

    def on_point(self, pt) -> None:
        e, sp = pt.estimate, pt.spec
        self.point_pub.publish(FrequencyPoint(
            header=self.header(), point_index=sp.index, w_rad_s=sp.w_rad_s, gain_db=e.gain_db, phase_deg=pt.phase_deg,
            amplitude=sp.amplitude, periods=e.periods, settle_s=sp.settle_s, quality_db=e.quality_db,
            coherence=e.coherence, thd=e.thd, input_signal=self.sweep.input_name, output_signal=self.sweep.output_name))
        self.get_logger().info(f"point {sp.index}: w = {sp.w_rad_s:.5g} rad/s gain = {e.gain_db:.3f} dB "
                               f"phase = {pt.phase_deg:.2f} deg quality = {e.quality_db:.1f} dB coherence = {e.coherence:.5f}")
        self.write_result(self.partial_result("running"))

    def on_done(self, res) -> None:
        a = res.arrays()
        msg = FrequencyResponse(
            header=self.header(), status=FrequencyResponse.STATUS_COMPLETE if res.status == "complete" else FrequencyResponse.STATUS_ABORTED,
            reason=res.reason, failed_point_index=res.failed_point_index, w_rad_s=a["w_rad_s"].tolist(),
            gain_db=a["gain_db"].tolist(), phase_deg=a["phase_deg"].tolist(), quality_db=a["quality_db"].tolist(),
            w_r_rad_s=res.w_r_rad_s, w_ar_rad_s=res.w_ar_rad_s, peak_to_dip_db=res.peak_to_dip_db)
        self.result_pub.publish(msg)
        log = self.get_logger().info if res.status == "complete" else self.get_logger().error
        log(f"sweep {res.status}{': ' + res.reason if res.reason else ''}; {len(res.points)} points, "
            f"{extrema_text(res, self.p['refine'], a)}, {res.elapsed_s:.2f} s simulated in "
            f"{time.monotonic() - self.wall0:.1f} s wall")
        hit = [q for q in res.points if q.faults]
        if hit:
            self.get_logger().warning(
                f"{len(hit)} of {len(res.points)} points disturbed by plant faults (marked 'faults' in the result; "
                f"measured again: 'remeasured' times): " + "; ".join(
                    f"point {q.spec.index} ({q.w_rad_s:.4g} rad/s, {q.remeasured}x): {' / '.join(q.faults)}"
                    for q in hit))
        self.write_result(res.as_dict())
        if res.status != "complete":
            self.exit_code = 3
        self.finished_wall = time.monotonic()

    def write_result(self, result: dict[str, Any]) -> None:
        """``result_file`` replaced atomically (temporary file in the same folder, fsync, rename)."""
        path = self.p["result_file"]
        if not path:
            return
        text = dump_json({**result, "injection": self.inj.name, "output": self.p["output"],
                          "wall_s": time.monotonic() - self.wall0,
                          "sweep_wall_s": time.monotonic() - self.sweep_wall0})
        tmp = f"{path}.tmp{os.getpid()}"
        try:
            with open(tmp, "w") as fh:
                fh.write(text)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, path)
        except OSError as err:
            self.get_logger().error(f"cannot write result_file {path}: {err.strerror or err}")

    def partial_result(self, status: str, reason: str = "") -> dict[str, Any]:
        """The points measured so far, as the final result's keys (extrema not located: nan)."""
        pts = sorted(getattr(self.sweep, "results", []), key=lambda r: r.w_rad_s)
        elapsed = self.sweep.elapsed_s() if hasattr(self.sweep, "elapsed_s") else math.nan
        return SweepResult(status, reason, -1, pts, None, None, elapsed).as_dict()

    def ready_to_start(self) -> bool:
        p = self.p
        if p["start_delay_s"] <= 0 and p["wait_subscribers"] <= 0:
            return True
        waited = time.monotonic() - self.held_wall if self.held_wall else 0.0
        return waited >= p["start_delay_s"] and self.count_subscribers(STATE_TOPIC) >= 1 + p["wait_subscribers"]

    def on_timer(self) -> None:
        if self.held is not None and self.ready_to_start():
            s, self.held = self.held, None
            if not self.stamps:
                self.on_state(s)      # lockstep: the plant waits for this answer
            # stamps: the plant samples on its own; start from the next (fresh) State
            return
        if self.seen_state and self.sweep.heartbeat():
            self.drain()       # no State for progress_every_s (a stalled plant): say where the sweep is
        if self.finished_wall is not None and time.monotonic() - self.finished_wall >= self.p["linger_s"]:
            self.done = True
        elif not self.seen_state and self.held is None and time.monotonic() - self.wall0 > 1.0 + self.kicks:
            # Discovery race: the plant published State 0 before our subscription matched, and now
            # waits (lockstep) for its answer: the controller for our reference (reference
            # injection) or the plant for our command (plant_input). Answer sample 0 with zero.
            self.kicks += 1
            if self.ref_pub is not None and self.ref_pub.get_subscription_count() > 0:
                self.ref_pub.publish(Reference(sample_index=0))
            elif self.inj is PLANT_INPUT and self.cmd_pub.get_subscription_count() > 0:
                self.cmd.state_index, self.cmd.value = 0, 0.0
                self.cmd_pub.publish(self.cmd)

    def close(self) -> None:
        """Before the node goes: a recorder that lags gets the tail of the sweep (excitation, command,
        reference: what this writer still holds dies with the process). A sweep stopped before its end
        leaves its points so far in ``result_file`` as ``interrupted``."""
        if self.finished_wall is None and self.seen_state:
            self.write_result(self.partial_result("interrupted", "stopped before the sweep's end"))
        late = wait_acked((self.exc_pub, self.cmd_pub, self.ref_pub, self.point_pub, self.result_pub), 5.0)
        if late:
            self.get_logger().warning(f"not acknowledged by every subscriber within 5 s: {late}")

    def on_fatal(self, err) -> None:
        if self.inj.uses_command:
            self.cmd.value = 0.0
            self.cmd_pub.publish(self.cmd)


def progress_line(pr) -> str:
    """One progress line: point i of the planned total, phase, frequency, ETA and elapsed in wall-clock
    seconds, the simulated time beside them."""
    eta = f"ETA {pr.eta_wall_s:.0f} s" if math.isfinite(pr.eta_wall_s) else "ETA -- (rate not measured yet)"
    return (f"point {pr.point_index + 1}/{pr.point_count} {pr.phase}{' (still)' if pr.heartbeat else ''} "
            f"w = {pr.w_rad_s:.5g} rad/s: {eta}, elapsed {pr.elapsed_wall_s:.1f} s (wall clock); simulated "
            f"{pr.elapsed_s:.2f} s, {pr.eta_s:.2f} s to go")


def extrema_text(res: Any, refine: bool, a: dict[str, Any] | None = None) -> str:
    """w_r, w_ar and the peak-to-dip of a sweep result, or why they are not given (never nan); when
    they are not, the gain and phase ranges of the points ``a`` (``res.arrays()``): what an
    equalized closed loop (no resonant peak, no anti-resonant dip) does show."""
    figs = [("w_r", res.w_r_rad_s, "{:.5g} rad/s"), ("w_ar", res.w_ar_rad_s, "{:.5g} rad/s"),
            ("peak-to-dip", res.peak_to_dip_db, "{:.3f} dB")]
    text = ", ".join(f"{n} = {f.format(v)}" if math.isfinite(v) else f"{n} not located" for n, v, f in figs)
    if all(math.isfinite(v) for _, v, _ in figs):
        return text
    why = ("refine: false, and a grid does not resolve them; `torsion bode` on the bag says where they are"
           if not refine else "no resonance peak / anti-resonance dip stands out 3 dB from the grid's trend")
    if a is not None and len(a["w_rad_s"]):
        text += (f"; gain {a['gain_db'].min():.3f} .. {a['gain_db'].max():.3f} dB, phase "
                 f"{a['phase_deg'].min():.2f} .. {a['phase_deg'].max():.2f} deg")
    return f"{text} ({why})"


def main(args=None) -> int:
    return run(Analyzer, args)


if __name__ == "__main__":
    raise SystemExit(main())

