"""Sweep plans: which frequencies, at what amplitude, how long to settle and measure.

A plan is validated when it is built; every error names the field and value.
Frequencies are rad/s; times are s; the amplitude is in the unit of the
injection point (torque units, V, duty, or rad for a reference).

Each point is measured over an *integer* number of excitation periods that is
also an integer number of samples: the plan snaps the frequency to
``w = 2 pi P / (N dt)`` choosing P (periods) and N (samples) so that the snap is
as small as possible (the snapped w is the one reported). Over such a window a
constant offset and the harmonics are exactly orthogonal to the fundamental.
"""
from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Callable, Mapping
from typing import Any, cast

import numpy as np

from torsion.checks import number
from torsion.fr.errors import PlanError
from torsion.sim.injection import INJECTIONS  # the injection points (docs/analyzer.md), by name

#: Sample timebases (see SweepPlan.timebase).
TIMEBASES = ("samples", "stamps")


@dataclasses.dataclass(frozen=True)
class PointSpec:
    """One scheduled frequency point."""

    index: int
    w_rad_s: float            # snapped excitation frequency
    w_target_rad_s: float     # frequency asked for
    amplitude: float
    settle_samples: int
    measure_samples: int
    periods: int              # integer number of periods in the measurement window
    dt_s: float

    @property
    def settle_s(self) -> float:
        return self.settle_samples * self.dt_s

    @property
    def total_samples(self) -> int:
        return self.settle_samples + self.measure_samples


@dataclasses.dataclass(frozen=True)
class SweepPlan:
    """A stepped-sine sweep plan; see the module docstring.

    Args:
        dt_s: loop (sample) period the sweep runs at.
        w_min_rad_s, w_max_rad_s: grid ends; ``w_max`` must stay below the
            loop's Nyquist frequency pi/dt_s.
        points_per_decade: log grid density (ignored when ``frequencies_rad_s`` is given).
        amplitude: excitation amplitude, or the fallback of ``amplitude_schedule``.
        amplitude_schedule: ((w_rad_s, amplitude), ...), interpolated log-log
            and held constant beyond its ends.
        settle_periods, settle_s: settling before integrating: the longer of the two.
        measure_periods: minimum number of whole periods integrated.
        injection: plant_input | reference | controller_output.
        refine: locate resonance and anti-resonance after the grid.
        refine_tol: relative bracket width at which refinement stops (1e-3 = 0.1 %).
        refine_min_prominence_db: an extremum is refined only if it stands out
            this much from the grid's straight-line (dB vs log w) trend.
        frequencies_rad_s: explicit frequency list instead of the log grid.
        output_limit, command_limit: guard thresholds (0 = off), in the output's
            and the command's unit.
        divergence_growth: abort when the output's peak in one excitation period
            of a point exceeds this multiple of its first period's peak.
        settle_tol: adaptive settling: after the planned settling the response
            G = Y/U of the last two periods is compared; while they differ by more
            than this (relative), settling goes on one period at a time, up to
            ``max_settle_s`` (0 = off).
        snap_tol: relative tolerance of the frequency snap of grid points
            (0 = the best of a few period counts; > 0 = the fewest periods that snap within it).
        timebase: "samples" (uniform: excitation phase w j dt, lock-in over whole
            periods of equally spaced samples) or "stamps" (the excitation is
            A sin(w t) with t the sample's stamp since the point start; settling
            and measuring windows in seconds; the estimate is a least-squares
            fit at the actual sample times, :func:`torsion.fr.lockin.estimate_point_t`;
            ``dt_s`` is then the nominal period, used for the schedule and the ETA).
        dt_factor: stamps: a point is aborted when the median achieved sample
            time of its window is outside [dt_s / dt_factor, dt_s * dt_factor]
            or its frequency is at or above pi / median dt.
        output_target: amplitude scheduling from the previous point's gain so
            the output amplitude is about this (0 = off); clipped to
            [amplitude_min, amplitude_max].
    """

    dt_s: float
    w_min_rad_s: float = 20.0
    w_max_rad_s: float = 1000.0
    points_per_decade: float = 20.0
    amplitude: float = 0.01
    amplitude_schedule: tuple[tuple[float, float], ...] = ()
    settle_periods: float = 4.0
    settle_s: float = 0.5
    measure_periods: int = 4
    injection: str = "plant_input"
    refine: bool = True
    refine_tol: float = 1e-3
    refine_min_prominence_db: float = 3.0
    frequencies_rad_s: tuple[float, ...] = ()
    output_limit: float = 0.0
    command_limit: float = 0.0
    divergence_growth: float = 1e3
    output_target: float = 0.0
    amplitude_min: float = 0.0
    amplitude_max: float = math.inf
    settle_tol: float = 1e-3
    max_settle_s: float = 5.0
    snap_tol: float = 0.0
    timebase: str = "samples"
    dt_factor: float = 2.0

    def __post_init__(self) -> None:
        def num(name: str, *, pos: bool = False, nonneg: bool = False, allow_inf: bool = False) -> float:
            v = getattr(self, name)
            f = number(v, name, kind="plan field", error=PlanError, positive=pos, nonneg=nonneg, allow_inf=allow_inf)
            if isinstance(v, str):  # a float literal (YAML 1.1 reads 1e-3 as a string): keep the number
                object.__setattr__(self, name, f)
            return f

        def item(v: Any, name: str) -> float:
            return number(v, name, kind="plan field", error=PlanError, positive=True)

        dt = num("dt_s", pos=True)
        nyq = math.pi / dt
        num("settle_periods", nonneg=True)
        num("settle_s", nonneg=True)
        num("points_per_decade", pos=True)
        for name in ("output_limit", "command_limit", "output_target", "amplitude_min"):
            num(name, nonneg=True)
        num("amplitude_max", pos=True, allow_inf=True)
        if num("divergence_growth") <= 1:
            raise PlanError(f"plan field 'divergence_growth' must be > 1, got {self.divergence_growth!r}")
        if not isinstance(self.measure_periods, (int, np.integer)) or isinstance(self.measure_periods, bool) \
                or self.measure_periods < 1:
            raise PlanError(f"plan field 'measure_periods' must be an integer >= 1, got {self.measure_periods!r}")
        if self.injection not in INJECTIONS:
            raise PlanError(f"plan field 'injection' must be one of {sorted(INJECTIONS)}, got {self.injection!r}")
        if not (0 < num("refine_tol") < 0.5):
            raise PlanError(f"plan field 'refine_tol' must be in (0, 0.5), got {self.refine_tol!r}")
        num("refine_min_prominence_db", nonneg=True)
        num("settle_tol", nonneg=True)
        num("max_settle_s", nonneg=True)
        num("snap_tol", nonneg=True)
        if self.timebase not in TIMEBASES:
            raise PlanError(f"plan field 'timebase' must be one of {list(TIMEBASES)}, got {self.timebase!r}")
        if not num("dt_factor") > 1:
            raise PlanError(f"plan field 'dt_factor' must be > 1, got {self.dt_factor!r}")
        amp = num("amplitude")
        if not self.amplitude_schedule and amp == 0:
            raise PlanError("plan field 'amplitude' is zero: a zero excitation measures nothing")
        if amp < 0:
            raise PlanError(f"plan field 'amplitude' must be > 0, got {amp!r}")
        for i, pair in enumerate(self.amplitude_schedule):
            if len(pair) != 2:
                raise PlanError(f"amplitude_schedule[{i}] must be a (w_rad_s, amplitude) pair, got {pair!r}")
            item(pair[0], f"amplitude_schedule[{i}] w_rad_s")
            if number(pair[1], f"amplitude_schedule[{i}] amplitude", kind="plan field", error=PlanError,
                      nonneg=True) == 0:
                raise PlanError(f"plan field 'amplitude_schedule[{i}] amplitude' is zero: a zero excitation "
                                f"measures nothing")
        ws = [float(p[0]) for p in self.amplitude_schedule]
        if ws != sorted(ws) or len(set(ws)) != len(ws):
            raise PlanError("amplitude_schedule frequencies must be strictly increasing")
        if self.frequencies_rad_s:
            for i, w in enumerate(self.frequencies_rad_s):
                w = item(w, f"frequencies_rad_s[{i}]")
                if w >= nyq:
                    raise PlanError(f"frequencies_rad_s[{i}] = {w:g} rad/s is at or above the loop's Nyquist "
                                    f"frequency pi/dt = {nyq:g} rad/s (dt_s = {dt:g} s)")
        else:
            wmin, wmax = num("w_min_rad_s", pos=True), num("w_max_rad_s", pos=True)
            if wmin >= wmax:
                raise PlanError(f"plan needs w_min_rad_s < w_max_rad_s, got w_min_rad_s = {wmin:g} >= "
                                f"w_max_rad_s = {wmax:g}")
            if wmax >= nyq:
                raise PlanError(f"w_max_rad_s = {wmax:g} rad/s is at or above the loop's Nyquist frequency "
                                f"pi/dt = {nyq:g} rad/s (dt_s = {dt:g} s); lower w_max_rad_s or the loop period")
        if max(self.grid()) > 0.5 * nyq:
            warnings.warn(f"sweep reaches {max(self.grid()):g} rad/s, above half the Nyquist frequency "
                          f"({nyq:g} rad/s): few samples per period", stacklevel=3)

    # ------------------------------------------------------------------
    @property
    def nyquist_rad_s(self) -> float:
        return math.pi / self.dt_s

    def grid(self) -> np.ndarray:
        """Target frequencies of the base grid, rad/s, ascending as given."""
        if self.frequencies_rad_s:
            return np.asarray(self.frequencies_rad_s, float)
        return log_grid(self.w_min_rad_s, self.w_max_rad_s, self.points_per_decade)

    def amplitude_at(self, w_rad_s: float) -> float:
        if not self.amplitude_schedule:
            return float(self.amplitude)
        ws = np.log([p[0] for p in self.amplitude_schedule])
        amps = np.log([p[1] for p in self.amplitude_schedule])
        return float(np.exp(np.interp(math.log(w_rad_s), ws, amps)))

    def snap(self, w_rad_s: float, rel_tol: float | None = None) -> tuple[float, int, int]:
        """(snapped w, periods P, samples N) with N dt w = 2 pi P exactly.

        Without ``rel_tol`` the best of a few P >= measure_periods; with it, the
        smallest P whose snap is within rel_tol (else the best up to 16 x).
        """
        dt = self.dt_s
        best: tuple[float, float, int, int] | None = None
        p0 = int(self.measure_periods)
        stop = p0 + max(3, p0 // 2 + 1) if rel_tol is None else max(16 * p0 + 16, 400)
        for p in range(p0, stop):
            n = max(1, int(round(2 * math.pi * p / (w_rad_s * dt))))
            ws = 2 * math.pi * p / (n * dt)
            err = abs(ws - w_rad_s) / w_rad_s
            if best is None or err < best[0] - 1e-15:
                best = (err, ws, p, n)
            if rel_tol is not None and err <= rel_tol:
                break
        _, ws, p, n = cast("tuple[float, float, int, int]", best)  # the loop ran at least once
        if ws >= self.nyquist_rad_s:
            raise PlanError(f"frequency {w_rad_s:g} rad/s snaps to {ws:g} rad/s, at or above Nyquist "
                            f"{self.nyquist_rad_s:g} rad/s")
        return ws, p, n

    def point(self, index: int, w_rad_s: float, amplitude: float | None = None,
              snap_tol: float | None = None) -> PointSpec:
        """Schedule one point at (about) ``w_rad_s``."""
        if snap_tol is None and self.snap_tol > 0:
            snap_tol = self.snap_tol
        ws, p, n = self.snap(float(w_rad_s), snap_tol)
        settle = max(self.settle_periods * 2 * math.pi / ws, self.settle_s)
        amp = number(self.amplitude_at(ws) if amplitude is None else amplitude, f"amplitude at {ws:g} rad/s",
                     kind="point", error=PlanError, positive=True)
        return PointSpec(index=index, w_rad_s=ws, w_target_rad_s=float(w_rad_s), amplitude=amp,
                         settle_samples=int(math.ceil(settle / self.dt_s - 1e-9)), measure_samples=n,
                         periods=p, dt_s=self.dt_s)

    def points(self) -> list[PointSpec]:
        return [self.point(i, w) for i, w in enumerate(self.grid())]

    def duration_s(self) -> float:
        """Simulated time of the base grid (refinement adds to it)."""
        return sum(p.total_samples for p in self.points()) * self.dt_s


def plan_from_mapping(data: dict[str, Any], **overrides: Any) -> SweepPlan:
    """Build a plan from a mapping (YAML, node parameters); unknown keys are an error."""
    fields = {f.name for f in dataclasses.fields(SweepPlan)}
    merged = {**data, **overrides}
    unknown = sorted(set(merged) - fields)
    if unknown:
        raise PlanError(f"unknown plan field(s) {unknown}; known: {sorted(fields)}")
    if "amplitude_schedule" in merged:
        sched = merged["amplitude_schedule"]
        if sched and not isinstance(sched[0], (list, tuple)):
            if len(sched) % 2:
                raise PlanError("amplitude_schedule as a flat list needs pairs: w_rad_s, amplitude, ...")
            sched = list(zip(sched[0::2], sched[1::2]))
        merged["amplitude_schedule"] = tuple(tuple(map(float, p)) for p in sched)
    if "frequencies_rad_s" in merged:
        merged["frequencies_rad_s"] = tuple(float(w) for w in merged["frequencies_rad_s"])
    return SweepPlan(**merged)


#: the analyzer parameters (torsion.fr.keys.ANALYZER_KEYS) a stepped sweep's plan takes as they are
PLAN_KEYS = ("w_min_rad_s", "w_max_rad_s", "points_per_decade", "amplitude", "settle_periods", "settle_s", "settle_tol",
             "max_settle_s", "measure_periods", "refine", "refine_tol", "output_limit", "command_limit",
             "divergence_growth", "output_target", "injection", "timebase", "dt_factor")


def _plan_error(key: str, text: str) -> Exception:
    return PlanError(f"{key} {text}")


def stepped_plan(p: Mapping[str, Any], error: Callable[[str, str], Exception] = _plan_error) -> SweepPlan:
    """The stepped sweep's plan from the analyzer's parameters (every ANALYZER_KEYS key), as the analyzer
    node builds it; ``error(key, text)`` makes the error for a malformed ``frequencies_rad_s`` or
    ``amplitude_schedule`` (a bad plan field: PlanError naming it)."""
    try:
        freqs = tuple(float(w) for w in str(p["frequencies_rad_s"]).split(",") if w.strip())
    except ValueError as err:
        raise error("frequencies_rad_s", f"must be comma-separated numbers, got {p['frequencies_rad_s']!r}") from err
    try:
        pairs = tuple(tuple(float(v) for v in item.split(":")) for item in str(p["amplitude_schedule"]).split(",")
                      if item.strip())
    except ValueError as err:
        raise error("amplitude_schedule", f"must be w_rad_s:amplitude pairs, got {p['amplitude_schedule']!r} "
                    f"({err})") from err
    return plan_from_mapping({k: p[k] for k in PLAN_KEYS}, dt_s=p["control_period_s"], amplitude_schedule=pairs,
                             frequencies_rad_s=freqs, amplitude_max=p["amplitude_max"] or math.inf)


def log_grid(w_min_rad_s: float, w_max_rad_s: float, points_per_decade: float) -> np.ndarray:
    """Log-spaced grid from w_min to w_max (both included), rad/s."""
    n = max(2, int(round(math.log10(w_max_rad_s / w_min_rad_s) * points_per_decade)) + 1)
    return np.logspace(math.log10(w_min_rad_s), math.log10(w_max_rad_s), n)


__all__ = ["INJECTIONS", "PLAN_KEYS", "TIMEBASES", "PointSpec", "SweepPlan", "plan_from_mapping", "log_grid",
           "stepped_plan"]
