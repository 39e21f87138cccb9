"""The plant's pacing, ROS-free: lockstep or realtime, the command watchdog, the tick figures.

:class:`PlantRunner` holds a :class:`torsion.sim.PlantSim` and its :class:`torsion.gate.CommandGate`
and decides, for the plant node, when the plant steps and with which command:

- **lockstep**: a command that answers sample k (the gate checks it against k) steps the plant to
  k + 1 at once, so a run is deterministic however slow the machine; with no valid answer within
  ``command_timeout_s`` (wall) the run is paused, and the node republishes State k every timeout
  (a late DDS match must not stall the run for good) until an answer comes;
- **realtime**: every tick steps the plant with the held command (the last accepted one), as a real
  drive does; after ``command_timeout_s`` without a valid command it holds 0 (the safe state). The
  tick times give the period jitter and the missed periods (:class:`TickStats`; more than 1 % missed
  is said while the run goes, at most every ``MISSED_WARN_EVERY_S``).

The runner returns what to say as (level, text) lines; the node publishes State after each step.
"""
from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable

import numpy as np

from torsion.gate import CommandGate, GateCounters, Verdict
from torsion.sim.plant import PlantSim

#: realtime: a warning while the run goes when more than 1 % of its periods were missed, at most this often (wall s)
MISSED_WARN_EVERY_S = 5.0
#: realtime: tick times kept for the jitter figures (the first this many periods of a run)
MAX_TICKS = 600_000

Lines = list[tuple[str, str]]


@dataclasses.dataclass(frozen=True)
class TickStats:
    """A realtime run's tick figures: period jitter |tick interval - period| (us), periods missed (a
    tick a period or more late skips, it does not burst), the steps achieved per wall second."""

    ticks: int
    period_s: float
    p50_jitter_us: float
    p99_jitter_us: float
    max_jitter_us: float
    missed_periods: int
    achieved_steps_per_s: float

    def line(self) -> str:
        return (f"period jitter over {self.ticks} ticks: p50_jitter_us={self.p50_jitter_us:.1f} "
                f"p99_jitter_us={self.p99_jitter_us:.1f} max_jitter_us={self.max_jitter_us:.1f} "
                f"missed_periods={self.missed_periods}")


class PlantRunner:
    """See the module docstring. ``duration_s`` 0: no end."""

    def __init__(self, sim: PlantSim, gate: CommandGate, *, lockstep: bool, command_timeout_s: float,
                 duration_s: float = 0.0, clock: Callable[[], float] = time.monotonic) -> None:
        self.sim, self.gate, self.lockstep, self.clock = sim, gate, lockstep, clock
        self.command_timeout_s = float(command_timeout_s)
        self.set_duration(duration_s)
        self.started = self.done = self.paused = False
        self.held = 0.0                      # realtime: the command the ticks apply
        self.last_valid_wall = self.wall_start = clock()
        n = max(1, min(int(self.k_end) if math.isfinite(self.k_end) else MAX_TICKS, MAX_TICKS))
        self.tick_wall = np.full(n + 1, np.nan) if not lockstep else np.zeros(0)
        self.missed, self.missed_said_wall = 0, -math.inf

    def describe(self, joint_names: list[str]) -> str:
        """The start-up line: the parameter set, its units and input, the pacing, the period, the chain."""
        m = self.sim.model
        w_r = f"{m.w_r_rad_s:.2f} rad/s" if m.params.m == 2 else "n/a"
        return (f"plant {m.params.name} ({m.params.units}), input {self.gate.input}, "
                f"{'lockstep' if self.lockstep else 'realtime'}, T = {self.sim.T:g} s, {m.params.m} inertias "
                f"{joint_names}, w_r = {w_r}")

    def set_duration(self, duration_s: float) -> None:
        """The run ends at sample round(duration_s / T) (a duration already passed: at the next step)."""
        self.k_end: float = math.inf if duration_s <= 0 else int(round(duration_s / self.sim.T))

    def start(self) -> None:
        """The run starts now (the node publishes State 0): the watchdog and the wall clock from here."""
        self.started = True
        self.last_valid_wall = self.wall_start = self.clock()

    def fault(self) -> None:
        """An escaped exception in the process: hold zero (the safe state) and end."""
        self.held, self.done = 0.0, True

    # --- commands ------------------------------------------------------------
    def command(self, mode: int, value: float, state_index: int) -> tuple[Verdict | None, bool, Lines]:
        """A Command: (the gate's verdict, None before a lockstep start; whether the plant stepped;
        lines to say). Lockstep steps on a valid answer to sample k; realtime holds it for the ticks."""
        if self.lockstep and not self.started:
            return None, False, []
        k = self.sim.k
        v = self.gate.check(mode, value, state_index, (k, k) if self.lockstep else None)
        if not self.lockstep:
            if v.advance:
                self.held = v.value
                if v.accepted:
                    self.last_valid_wall = self.clock()
            return v, False, []
        if not v.advance or self.done:
            return v, False, []
        self.last_valid_wall = self.clock()
        lines: Lines = [("info", f"resumed at sample {self.sim.k}")] if self.paused else []
        self.paused = False
        self.sim.step(v.value)
        return v, True, lines

    def watch(self) -> tuple[bool, Lines]:
        """Lockstep, from a timer once started: (republish State k now, lines). No valid answer within
        command_timeout_s: paused (said once), State k again every timeout."""
        now = self.clock()
        if not self.started or now - self.last_valid_wall <= self.command_timeout_s:
            return False, []
        t = self.command_timeout_s
        lines: Lines = [] if self.paused else [("warning", (
            f"paused at sample {self.sim.k} (t = {self.sim.t_s:.6g} s): no command answering it within {t:g} s; "
            f"republishing it every {t:g} s and waiting"))]
        self.paused, self.last_valid_wall = True, now
        return True, lines

    # --- realtime --------------------------------------------------------------
    def tick(self) -> Lines:
        """Realtime, once started: one period. Records the tick time, steps with the held command (0
        after command_timeout_s without a valid one)."""
        lines: Lines = []
        k, T, now = self.sim.k, self.sim.T, self.clock()
        if k < self.tick_wall.size:
            self.tick_wall[k] = now
            if k and now - self.tick_wall[k - 1] >= 1.5 * T:
                self.missed += int(round((now - self.tick_wall[k - 1]) / T)) - 1
                if self.missed > 0.01 * k and now - self.missed_said_wall >= MISSED_WARN_EVERY_S:
                    lines.append(("warning", f"missed {self.missed} of {k + self.missed} periods so far "
                                             f"({100.0 * self.missed / (k + self.missed):.1f} %, more than 1 %): this "
                                             f"host does not keep the {T:g} s period (load, scheduling)"))
                    self.missed_said_wall = now
        if now - self.last_valid_wall > self.command_timeout_s and self.held != 0.0:
            lines.append(("error", f"no valid command for {self.command_timeout_s:g} s: holding 0 (safe state)"))
            self.held = 0.0
        self.sim.step(self.held)
        return lines

    def tick_stats(self) -> TickStats | None:
        """The realtime tick figures so far (None: fewer than two ticks)."""
        per = np.diff(self.tick_wall[np.isfinite(self.tick_wall)])
        if not per.size:
            return None
        jit = np.abs(per - self.sim.T) * 1e6
        wall = self.clock() - self.wall_start
        return TickStats(int(jit.size), self.sim.T, float(np.percentile(jit, 50)), float(np.percentile(jit, 99)),
                         float(jit.max()), int(np.maximum(np.round(per / self.sim.T) - 1, 0).sum()),
                         self.sim.k / wall if wall > 0 else math.nan)

    # --- the end -------------------------------------------------------------------
    def at_end(self) -> RunStats | None:
        """After a step: the run's figures once ``duration_s`` is reached (done from then on), else None."""
        if self.sim.k < self.k_end:
            return None
        self.done = True
        wall, c = self.clock() - self.wall_start, self.gate.counters
        return RunStats(self.sim.k, self.sim.t_s, wall, self.sim.k / wall if wall > 0 else math.nan,
                        dataclasses.replace(c))


    def end_figures(self, end: RunStats, **extra: object) -> tuple[Lines, dict[str, object]]:
        """The end's lines to say and its figures as data (``stats_file``): the run's, and in realtime
        the tick figures with ``extra`` (how it ticked)."""
        lines: Lines = [("info", end.line())]
        figs: dict[str, object] = dict(dataclasses.asdict(end))
        tick = None if self.lockstep else self.tick_stats()
        if tick is not None:
            lines.append(("info", tick.line()))
            figs.update(dataclasses.asdict(tick), **extra)
        return lines, figs


@dataclasses.dataclass(frozen=True)
class RunStats:
    """A run's figures at its end: samples stepped, simulated time (s), wall time (s) from the start,
    steps per wall second, the gate's counters then (commands accepted, rejected, saturated, stale)."""

    samples: int
    t_s: float
    wall_s: float
    steps_per_s: float
    commands: GateCounters

    def line(self) -> str:
        c = self.commands
        return (f"duration reached: {self.samples} samples, t = {self.t_s:.6g} s in {self.wall_s:.3f} s wall "
                f"(steps_per_s={self.steps_per_s:.1f}); rejected {c.rejected}, saturated {c.saturated}, "
                f"stale {c.stale}")


__all__ = ["MAX_TICKS", "MISSED_WARN_EVERY_S", "PlantRunner", "RunStats", "TickStats"]
