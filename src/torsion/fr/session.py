"""One sweep session, ROS-free: the analyzer's work per sample, between the loop and its machine.

:class:`AnalyzerSession` pairs a frequency-response machine (the stepped sine's
:class:`torsion.fr.SweepMachine` or the chirp's :class:`torsion.fr.chirp.ChirpMachine`, both a
:class:`Machine`) with the loop it measures: given sample k's measurement (and, on the rig, its
stamp) it asks the machine for the excitation, forms the command or the reference that answers the
sample (:class:`torsion.sim.Injection`; the weak loop of an open-loop sweep), feeds the response's
pair back and returns the :class:`Answer` to send. A ``controller_output`` sweep takes the
controller's raw command for k as well (:meth:`AnalyzerSession.controller`) and answers when both
are in. The analyzer node passes it each State and publishes the answers and the machine's events;
:func:`torsion.fr.simulate.simulate_sweep` drives the same session with the core plant and a law
(``law``: the controller's step, so the session forms c and u itself): one injection path.

Injection points (the analyzer's ``injection``): ``plant_input`` (open loop: u = excitation - weak
PD loop, G = Y/U), ``reference`` (closed loop: the reference r, r', r'' for sample k; Y/R),
``controller_output`` (loop gain: u = c + excitation; L = -C/U). Timebase ``samples`` (a lockstep
plant at ``control_period_s``: the first sample's dt must equal it) or ``stamps`` (the rig: the
excitation at the stamp's time since the first sample; torsion.fr.windows).
"""
from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Mapping
from typing import Any, Protocol

from torsion import params as params_mod
from torsion.fr.chirp import ChirpMachine, ChirpPlan
from torsion.fr.loop import StabilizingLoop, gains_for
from torsion.fr.plan import INJECTIONS, PLAN_KEYS, PointSpec, stepped_plan
from torsion.fr.results import PointResult, SweepResult, extrema_text, progress_line
from torsion.fr.sweep import SweepMachine
from torsion.jsonio import write_json_atomic
from torsion.model import MODE_OF_INPUT
from torsion.sim import CONTROLLER_OUTPUT, PLANT_INPUT, REFERENCE, Measurement, injection, signal_getter

#: wall s a plant fault holds the sweep after the plant last said it (the rig driver repeats its
#: diagnostics every diagnostics_period_s, 1 s by default, while a fault lasts, and says OK after it)
FAULT_HOLD_S = 2.5


class Machine(Protocol):
    """What a session drives: the stepped sine and the chirp alike."""

    plan: Any
    events: list[tuple[str, Any]]
    result: SweepResult | None
    value: float          # the excitation at the last sample, its rate (/s) and acceleration (/s^2)
    rate: float
    accel: float
    input_name: str       # the response's input and output signals
    output_name: str

    @property
    def base_count(self) -> int: ...
    @property
    def finished(self) -> bool: ...
    @property
    def aborted(self) -> bool: ...
    @property
    def current(self) -> PointSpec | None: ...
    @property
    def measuring(self) -> bool: ...
    @property
    def next_sample(self) -> int | None: ...
    @property
    def results(self) -> list[PointResult]: ...
    def elapsed_s(self) -> float: ...
    def excitation(self, k: int, t_s: float | None = None) -> float: ...
    def feed(self, k: int, input_value: float, output_value: float, command: float | None = None,
             t_s: float | None = None) -> None: ...
    def note(self, why: str) -> None: ...
    def hold(self, on: bool) -> None: ...
    def abort(self, why: str, k: int | None = None) -> None: ...
    def heartbeat(self, k: int | None = None) -> bool: ...
    def pop_events(self) -> list[tuple[str, Any]]: ...


@dataclasses.dataclass
class Answer:
    """What answers sample k: the excitation (and the point it belongs to, as before the sample was
    fed), and the command (plant_input; controller_output once the controller's is in) or the
    reference (reference injection) to send. ``idle``: the sweep had ended, nothing was fed (the
    answer is zero); ``repeat``: a State seen before (a paused lockstep plant republished it), the
    last answer to send again."""

    k: int
    excitation: float
    point: PointSpec | None
    measuring: bool
    command: float | None = None
    reference: tuple[float, float, float] | None = None
    idle: bool = False
    repeat: bool = False


def check_params(p: Mapping[str, Any], error: Callable[[str, str], Exception]) -> None:
    """The analyzer's checks of its parameter values (ANALYZER_KEYS), at start-up and before a change
    at run time; ``error(name, text)`` makes the exception."""
    if p["injection"] not in INJECTIONS:
        raise error("injection", f"must be one of {sorted(INJECTIONS)}, got {p['injection']!r}")
    if p["input"] not in MODE_OF_INPUT:
        raise error("input", f"must be one of {sorted(MODE_OF_INPUT)}, got {p['input']!r}")
    if p["excitation"] not in ("stepped", "chirp"):
        raise error("excitation", f"must be stepped or chirp, got {p['excitation']!r}")
    if p["excitation"] == "stepped":
        stepped_plan(p, error=error)
    if not p["progress_every_s"] > 0:
        raise error("progress_every_s", f"must be > 0 s, got {p['progress_every_s']!r}")
    if not p["linger_s"] >= 0:
        raise error("linger_s", f"must be >= 0 s, got {p['linger_s']!r}")


def machine_for(p: Mapping[str, Any], error: Callable[[str, str], Exception]) -> Machine:
    """The machine the analyzer's parameters ask for: a chirp survey or a stepped sweep."""
    name = injection(p["injection"]).input_name
    if p["excitation"] == "chirp":
        plan = ChirpPlan(dt_s=p["control_period_s"], w_min_rad_s=p["w_min_rad_s"], w_max_rad_s=p["w_max_rad_s"],
                         amplitude=p["amplitude"], resolution_rad_s=p["chirp_resolution_rad_s"],
                         settle_periods=p["chirp_settle_sweeps"], measure_periods=p["chirp_sweeps"],
                         injection=p["injection"], output_limit=p["output_limit"],
                         command_limit=p["command_limit"], timebase=p["timebase"])
        return ChirpMachine(plan, output_name=p["output"], input_name=name)
    return SweepMachine(stepped_plan(p, error=error), output_name=p["output"], input_name=name,
                        progress_every_s=p["progress_every_s"])


class AnalyzerSession:
    """A sweep's session; see the module docstring. ``law(measurement, reference, dt_s) -> c``: the
    controller in the loop, stepped here (simulations); None: the loop's own controller answers
    (reference) or sends its command (:meth:`controller`), or the weak loop ``loop`` (plant_input)."""

    def __init__(self, machine: Machine, injection_name: str, output: str, *, loop: StabilizingLoop | None = None,
                 law: Callable[[Measurement, Any, float], float] | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.machine, self.inj, self.output = machine, injection(injection_name), output
        self.loop, self.law, self.clock = loop or StabilizingLoop(), law, clock
        self.out_get = signal_getter(output)
        self.stamps = machine.plan.timebase == "stamps"
        self.chirp = isinstance(machine.plan, ChirpPlan)
        self.t0_ns: int | None = None
        self.wall0, self.sweep_wall0 = clock(), math.nan
        self.started = False
        self.finished_wall: float | None = None     # the wall time of the end event
        self.last: Answer | None = None
        self.y_of: dict[int, float] = {}
        self.raw_of: dict[int, float] = {}
        self.noted: set[tuple[int, str]] = set()
        self.faulted: dict[str, float] = {}       # plant status name -> wall time it was last said faulted

    @property
    def frame_id(self) -> str:
        """The excitation's header.frame_id: how the offline recompute estimates it (the stamp estimator,
        the chirp's numbers; '' = the stepped sine on samples)."""
        return "timebase=stamps" if self.stamps else self.machine.plan.frame_id() if self.chirp else ""

    @classmethod
    def from_params(cls, p: Mapping[str, Any], error: Callable[[str, str], Exception]) -> AnalyzerSession:
        """The session of the analyzer node's parameters (ANALYZER_KEYS)."""
        check_params(p, error)
        loop = None
        if p["injection"] == PLANT_INPUT.name:
            loop = (gains_for(params_mod.load(p["params"]), p["loop_w_rad_s"], p["loop_zeta"], p["input"])
                    if p["loop_w_rad_s"] > 0 else StabilizingLoop(p["loop_kp"], p["loop_kd"]))
        return cls(machine_for(p, error), p["injection"], p["output"], loop=loop)

    def apply(self, p: Mapping[str, Any], changed: set[str], error: Callable[[str, str], Exception]) -> None:
        """A live parameter change, between two samples: the new plan for the points not started yet
        (refinement probes included), the guards at once; a chirp's excitation is fixed for the run."""
        sw = self.machine
        if changed & set(PLAN_KEYS + ("amplitude_schedule", "amplitude_max")):
            if not isinstance(sw, SweepMachine):
                raise ValueError(f"{sorted(changed)}: a chirp survey's excitation is fixed for the run "
                                 "(excitation: stepped takes these at the next point)")
            plan = stepped_plan(p, error=error)
            sw.plan = sw.schedule.plan = plan
            sw.schedule.queued[:] = [plan.point(q.index, q.w_target_rad_s) for q in sw.schedule.queued]
        if isinstance(sw, SweepMachine):
            sw.progress_every_s = float(p["progress_every_s"])

    # --- per sample -------------------------------------------------------------
    def state(self, k: int, meas: Measurement, dt_s: float, stamp_ns: int | None = None) -> Answer | None:
        """Sample k measured (stamps: ``stamp_ns`` its time): the answer, or None for a sample older
        than the last answered one."""
        sw = self.machine
        nxt = sw.next_sample
        if nxt is not None and k < nxt:
            return dataclasses.replace(self.last, repeat=True) if self.last and k == nxt - 1 else None
        t = None
        if self.stamps:
            assert stamp_ns is not None, "timebase stamps: each sample needs its stamp"
            self.t0_ns = stamp_ns if self.t0_ns is None else self.t0_ns
            t = (stamp_ns - self.t0_ns) * 1e-9
        if not self.started:
            self.started, self.sweep_wall0 = True, self.clock()   # the sweep's wall time starts at its first sample
            if not self.stamps and abs(dt_s - sw.plan.dt_s) > 1e-9 * sw.plan.dt_s:
                sw.abort(f"State.dt_s = {dt_s:g} s but control_period_s = {sw.plan.dt_s:g} s")
        y = self.out_get(meas)
        if self.faulted:        # the plant still faulted: the point waits (Machine.hold)
            now = self.clock()
            self.faulted = {n: said for n, said in self.faulted.items() if now - said <= FAULT_HOLD_S}
        sw.hold(bool(self.faulted))
        was_finished = sw.finished
        r = sw.excitation(k, t) if self.stamps else sw.excitation(k)
        a = self.last = Answer(k, r, sw.current, sw.measuring, idle=was_finished or sw.finished)
        inj = self.inj
        if self.law is not None:
            c = float(self.law(meas, inj.reference(r, sw.rate, sw.accel), sw.plan.dt_s))
            u = inj.command(r, c)
            sw.feed(k, *inj.pair(r, y, u, c), command=u, t_s=t)
            a.command = 0.0 if sw.aborted else u
        elif inj is PLANT_INPUT:
            u = self.loop.command(r, meas.position[0], meas.velocity[0]) if not sw.finished else 0.0
            sw.feed(k, *inj.pair(r, y, u, None), command=u, t_s=t)
            a.command = 0.0 if sw.aborted else u
        elif inj is REFERENCE:
            sw.feed(k, *inj.pair(r, y, None, None), t_s=t)
            rr = inj.reference(r, sw.rate, sw.accel)
            a.reference = (rr.position, rr.velocity, rr.acceleration)
        else:
            self.y_of[k] = y
            a.command = self._join(k)
        return a

    def controller(self, k: int, c: float) -> float | None:
        """controller_output: the controller's command c for sample k; once State k is in too, the
        command u = c + excitation to send (0 once the sweep aborted), else None."""
        assert self.inj is CONTROLLER_OUTPUT, "only a controller_output sweep takes the controller's command"
        self.raw_of[k] = c
        return self._join(k)

    def _join(self, k: int) -> float | None:
        if k not in self.y_of or k not in self.raw_of:
            return None
        y, c = self.y_of.pop(k), self.raw_of.pop(k)
        sw = self.machine
        r = sw.value
        u = self.inj.command(r, c)
        sw.feed(k, *self.inj.pair(r, y, u, c), command=u)
        return 0.0 if sw.aborted else u

    # --- faults -------------------------------------------------------------------
    def controller_fault(self, law: str, reason: str) -> None:
        """A faulted law commands 0 from then on: the loop under test is gone, so the sweep aborts and
        says why instead of measuring the open plant and calling it complete."""
        if not self.machine.finished:
            self.machine.abort(f"{law or 'the'} controller is in FAULT: {reason or 'no reason given'}")

    def plant_fault(self, name: str, message: str) -> str | None:
        """A plant fault (the rig driver's ERROR or STALE diagnostics) while the sweep runs: the point
        in progress is marked, and measured again once the plant says that status is OK again
        (:meth:`plant_ok`; or has not repeated it for FAULT_HOLD_S): Machine.note, Machine.hold. The
        line to log, once per status name and point."""
        sw = self.machine
        if not self.started or sw.finished:
            return None
        self.faulted[name] = self.clock()
        cur = sw.current
        sw.note(f"{name}: {message}")
        key = (cur.index if cur is not None else -1, name)
        if key in self.noted:
            return None
        self.noted.add(key)
        return f"point {key[0]} disturbed, measured again: {name}: {message}"

    def plant_ok(self, name: str) -> None:
        """The plant says status ``name`` is OK (or a warning) again: it holds the sweep no more."""
        self.faulted.pop(name, None)

    def plant_status(self, name: str, faulted: bool, message: str = "") -> str | None:
        """One status of the plant's diagnostics: :meth:`plant_fault` when it is a fault (ERROR or
        STALE), else :meth:`plant_ok`. The line to log, if any."""
        if faulted:
            return self.plant_fault(name, message)
        self.plant_ok(name)
        return None

    # --- results ------------------------------------------------------------------
    def partial(self, status: str, reason: str = "") -> dict[str, Any]:
        """The points measured so far, as the final result's keys (extrema not located: nan)."""
        pts = sorted(self.machine.results, key=lambda r: r.w_rad_s)
        return SweepResult(status, reason, -1, pts, None, None, self.machine.elapsed_s()).as_dict()

    def record(self, result: dict[str, Any]) -> dict[str, Any]:
        """A result as ``result_file`` holds it: with the injection, the output and the wall times."""
        now = self.clock()
        return {**result, "injection": self.inj.name, "output": self.output, "wall_s": now - self.wall0,
                "sweep_wall_s": now - self.sweep_wall0}

    def write(self, path: str, result: dict[str, Any]) -> str | None:
        """``result`` (:meth:`record`) to ``result_file`` ``path`` ('' = none), atomically replaced; the
        error line when it cannot be written (the sweep goes on)."""
        if not path:
            return None
        try:
            write_json_atomic(path, self.record(result))
        except OSError as err:
            return f"cannot write result_file {path}: {err.strerror or err}"
        return None

    def describe(self) -> str:
        """The start-up line: what is swept, over which grid, for how long."""
        sw, plan = self.machine, self.machine.plan
        what = (f"chirp {self.inj.name}: {sw.base_count} bins" if self.chirp
                else f"sweep {self.inj.name}: {sw.base_count} points")
        return (f"{what} {plan.grid()[0]:.4g}..{plan.grid()[-1]:.4g} rad/s, "
                f"{'sweeps' if self.chirp else 'base grid'} {plan.duration_s():.1f} s simulated, output "
                f"{self.output}, dt {plan.dt_s:g} s, timebase {plan.timebase}")

    def event(self, kind: str, ev: Any, refine: bool = True) -> tuple[list[tuple[str, str]], dict[str, Any] | None]:
        """A machine event (progress, point, done) as the lines to log, (level, text), and the result to
        write (None: nothing new): the points so far after a point, the final result at the end."""
        if kind == "progress":
            say = ev.phase in ("settling", "refining") or ev.heartbeat or (self.chirp and ev.phase == "measuring")
            return ([("info", progress_line(ev))] if say else []), None
        if kind == "point":
            e, sp = ev.estimate, ev.spec
            line = (f"point {sp.index}: w = {sp.w_rad_s:.5g} rad/s gain = {e.gain_db:.3f} dB phase = "
                    f"{ev.phase_deg:.2f} deg quality = {e.quality_db:.1f} dB coherence = {e.coherence:.5f}")
            return [("info", line)], self.partial("running")
        res: SweepResult = ev
        self.finished_wall = self.clock()
        lines = [("info" if res.status == "complete" else "error",
                  f"sweep {res.status}{': ' + res.reason if res.reason else ''}; {len(res.points)} points, "
                  f"{extrema_text(res, refine, res.arrays())}, {res.elapsed_s:.2f} s simulated in "
                  f"{self.finished_wall - self.wall0:.1f} s wall")]
        hit = [q for q in res.points if q.faults]
        if hit:
            lines.append(("warning", f"{len(hit)} of {len(res.points)} points disturbed by plant faults (marked "
                                     f"'faults' in the result; measured again: 'remeasured' times): " + "; ".join(
                                         f"point {q.spec.index} ({q.w_rad_s:.4g} rad/s, {q.remeasured}x): "
                                         f"{' / '.join(q.faults)}" for q in hit)))
        return lines, res.as_dict()

    @property
    def exit_code(self) -> int:
        """0 while running and after a complete sweep; 3 after an aborted one."""
        res = self.machine.result
        return 3 if res is not None and res.status != "complete" else 0


__all__ = ["FAULT_HOLD_S", "AnalyzerSession", "Answer", "Machine", "check_params", "machine_for"]
