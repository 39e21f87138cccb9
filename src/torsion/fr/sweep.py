"""The stepped-sine sweep machine: the one orchestrator of a sweep (what the analyzer node wires,
what the core and block simulations drive).

Sample by sample (the analyzer node, :func:`torsion.fr.simulate.simulate_sweep`), per sample k:

    r = sweep.excitation(k)                 # injected value at sample k (0 when finished)
    ... the caller forms the command (torsion.sim.Injection.command, or the weak loop)
    sweep.feed(k, input_value, output_value[, command])

``input_value``/``output_value`` are the pair whose fundamental ratio is the
response (:meth:`torsion.sim.Injection.pair`): open loop (plant_input) the
command actually applied and the plant output, closed loop (reference) the
reference and the output, controller output injection the command sent to the
plant and minus the controller's own output (giving the loop gain L = -C/U).

By blocks (``seekable=True``, a source that can produce any window of a point at
once: the closed-form block simulation :func:`torsion.fr.blocksim.sweep_linear`):

    while (b := sweep.want()) is not None:     # Block: the point, its samples b.index in [start, stop)
        u, y = source(b.spec, b.index)
        sweep.feed_block(b, u, y)               # b.closes: the point ends with this block

The machine alone schedules (:mod:`torsion.fr.schedule`: base grid, amplitude
scheduling, refinement of resonance and anti-resonance, unwrap), runs each
point's window (:mod:`torsion.fr.windows`: excitation, settling, measurement
window, divergence guard, estimate; one class per timebase), checks the guards
and reports progress; ``events`` collects what the node publishes
(("progress", Progress), ("point", PointResult), ("done", SweepResult)).

Guards (checked in ``feed``): non-finite values, |output| > output_limit,
|command| > command_limit, and the window's divergence guard. A trip aborts the
sweep: ``excitation`` returns 0 from then on, ``result.status == "aborted"`` and
``result.reason`` says which point, which frequency and why.

Timebase ``stamps`` (``plan.timebase``, for a plant sampled at the rate it
achieves, e.g. the rig): call ``excitation(k, t_s)`` and ``feed(..., t_s=)``
with the sample's time stamp (s, any origin, strictly increasing); indices must
increase but may skip (:class:`torsion.fr.windows.StampWindow` says how a point
settles, is measured and estimated).

Faults (:meth:`SweepMachine.note`): what disturbed the plant while a point ran (the rig driver's
diagnostics: a port lost, the drive not answering) marks that point (``PointResult.faults``; a note
between two points marks the next one) and measures it again from the next sample, settling included
(``PointResult.remeasured``; it then settles ``FAULT_SETTLE_FACTOR`` times its planned settle: a
fault leaves the loop further from its steady state than a change of frequency does; at most
``MAX_REMEASURE`` times a point, then it is measured through the fault and kept as it is; not by
blocks); in the stamps timebase a gap of more than
:func:`torsion.fr.windows.gap_limit_s` between two samples (no sample: an encoder port gone) is such
a fault. The sweep goes on: a fault costs the time of the point it hit, not the sweep.

Progress: an event when a point starts settling (or refining), when it starts
measuring, and at least every ``progress_every_s`` of wall time (``clock``)
within a long point (:meth:`SweepMachine.heartbeat`). Each carries the planned total of points
(:meth:`Schedule.planned_count`), the simulated time elapsed and left, and the
wall-clock ETA (the simulated time left at the wall seconds per simulated
second so far).
"""
from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np

from torsion.fr.errors import SweepStateError
from torsion.fr.lockin import PointEstimate
from torsion.fr.plan import PointSpec, SweepPlan
from torsion.fr.results import Outcome, PointResult, Progress, SweepResult
from torsion.fr.schedule import Schedule
from torsion.fr.windows import SampleWindow, StampWindow, WindowAbort, gap_limit_s
from torsion.sim.injection import PLANT_INPUT, injection

#: A signal the guards check: one sample's value, or a block's array.
_Signal = TypeVar("_Signal", float, np.ndarray)

#: Times a point is measured again after faults (SweepMachine.note) before it is kept as measured.
MAX_REMEASURE = 20
#: A point measured again after a fault settles this many times its planned settle first.
FAULT_SETTLE_FACTOR = 3
#: Wall seconds between progress events within a long point, by default.
PROGRESS_EVERY_S = 10.0
#: Wall seconds measured before the wall-clock ETA is given (the rate of the first instants is noise).
RATE_MIN_WALL_S = 0.2


@dataclasses.dataclass(frozen=True, eq=False)
class Block:
    """Samples ``index`` (ascending, within [start, stop)) of point ``spec`` (whose first sample is
    ``k0``) the machine needs next: all of [start, stop) for a measurement window, a strided subset of
    each period for a settled test (:func:`torsion.fr.windows.test_offsets`)."""

    spec: PointSpec
    k0: int
    start: int
    stop: int
    closes: bool        # the point's measurement window: the point ends with it
    index: np.ndarray   # the samples j of the point (0 = its first) wanted


class SweepMachine(Outcome):
    """Stepped-sine sweep driven one sample (or one block) at a time; see the module docstring."""

    def __init__(self, plan: SweepPlan, *, output_name: str = "position[0]", input_name: str | None = None,
                 seekable: bool = False, clock: Callable[[], float] = time.monotonic,
                 progress_every_s: float = PROGRESS_EVERY_S) -> None:
        self.plan = plan
        self._inj = injection(plan.injection)
        self.output_name = output_name
        self.input_name = input_name or self._inj.input_name
        self.stamps = plan.timebase == "stamps"
        if seekable and self.stamps:
            raise SweepStateError("blocks need the samples timebase (a stamp run is fed sample by sample)")
        self.seekable = seekable
        self.schedule = Schedule(plan)
        self.events: list[tuple[str, Any]] = []
        self.result: SweepResult | None = None
        self._win: SampleWindow | StampWindow | None = None
        self._k_start = 0
        self._next_k: int | None = None
        self._fed_k: int | None = None
        self._k0: int | None = None
        self._t_now: float | None = None     # stamps: the last sample's time, the sweep's first, the point's first (s)
        self._t0: float | None = None
        self._t_start: float | None = None
        self._clock, self.progress_every_s = clock, float(progress_every_s)
        self._wall0: float | None = None
        self._last_progress_wall = 0.0
        self._planned_done = 0.0   # samples finished points were planned to take, and took (the ETA's scale)
        self._taken_done = 0.0
        self._point_plan = 0       # samples the current point is planned to take (its spec as opened)
        self.value = 0.0      # excitation at the last sample, its rate (/s) and acceleration (/s^2)
        self.rate = 0.0
        self.accel = 0.0
        self._faults: list[str] = []   # notes on the point in progress (or the next one, between points)
        self._remeasured = 0           # times the point in progress was started again after a fault
        self._remeasure = False        # a fault since the last sample: start the point again at the next
        self._held = False             # the plant says it is still faulted: every sample starts the point again
        self._planned_spec: PointSpec | None = None

    # ------------------------------------------------------------------
    @property
    def current(self) -> PointSpec | None:
        return self._win.spec if self._win is not None else None

    @property
    def measuring(self) -> bool:
        return self._win is not None and self._win.phase == "measuring"

    @property
    def next_sample(self) -> int | None:
        """The sample index excitation() expects next (None before the first)."""
        return self._next_k

    @property
    def base_count(self) -> int:
        return self.schedule.base_count

    @property
    def results(self) -> list[PointResult]:
        return self.schedule.results

    def point_count(self) -> int:
        """The planned total of points (base grid + planned refinement)."""
        return self.schedule.planned_count()

    def elapsed_s(self, k: int | None = None) -> float:
        """Simulated time since the sweep started, s."""
        if self._k0 is None:
            return 0.0
        if self.stamps:
            assert self._t_now is not None and self._t0 is not None
            return float(self._t_now - self._t0 + self.plan.dt_s)
        assert self._next_k is not None
        k = self._next_k - 1 if k is None else k
        return (k - self._k0 + 1) * self.plan.dt_s

    def eta_s(self, k: int) -> float:
        """Simulated time left, s: the work left as planned (the current point's rest, the queued
        points, the refinement at its planned points, each the size of the current point), scaled by
        what the finished points took against their plan (adaptive settling takes longer than the
        planned minimum: a sweep with settle_s 0.02 and max_settle_s 1 takes many times its plan)."""
        win = self._win
        if win is None:
            return 0.0
        scale = self._taken_done / self._planned_done if self._planned_done > 0 else 1.0
        tau = self._tau()
        done = tau / self.plan.dt_s if tau is not None else k - self._k_start
        rest = max(self._point_plan * scale - done, win.remaining(k - self._k_start, tau), 0.0)
        later = sum(p.total_samples for p in self.schedule.queued)
        sch = self.schedule
        left = sch.planned_refine_points() - sch.refine_points
        later += max(0, left) * (win.spec.settle_samples + win.spec.measure_samples)
        return (rest + later * scale) * self.plan.dt_s

    # --- sample by sample -------------------------------------------------------------
    def excitation(self, k: int, t_s: float | None = None) -> float:
        """Injected value at sample k (call once per sample, k consecutive; stamps: t_s its time, s)."""
        gap = 0.0
        if self.seekable:
            raise SweepStateError("a seekable sweep is fed by want() / feed_block()")
        if self.stamps:
            if t_s is None or not math.isfinite(t_s):
                raise SweepStateError(f"timebase 'stamps' needs the time stamp of sample {k}, got {t_s!r}")
            if self._next_k is not None and k < self._next_k:
                raise SweepStateError(f"sample {k} given after sample {self._next_k - 1} (indices must increase)")
            if self._t_now is not None and not self.finished and t_s <= self._t_now:
                self._next_k = k + 1
                self.abort(f"sample {k} stamp {t_s:.9f} s is not after the previous one ({self._t_now:.9f} s)", k)
                return 0.0
            gap = t_s - self._t_now if self._t_now is not None else 0.0
            self._t_now = t_s
        else:
            if self._next_k is not None and k != self._next_k:
                raise SweepStateError(f"sample {k} given, expected {self._next_k} (samples must be consecutive)")
            if self._fed_k is not None and self._fed_k != k - 1 and not self.finished:
                raise SweepStateError(f"sample {k - 1} was never fed")
        self._next_k = k + 1
        if self._k0 is None:
            self._k0, self._t0 = k, t_s
            self._wall0 = self._last_progress_wall = self._clock()
        if self.finished:
            return self._zero()
        if self.stamps and gap > gap_limit_s(self.plan.dt_s):
            self.note(f"no sample for {gap:.3f} s before sample {k} (nominal period {self.plan.dt_s:g} s)")
        win = self._win
        if win is not None and (self._remeasure or self._held):
            win = self._reopen(k)
        if win is not None and win.closes_at(self._tau()):
            try:
                est = win.finish()
            except WindowAbort as why:
                self.abort(str(why), k)
                return self._zero()
            self._close(est)
            win = None
        if win is None:
            win = self._open(k)
            if win is None:
                return self._zero()
        was = win.phase
        r = win.excite(k - self._k_start, self._tau())
        if win.phase != was:
            self._progress(k)
        elif not k & 63:
            self.heartbeat(k)
        self.value, self.rate, self.accel = r, win.rate, win.accel
        return r

    def feed(self, k: int, input_value: float, output_value: float, command: float | None = None,
             t_s: float | None = None) -> None:
        """The input/output pair of sample k (after ``excitation(k)``; stamps: the same t_s)."""
        if self.finished:
            self._fed_k = k
            return
        if self._next_k is None or k != self._next_k - 1:
            raise SweepStateError(f"feed({k}) without excitation({k}) first")
        if self.stamps and t_s is not None and t_s != self._t_now:
            raise SweepStateError(f"feed({k}) at t = {t_s!r} s but excitation({k}) was at {self._t_now!r} s")
        self._fed_k = k
        if not (math.isfinite(input_value) and math.isfinite(output_value)
                and (command is None or math.isfinite(command))):
            return self.abort(f"non-finite signal at sample {k} (input {input_value!r}, output {output_value!r}, "
                              f"command {command!r})", k)
        why = self._limits(abs(output_value), self._command_of(command, input_value))
        if why:
            return self.abort(why, k)
        assert self._win is not None, "feed() while a point runs"
        try:
            est = self._win.add(k - self._k_start, self._tau(), input_value, output_value)
        except WindowAbort as err:
            return self.abort(str(err), k)
        if est is not None:
            self._close(est)

    # --- by runs of samples (the compiled sample loop, torsion.kernel) ---------------------
    def run_length(self, k: int) -> int:
        """After ``excitation(k)``: how many samples from k on (k included) the current point takes
        with no decision of the machine in between (0 when finished); a sample loop may produce them
        at once and give them to :meth:`feed_run`."""
        win = self._win
        if self.finished or win is None or not isinstance(win, SampleWindow) or self._next_k != k + 1:
            return 0
        return win.run_length(k - self._k_start)

    def divergence_state(self) -> np.ndarray:
        assert isinstance(self._win, SampleWindow), "runs of samples: a sample window"
        return self._win.divergence_state()

    def feed_run(self, k: int, input_values: np.ndarray, output_values: np.ndarray,
                 divergence: np.ndarray, search: tuple[int, int] | None = None) -> None:
        """Samples k .. k + n - 1 (within :meth:`run_length` of k, ``excitation(k)`` given), fed as
        ``feed`` would one by one: their excitation was the point's A sin(w j dt), and none tripped
        a guard (the sample loop checks them as thresholds and stops before one that does; that
        sample goes through ``excitation`` and ``feed``). ``divergence``: the window's divergence
        guard state after them, ``search`` the settled test's (extra periods, still searching) when
        the loop ran it (:meth:`torsion.fr.windows.SampleWindow.add_run`)."""
        n = len(input_values)
        if n == 0:
            return
        win = self._win
        j_last = k + n - 1 - self._k_start
        if not isinstance(win, SampleWindow) or self._next_k != k + 1 or n > win.run_length(k - self._k_start):
            raise SweepStateError(f"feed_run({k}, {n} samples) does not follow excitation({k}) within its run")
        if n > 1:
            self._next_k = k + n
            self.value, self.rate, self.accel = win.excite(j_last), win.rate, win.accel
        self._fed_k = k + n - 1
        est = win.add_run(k - self._k_start, np.asarray(input_values, float), np.asarray(output_values, float),
                          divergence, search)
        if est is not None:
            self._close(est)
        self.heartbeat(k + n - 1)

    # --- by blocks --------------------------------------------------------------------
    def want(self) -> Block | None:
        """The samples needed next (seekable sweeps), None when the sweep is finished."""
        if not self.seekable:
            raise SweepStateError("want() needs SweepMachine(..., seekable=True)")
        if self._k0 is None:
            self._k0, self._next_k = 0, 0
            self._wall0 = self._last_progress_wall = self._clock()
        if self.finished:
            return None
        win = self._win
        if win is None:
            win = self._open(self._next_k or 0)
            if win is None:
                return None
        assert isinstance(win, SampleWindow), "blocks: sample windows (seekable needs the samples timebase)"
        was = win.phase
        start, stop, index = win.want()
        if win.phase != was:
            self._progress(self._k_start + start)
        else:
            self.heartbeat(self._k_start + start)
        return Block(win.spec, self._k_start, start, stop, closes=win.phase == "measuring", index=index)

    def feed_block(self, block: Block, input_values: np.ndarray, output_values: np.ndarray,
                   command: np.ndarray | None = None) -> None:
        """The input/output pairs of ``block``'s samples (guards as ``feed``, divergence not evaluated)."""
        if self.finished:
            return
        if self._win is None or block.spec.index != self._win.spec.index or block.k0 != self._k_start:
            raise SweepStateError(f"feed_block for point {block.spec.index} at sample {block.k0}, which is not the "
                                  f"point being measured")
        u, y = np.asarray(input_values, float), np.asarray(output_values, float)
        k_end = block.k0 + block.stop - 1
        bad = ~(np.isfinite(u) & np.isfinite(y))
        if command is not None:
            bad |= ~np.isfinite(command)
        if bad.any():
            i = int(np.argmax(bad))
            k = block.k0 + int(block.index[i])
            return self.abort(f"non-finite signal at sample {k} (input {u[i]!r}, output {y[i]!r})", k)
        cmd = self._command_of(command, u)
        why = self._limits(float(np.max(np.abs(y))) if y.size else 0.0,
                           float(np.max(np.abs(cmd))) if cmd is not None and np.size(cmd) else None)
        if why:
            return self.abort(why, k_end)
        assert isinstance(self._win, SampleWindow)
        est = self._win.add_block(block.start, u, y)
        self._next_k = max(self._next_k or 0, k_end + 1)
        if est is not None:
            self._next_k = self._k_start + self._win.spec.total_samples
            self._close(est)

    # ------------------------------------------------------------------------------------
    def note(self, why: str) -> None:
        """A fault outside the machine's view (e.g. the rig driver's diagnostics) while the current point
        runs: the point is marked with ``why`` (once per reason) and measured again from the next sample
        (up to MAX_REMEASURE times; a sweep by blocks only marks it); between points, the next one is
        marked."""
        if self.finished:
            return
        if why not in self._faults:
            self._faults.append(why)
        if self._win is not None and not self.seekable and self._remeasured < MAX_REMEASURE and not self._held:
            self._remeasure = True      # (held: the point is started again at every sample anyway)

    def hold(self, on: bool) -> None:
        """While ``on`` (the plant says it is still faulted, e.g. the rig driver's diagnostics are not OK
        again yet): the point in progress is not measured, every sample starts it again (settling
        included; one re-measurement after the fault however long it lasts, no progress event per
        sample). A window opened while the drive is down would take its settling and its divergence
        reference from a loop that is not running."""
        self._held = bool(on)

    def abort(self, why: str, k: int | None = None) -> None:
        """Stop the sweep now (guards call this; a node may too, e.g. on a plant fault)."""
        if self.finished:
            return
        p = self.current
        where = f"point {p.index} (w = {p.w_rad_s:.6g} rad/s)" if p else "between points"
        self.result = self.schedule.result("aborted", f"{where}: {why}", p.index if p else 0, self.elapsed_s())
        self._win = None
        self.value = self.rate = self.accel = 0.0
        self._progress(k if k is not None else (self._next_k or 1) - 1, phase="aborted")
        self.events.append(("done", self.result))

    def heartbeat(self, k: int | None = None) -> bool:
        """A progress event if ``progress_every_s`` of wall time passed since the last one and a point
        is running (the machine calls this every 64 samples; a node may call it from a timer too, so
        a stalled plant does not silence it). Returns whether it sent one."""
        if self._win is None or self._wall0 is None or self._clock() - self._last_progress_wall < self.progress_every_s:
            return False
        self._progress((self._next_k or 1) - 1 if k is None else k, heartbeat=True)
        return True

    # ------------------------------------------------------------------------------------
    def _tau(self) -> float | None:
        if not self.stamps or self._t_start is None or self._t_now is None:
            return None
        return self._t_now - self._t_start

    def _zero(self) -> float:
        self.value = self.rate = self.accel = 0.0
        return 0.0

    def _command_of(self, command: _Signal | None, input_value: _Signal) -> _Signal | None:
        """The plant command the command limit checks: the one fed, else the input when it is the
        command (plant input injection), else none."""
        return command if command is not None else (input_value if self._inj is PLANT_INPUT else None)

    def _limits(self, out_abs: float, cmd: float | None) -> str:
        lim = self.plan.output_limit
        if lim > 0 and out_abs > lim:
            return f"output |{self.output_name}| = {out_abs:.6g} exceeds output_limit {lim:g}"
        clim = self.plan.command_limit
        if clim > 0 and cmd is not None and abs(cmd) > clim:
            return f"command |u| = {abs(cmd):.6g} exceeds command_limit {clim:g}"
        return ""

    def _open(self, k: int) -> SampleWindow | StampWindow | None:
        """Start the next point at sample k (or finish the sweep)."""
        spec = self.schedule.next_point()
        if spec is None:
            self.result = self.schedule.result("complete", "", 0, self.elapsed_s())
            self._progress(k, phase="done")
            self.events.append(("done", self.result))
            return None
        self._k_start = k
        self._t_start = self._t_now
        self._point_plan = spec.total_samples
        self._remeasure = False
        self._planned_spec = spec
        return self._window(spec, k)

    def _window(self, spec: PointSpec, k: int, say: bool = True) -> SampleWindow | StampWindow:
        self._win = (StampWindow(spec, self.plan) if self.stamps
                     else SampleWindow(spec, self.plan, seekable=self.seekable))
        if say:
            self._progress(k)
        return self._win

    def _reopen(self, k: int) -> SampleWindow | StampWindow:
        """The point in progress again from sample k, settling included (a fault disturbed it)."""
        assert self._win is not None and self._planned_spec is not None
        counted, self._remeasure = self._remeasure, False
        self._remeasured += counted
        self._k_start = k
        self._t_start = self._t_now
        spec = self._planned_spec
        return self._window(dataclasses.replace(spec, settle_samples=FAULT_SETTLE_FACTOR * spec.settle_samples), k,
                            say=counted)

    def _close(self, est: PointEstimate) -> None:
        assert self._win is not None
        spec = self._win.spec
        tau = self._tau()
        self._planned_done += self._point_plan
        self._taken_done += tau / self.plan.dt_s if tau is not None else max((self._next_k or 0) - self._k_start, 1)
        res = self.schedule.record(spec, est, tuple(self._faults), self._remeasured)
        self._faults.clear()
        self._remeasured = 0
        self.events.append(("point", res))
        self._win = None

    def _progress(self, k: int, phase: str | None = None, heartbeat: bool = False) -> None:
        win = self._win
        p = win.spec if win is not None else None
        if phase is None:
            assert win is not None and p is not None, "a phase of its own: only while a point runs"
            phase = "refining" if (p.index >= self.base_count and win.phase == "settling") else win.phase
        elapsed = self.elapsed_s(k) if self._k0 is not None else 0.0
        eta = self.eta_s(k) if p else 0.0
        now = self._clock()
        wall = now - self._wall0 if self._wall0 is not None else 0.0
        eta_wall = 0.0 if p is None else (eta * wall / elapsed if (elapsed > 0 and wall >= RATE_MIN_WALL_S)
                                           else math.nan)
        self._last_progress_wall = now
        res = self.schedule.results
        self.events.append(("progress", Progress(
            point_index=p.index if p else (res[-1].spec.index if res else 0),
            point_count=self.point_count(), w_rad_s=p.w_rad_s if p else math.nan, phase=phase,
            eta_s=eta, elapsed_s=elapsed, eta_wall_s=eta_wall, elapsed_wall_s=wall, heartbeat=heartbeat)))


__all__ = ["Block", "FAULT_SETTLE_FACTOR", "MAX_REMEASURE", "PointResult", "Progress", "SweepResult", "SweepMachine",
           "PROGRESS_EVERY_S"]
