"""What a stepped-sine sweep reports: each point, its progress, the whole result.

:class:`PointResult` (one measured point, phase unwrapped along the sweep),
:class:`Progress` (what the sweep is doing, its planned total and ETA, for the
analyzer's ``sweep_progress`` topic and log) and :class:`SweepResult` (every
point sorted by frequency, the located resonance and anti-resonance, status).
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from torsion.fr.lockin import PointEstimate
from torsion.fr.plan import PointSpec
from torsion.fr.refine import Extremum


@dataclasses.dataclass(frozen=True)
class PointResult:
    spec: PointSpec
    estimate: PointEstimate
    phase_deg: float          # unwrapped along the sweep
    refined: bool             # measured by the refinement, not the base grid
    faults: tuple[str, ...] = ()   # what disturbed the plant while the point ran (SweepMachine.note): () = clean
    remeasured: int = 0            # times the point was started again after a fault (its estimate: the last run)

    @property
    def w_rad_s(self) -> float:
        return self.spec.w_rad_s

    @property
    def gain_db(self) -> float:
        return self.estimate.gain_db

    def as_dict(self) -> dict[str, Any]:
        e = self.estimate
        return {"point_index": self.spec.index, "w_rad_s": self.spec.w_rad_s, "gain_db": e.gain_db,
                "phase_deg": self.phase_deg, "amplitude": self.spec.amplitude, "periods": e.periods,
                "settle_s": self.spec.settle_s, "quality_db": e.quality_db, "coherence": e.coherence,
                "thd": e.thd, "refined": self.refined, "faults": list(self.faults),
                "remeasured": self.remeasured}


@dataclasses.dataclass(frozen=True)
class Progress:
    """One progress report. ``point_count`` is the planned total: the base grid plus the refinement
    points planned (each bracket's golden-section steps to ``refine_tol``; it moves only when a
    search ends sooner or needs more than planned). Times: simulated (the sweep's own clock) and
    wall-clock (the ETA extrapolates the wall seconds per simulated second so far; NaN until a rate
    is measured). ``heartbeat``: sent because ``progress_every_s`` of wall time passed within a point."""

    point_index: int
    point_count: int
    w_rad_s: float
    phase: str                # settling, measuring, refining, done, aborted
    eta_s: float              # simulated s left
    elapsed_s: float          # simulated s so far
    eta_wall_s: float = math.nan
    elapsed_wall_s: float = 0.0
    heartbeat: bool = False


@dataclasses.dataclass
class SweepResult:
    status: str               # "complete" or "aborted"
    reason: str
    failed_point_index: int
    points: list[PointResult]         # sorted by frequency, phase unwrapped in that order
    peak: Extremum | None
    dip: Extremum | None
    elapsed_s: float

    @property
    def w_r_rad_s(self) -> float:
        return self.peak.w_rad_s if self.peak else math.nan

    @property
    def w_ar_rad_s(self) -> float:
        return self.dip.w_rad_s if self.dip else math.nan

    @property
    def peak_to_dip_db(self) -> float:
        return self.peak.gain_db - self.dip.gain_db if (self.peak and self.dip) else math.nan

    def arrays(self) -> dict[str, np.ndarray]:
        return {"w_rad_s": np.array([p.w_rad_s for p in self.points]),
                "gain_db": np.array([p.gain_db for p in self.points]),
                "phase_deg": np.array([p.phase_deg for p in self.points]),
                "quality_db": np.array([p.estimate.quality_db for p in self.points]),
                "coherence": np.array([p.estimate.coherence for p in self.points]),
                "thd": np.array([p.estimate.thd for p in self.points])}

    def as_dict(self) -> dict[str, Any]:
        return {"status": self.status, "reason": self.reason, "failed_point_index": self.failed_point_index,
                "w_r_rad_s": self.w_r_rad_s, "w_ar_rad_s": self.w_ar_rad_s,
                "peak_db": self.peak.gain_db if self.peak else math.nan,
                "dip_db": self.dip.gain_db if self.dip else math.nan,
                "peak_to_dip_db": self.peak_to_dip_db, "elapsed_s": self.elapsed_s,
                "affected_points": [p.spec.index for p in self.points if p.faults],
                "points": [p.as_dict() for p in self.points]}


class Outcome:
    """What a sweep machine (stepped sine, chirp) holds of its end and its events: ``result`` (None
    while it runs), ``events`` (kind, event) for the node to take with :meth:`pop_events`."""

    result: SweepResult | None
    events: list[tuple[str, Any]]

    @property
    def finished(self) -> bool:
        return self.result is not None

    @property
    def aborted(self) -> bool:
        return self.result is not None and self.result.status == "aborted"

    def pop_events(self) -> list[tuple[str, Any]]:
        ev, self.events = self.events, []
        return ev


def progress_line(pr: Progress) -> str:
    """One progress line: point i of the planned total, phase, frequency, ETA and elapsed in wall-clock
    seconds, the simulated time beside them."""
    eta = f"ETA {pr.eta_wall_s:.0f} s" if math.isfinite(pr.eta_wall_s) else "ETA -- (rate not measured yet)"
    return (f"point {pr.point_index + 1}/{pr.point_count} {pr.phase}{' (still)' if pr.heartbeat else ''} "
            f"w = {pr.w_rad_s:.5g} rad/s: {eta}, elapsed {pr.elapsed_wall_s:.1f} s (wall clock); simulated "
            f"{pr.elapsed_s:.2f} s, {pr.eta_s:.2f} s to go")


def extrema_text(res: SweepResult, refine: bool, a: dict[str, Any] | None = None) -> str:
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


__all__ = ["Outcome", "PointResult", "Progress", "SweepResult", "extrema_text", "progress_line"]
