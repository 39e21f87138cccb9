"""The sweep's schedule: which point comes next, and what the measured points add up to.

The base grid (:meth:`SweepPlan.points`) in order, each point's amplitude
scheduled from the last two gains when ``output_target`` is set. After it,
with ``refine``, each candidate extremum of the base grid's gain
(:func:`refine.candidates`) is narrowed by golden-section search
(:func:`refine.golden_search`), one probe point at a time. Each measured point
is unwrapped against its neighbour as it comes (the previous base point, or
for a probe the measured point nearest in frequency); the result lists every
point sorted by frequency, its phase unwrapped in that order from the first
point's branch.

The planned total of points (for progress) is the base grid plus, per
extremum, the golden-section steps its bracket needs to narrow to
``refine_tol`` (:func:`refine.golden_steps`; before the base grid is done, two
extrema on the grid's widest bracket).

A new kind of schedule (another refinement, a second pass at other
amplitudes) is another ``next_point``: the machine only asks for the next
:class:`PointSpec` and hands back each point's estimate (:meth:`record`).
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from torsion.fr.lockin import PointEstimate, unwrap_deg
from torsion.fr.plan import PointSpec, SweepPlan
from torsion.fr.refine import Extremum, candidates, golden_search, golden_steps
from torsion.fr.results import PointResult, SweepResult


class Schedule:
    """The points of one sweep, in the order they are measured; see the module docstring."""

    def __init__(self, plan: SweepPlan) -> None:
        self.plan = plan
        self._queue: list[PointSpec] = plan.points()
        self.base_count = len(self._queue)
        self.results: list[PointResult] = []
        self._refiners: list[list[Any]] = []     # [kind, generator, planned steps, steps done], pending
        self._refiner: list[Any] | None = None   # the one running
        self._refine_started = False
        self._refine_done_points = 0              # probes of finished searches
        self._extrema: dict[str, Extremum] = {}
        self.refine_points = 0                    # probes started
        self._last_phase: float | None = None
        grid = np.sort(plan.grid())
        widest = max((grid[i + 1] / grid[i - 1] for i in range(1, grid.size - 1)), default=1.0)
        self._planned_per_extremum = golden_steps(widest, plan.refine_tol) if grid.size >= 3 else 0

    # --- what comes next ------------------------------------------------------
    @property
    def queued(self) -> list[PointSpec]:
        """Base-grid points not yet started."""
        return self._queue

    def next_point(self) -> PointSpec | None:
        """The next point to measure, or None when the sweep is complete."""
        if self._queue:
            spec = self._queue.pop(0)
            if self.plan.output_target > 0 and self.results:
                # output per unit excitation of the last point, extrapolated geometrically
                # from the last two (a -40 dB/dec plant keeps falling between points)
                g = [r.estimate.output_amplitude / r.spec.amplitude for r in self.results[-2:]]
                kp = g[-1] if len(g) < 2 or g[0] <= 0 else min(max(g[-1] ** 2 / g[0], g[-1] / 10), 10 * g[-1])
                amp = self.plan.output_target / kp if kp > 0 else self.plan.amplitude_max
                amp = min(max(amp, self.plan.amplitude_min), self.plan.amplitude_max)
                spec = self.plan.point(spec.index, spec.w_target_rad_s, amplitude=amp)
            return spec
        if not self.plan.refine:
            return None
        if not self._refine_started:
            self._refine_started = True
            self._setup_refiners()
        while True:
            if self._refiner is None:
                if not self._refiners:
                    return None
                self._refiner = self._refiners.pop(0)
                msg = None
            else:
                last = self.results[-1]
                msg = (last.w_rad_s, last.gain_db)
            kind, gen = self._refiner[0], self._refiner[1]
            try:
                w_next = next(gen) if msg is None else gen.send(msg)
            except StopIteration as stop:
                self._extrema[kind] = stop.value
                self._refine_done_points += self._refiner[3]
                self._refiner = None
                continue
            self._refiner[3] += 1
            self.refine_points += 1
            return self.plan.point(self.base_count + self.refine_points - 1, w_next,
                                   snap_tol=self.plan.refine_tol / 8)

    def _setup_refiners(self) -> None:
        base = sorted((r for r in self.results if not r.refined), key=lambda r: r.w_rad_s)
        w = np.array([r.w_rad_s for r in base])
        g = np.array([r.gain_db for r in base])
        for kind, i in sorted(candidates(w, g, self.plan.refine_min_prominence_db).items()):
            gen = golden_search(kind, (w[i - 1], g[i - 1]), (w[i], g[i]), (w[i + 1], g[i + 1]), self.plan.refine_tol)
            self._refiners.append([kind, gen, golden_steps(w[i + 1] / w[i - 1], self.plan.refine_tol), 0])

    # --- what was measured ------------------------------------------------------
    def record(self, spec: PointSpec, est: PointEstimate, faults: tuple[str, ...] = (),
               remeasured: int = 0) -> PointResult:
        """One measured point, its phase unwrapped against its neighbour; ``faults``: what disturbed it,
        ``remeasured``: how often it was started again for them."""
        refined = spec.index >= self.base_count
        ref: float | None
        if refined:
            near = min(self.results, key=lambda r: abs(math.log(r.w_rad_s / spec.w_rad_s)))
            ref = near.phase_deg
        else:
            ref = self._last_phase
        ph = float(unwrap_deg(np.array([est.phase_deg]), start_branch_deg=ref)[0]) if ref is not None \
            else float(unwrap_deg(np.array([est.phase_deg]))[0])
        if not refined:
            self._last_phase = ph
        res = PointResult(spec=spec, estimate=est, phase_deg=ph, refined=refined, faults=faults,
                          remeasured=remeasured)
        self.results.append(res)
        return res

    def result(self, status: str, reason: str, failed_point_index: int, elapsed_s: float) -> SweepResult:
        """Every point sorted by frequency, phase unwrapped in that order, and the located extrema."""
        pts = sorted(self.results, key=lambda r: r.w_rad_s)
        if pts:
            ph = unwrap_deg(np.array([r.estimate.phase_deg for r in pts]), start_branch_deg=pts[0].phase_deg)
            pts = [dataclasses.replace(r, phase_deg=float(v)) for r, v in zip(pts, ph)]
        return SweepResult(status=status, reason=reason, failed_point_index=failed_point_index, points=pts,
                           peak=self._extrema.get("peak"), dip=self._extrema.get("dip"), elapsed_s=elapsed_s)

    # --- progress ------------------------------------------------------------------
    def planned_refine_points(self) -> int:
        """Refinement probes planned in all (done, running and to come)."""
        if not self.plan.refine:
            return 0
        if not self._refine_started:
            return 2 * self._planned_per_extremum
        run = max(self._refiner[2], self._refiner[3]) if self._refiner else 0
        return int(self._refine_done_points + run + sum(r[2] for r in self._refiners))

    def planned_count(self) -> int:
        """The planned total of points (see the module docstring)."""
        return self.base_count + self.planned_refine_points()


__all__ = ["Schedule"]
