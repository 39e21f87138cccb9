"""The sample-driven stepped-sine sweep state machine (what the analyzer node wires).

Per sample k, in this order:

    r = sweep.excitation(k)                 # injected value at sample k (0 when finished)
    ... the caller forms the command (open loop: StabilizingLoop.command(r, ...))
    sweep.feed(k, input_value, output_value[, command])

``input_value``/``output_value`` are the pair whose fundamental ratio is the
response: open loop (plant_input) the command actually applied and the plant
output, closed loop (reference) the reference and the output, controller
output injection the command sent to the plant and minus the controller's own
output (giving the loop gain L = -C/U). Everything else (the schedule, the
measurement windows, the guards, refinement of resonance and anti-resonance,
progress and ETA) lives here; ``events`` collects what the node publishes.

Guards (checked in ``feed``): non-finite values, |output| > output_limit,
|command| > command_limit, and divergence (an excitation period whose output
peak exceeds ``divergence_growth`` times the point's first period peak). A
trip aborts the sweep: ``excitation`` returns 0 from then on,
``result.status == "aborted"`` and ``result.reason`` says which point, which
frequency and why.

Timebase ``stamps`` (``plan.timebase``, for a plant sampled at the rate it
achieves, e.g. the rig): call ``excitation(k, t_s)`` and ``feed(..., t_s=)``
with the sample's time stamp (s, any origin, strictly increasing); indices must
increase but may skip. The excitation is A sin(w (t - t_point_start)); a point
settles for ``settle_s`` seconds and is measured over the next P periods in
seconds (the samples whose stamps fall in [settle, settle + P 2 pi / w)); the
point closes at the first sample past the window (that sample starts the next
point) and is estimated by :func:`torsion.fr.lockin.estimate_point_t`. The
divergence guard works per period of time (its reference is the first period in
which the output moved). Adaptive settling (``settle_tol``)
is not applied. Plausibility instead of an exact period: a point whose window's
median sample time is outside a factor ``dt_factor`` of the nominal ``dt_s``, or
whose frequency is at or above pi / median dt, aborts the sweep.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from torsion.fr.errors import SweepStateError
from torsion.fr.lockin import PointEstimate, estimate_point, estimate_point_t, unwrap_deg
from torsion.fr.plan import PointSpec, SweepPlan
from torsion.fr.refine import Extremum, candidates, golden_search

#: Refinement points assumed per extremum for the ETA before it starts.
_REFINE_ETA_POINTS = 12


@dataclasses.dataclass(frozen=True)
class PointResult:
    spec: PointSpec
    estimate: PointEstimate
    phase_deg: float          # unwrapped along the sweep
    refined: bool             # measured by the refinement, not the base grid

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
                "thd": e.thd, "refined": self.refined}


@dataclasses.dataclass(frozen=True)
class Progress:
    point_index: int
    point_count: int
    w_rad_s: float
    phase: str                # settling, measuring, refining, done, aborted
    eta_s: float
    elapsed_s: float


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
                "points": [p.as_dict() for p in self.points]}


class SweepMachine:
    """Stepped-sine sweep driven one sample at a time; see the module docstring."""

    def __init__(self, plan: SweepPlan, *, output_name: str = "position[0]",
                 input_name: str = "command") -> None:
        self.plan = plan
        self.output_name, self.input_name = output_name, input_name
        self._queue: list[PointSpec] = plan.points()
        self.base_count = len(self._queue)
        self.results: list[PointResult] = []
        self.events: list[tuple[str, Any]] = []
        self.result: SweepResult | None = None
        self._cur: PointSpec | None = None
        self._k_start = 0
        self._next_k: int | None = None
        self._fed_k: int | None = None
        self._u = self._y = np.empty(0)
        self._k0: int | None = None
        self._phase = "settling"
        self._refiners: list[tuple[str, Any]] = []
        self._refiner = None        # (kind, generator) being run
        self._refine_started = False
        self._extrema: dict[str, Extremum] = {}
        self._refine_points = 0
        self._last_phase: float | None = None
        self._y0 = 0.0
        self._period_samples = 1
        self._period_peak = 0.0
        self._first_peak: float | None = None
        self.stamps = plan.timebase == "stamps"
        self._t_now = self._t0 = self._t_start = self._t_end = None
        self._tl: list[float] = []
        self._ul: list[float] = []
        self._yl: list[float] = []
        self._period_i = 0
        self._point_fed = False
        self.value = 0.0      # excitation at the last sample, its rate (/s) and acceleration (/s^2)
        self.rate = 0.0
        self.accel = 0.0

    # ------------------------------------------------------------------
    @property
    def finished(self) -> bool:
        return self.result is not None

    @property
    def aborted(self) -> bool:
        return self.result is not None and self.result.status == "aborted"

    @property
    def current(self) -> PointSpec | None:
        return self._cur

    @property
    def measuring(self) -> bool:
        return self._cur is not None and self._phase == "measuring"

    @property
    def next_sample(self) -> int | None:
        """The sample index excitation() expects next (None before the first)."""
        return self._next_k

    def point_count(self) -> int:
        return self.base_count + self._refine_points

    def elapsed_s(self, k: int | None = None) -> float:
        if self._k0 is None:
            return 0.0
        if self.stamps:
            return self._t_now - self._t0 + self.plan.dt_s
        k = self._next_k - 1 if k is None else k
        return (k - self._k0 + 1) * self.plan.dt_s

    def eta_s(self, k: int) -> float:
        if self._cur is None:
            return 0.0
        rest = self._cur.total_samples - (k - self._k_start)
        if self.stamps:
            rest = self._cur.total_samples - (self._t_now - self._t_start) / self.plan.dt_s
        rest += sum(p.total_samples for p in self._queue)
        if self.plan.refine:
            left = 2 * _REFINE_ETA_POINTS - (self._refine_points if self._refine_started else 0)
            rest += max(0, left) * (self._cur.settle_samples + self._cur.measure_samples)
        return rest * self.plan.dt_s

    # ------------------------------------------------------------------
    def excitation(self, k: int, t_s: float | None = None) -> float:
        """Injected value at sample k (call once per sample, k consecutive; stamps: t_s its time, s)."""
        if self.stamps:
            return self._excitation_t(k, t_s)
        if self._next_k is not None and k != self._next_k:
            raise SweepStateError(f"sample {k} given, expected {self._next_k} (samples must be consecutive)")
        if self._fed_k is not None and self._fed_k != k - 1 and not self.finished:
            raise SweepStateError(f"sample {k - 1} was never fed")
        self._next_k = k + 1
        if self._k0 is None:
            self._k0 = k
        if self.finished:
            self.value = self.rate = self.accel = 0.0
            return 0.0
        if self._cur is None:
            self._start_next(k)
            if self.finished:
                self.value = self.rate = self.accel = 0.0
                return 0.0
        p = self._cur
        j = k - self._k_start
        if j == p.settle_samples:
            self._phase = "measuring"
            self._progress(k)
        ph = p.w_rad_s * j * p.dt_s
        self.value = p.amplitude * math.sin(ph)
        self.rate = p.amplitude * p.w_rad_s * math.cos(ph)
        self.accel = -p.w_rad_s * p.w_rad_s * self.value
        return self.value

    def _excitation_t(self, k: int, t: float | None) -> float:
        if t is None or not math.isfinite(t):
            raise SweepStateError(f"timebase 'stamps' needs the time stamp of sample {k}, got {t!r}")
        if self._next_k is not None and k < self._next_k:
            raise SweepStateError(f"sample {k} given after sample {self._next_k - 1} (indices must increase)")
        if self._t_now is not None and not self.finished and t <= self._t_now:
            self._next_k = k + 1
            self.abort(f"sample {k} stamp {t:.9f} s is not after the previous one ({self._t_now:.9f} s)", k)
            return 0.0
        self._next_k = k + 1
        self._t_now = t
        if self._k0 is None:
            self._k0, self._t0 = k, t
        if self.finished:
            self.value = self.rate = self.accel = 0.0
            return 0.0
        p = self._cur
        if p is not None and self._phase == "measuring" and t - self._t_start >= self._t_end:
            self._finish_point_t(k)
            p = None
            if self.finished:
                self.value = self.rate = self.accel = 0.0
                return 0.0
        if p is None:
            self._start_next(k)
            if self.finished:
                self.value = self.rate = self.accel = 0.0
                return 0.0
        p = self._cur
        tau = t - self._t_start
        if self._phase == "settling" and tau >= p.settle_s:
            self._phase = "measuring"
            self._progress(k)
        ph = p.w_rad_s * tau
        self.value = p.amplitude * math.sin(ph)
        self.rate = p.amplitude * p.w_rad_s * math.cos(ph)
        self.accel = -p.w_rad_s * p.w_rad_s * self.value
        return self.value

    def _feed_t(self, k: int, input_value: float, output_value: float) -> None:
        """Stamps: divergence per period of time, and the measurement window."""
        p = self._cur
        tau = self._t_now - self._t_start
        if not self._point_fed:
            self._point_fed, self._y0 = True, output_value
        per = int(tau * p.w_rad_s / (2 * math.pi))
        if per != self._period_i:
            if self._first_peak is None:
                # the reference is the first period in which the output moved at all (a quantized
                # rig position may not change a count while the drive comes up)
                self._first_peak = self._period_peak if self._period_peak > 0 else None
            elif self._period_peak > self.plan.divergence_growth * self._first_peak:
                return self.abort(f"diverging: output peak {self._period_peak:.6g} grew more than "
                                  f"{self.plan.divergence_growth:g} x its first period's {self._first_peak:.6g}", k)
            self._period_i, self._period_peak = per, 0.0
        self._period_peak = max(self._period_peak, abs(output_value - self._y0))
        if self._phase == "measuring":
            self._tl.append(tau)
            self._ul.append(input_value)
            self._yl.append(output_value)

    def _finish_point_t(self, k: int) -> None:
        p = self._cur
        t = np.array(self._tl)
        if t.size < 6:
            return self.abort(f"only {t.size} samples in the {p.periods}-period window", k)
        dt_med = float(np.median(np.diff(t)))
        f = self.plan.dt_factor
        if not (self.plan.dt_s / f <= dt_med <= self.plan.dt_s * f):
            return self.abort(f"median sample time {dt_med:.6g} s in the window is not within a factor {f:g} of "
                              f"the nominal {self.plan.dt_s:g} s", k)
        if p.w_rad_s >= math.pi / dt_med:
            return self.abort(f"w = {p.w_rad_s:.6g} rad/s is at or above the achieved Nyquist frequency "
                              f"pi / median dt = {math.pi / dt_med:.6g} rad/s", k)
        est = estimate_point_t(t, np.array(self._ul), np.array(self._yl), p.w_rad_s, p.periods)
        self._record(p, est)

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
        p = self._cur
        j = k - self._k_start
        if not (math.isfinite(input_value) and math.isfinite(output_value)
                and (command is None or math.isfinite(command))):
            return self.abort(f"non-finite signal at sample {k} (input {input_value!r}, output {output_value!r}, "
                              f"command {command!r})", k)
        lim = self.plan.output_limit
        if lim > 0 and abs(output_value) > lim:
            return self.abort(f"output |{self.output_name}| = {abs(output_value):.6g} exceeds output_limit {lim:g}", k)
        clim = self.plan.command_limit
        cmd = command if command is not None else (input_value if self.plan.injection == "plant_input" else None)
        if clim > 0 and cmd is not None and abs(cmd) > clim:
            return self.abort(f"command |u| = {abs(cmd):.6g} exceeds command_limit {clim:g}", k)
        if self.stamps:
            return self._feed_t(k, input_value, output_value)
        # Divergence: peak of |y - y(point start)| per excitation period.
        if j == 0:
            self._y0 = output_value
        dev = abs(output_value - self._y0)
        self._period_peak = max(self._period_peak, dev)
        if (j + 1) % self._period_samples == 0:
            if self._first_peak is None:
                self._first_peak = max(self._period_peak, 1e-300)
            elif self._period_peak > self.plan.divergence_growth * self._first_peak:
                return self.abort(f"diverging: output peak {self._period_peak:.6g} grew more than "
                                  f"{self.plan.divergence_growth:g} x its first period's {self._first_peak:.6g}", k)
            self._period_peak = 0.0
        if j < p.settle_samples:
            if self._su.size:
                self._su[j % self._su.size] = input_value
                self._sy[j % self._sy.size] = output_value
                if j == p.settle_samples - 1:
                    self._check_settled(j)
        else:
            i = j - p.settle_samples
            self._u[i] = input_value
            self._y[i] = output_value
            if i == p.measure_samples - 1:
                self._finish_point(k)

    def abort(self, why: str, k: int | None = None) -> None:
        """Stop the sweep now (guards call this; a node may too, e.g. on a plant fault)."""
        if self.finished:
            return
        p = self._cur
        where = f"point {p.index} (w = {p.w_rad_s:.6g} rad/s)" if p else "between points"
        self.result = self._build_result("aborted", f"{where}: {why}", p.index if p else 0)
        self._cur = None
        self.value = self.rate = self.accel = 0.0
        self._progress(k if k is not None else (self._next_k or 1) - 1, phase="aborted")
        self.events.append(("done", self.result))

    def pop_events(self) -> list[tuple[str, Any]]:
        ev, self.events = self.events, []
        return ev

    # ------------------------------------------------------------------
    def _start_point(self, spec: PointSpec, k: int) -> None:
        self._cur, self._k_start, self._phase = spec, k, "settling"
        self._u = np.empty(spec.measure_samples)
        self._y = np.empty(spec.measure_samples)
        self._period_samples = max(1, int(round(2 * math.pi / (spec.w_rad_s * spec.dt_s))))
        self._period_peak, self._first_peak = 0.0, None
        # Ring buffer of the last two periods of settling, for the settled check.
        two = 2 * self._period_samples
        use = self.plan.settle_tol > 0 and spec.settle_samples >= two
        self._su = np.empty(two if use else 0)
        self._sy = np.empty(two if use else 0)
        if self.stamps:
            self._t_start = self._t_now
            self._t_end = spec.settle_s + spec.periods * 2 * math.pi / spec.w_rad_s
            self._tl, self._ul, self._yl = [], [], []
            self._period_i, self._point_fed = 0, False
        if spec.settle_samples == 0:
            self._phase = "measuring"
        self._progress(k)

    def _start_next(self, k: int) -> None:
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
            return self._start_point(spec, k)
        if self.plan.refine and not self._refine_started:
            self._refine_started = True
            self._setup_refiners()
        while True:
            if self._refiner is None:
                if not self._refiners:
                    self.result = self._build_result("complete", "", 0)
                    self._progress(k, phase="done")
                    self.events.append(("done", self.result))
                    return
                kind, gen, w0 = self._refiners.pop(0)
                self._refiner = (kind, gen)
                try:
                    w_next = next(gen)
                except StopIteration as stop:
                    self._extrema[kind] = stop.value
                    self._refiner = None
                    continue
            else:
                kind, gen = self._refiner
                last = self.results[-1]
                try:
                    w_next = gen.send((last.w_rad_s, last.gain_db))
                except StopIteration as stop:
                    self._extrema[kind] = stop.value
                    self._refiner = None
                    continue
            self._refine_points += 1
            spec = self.plan.point(self.base_count + self._refine_points - 1, w_next,
                                   snap_tol=self.plan.refine_tol / 8)
            self._start_point(spec, k)
            return

    def _check_settled(self, j: int) -> None:
        """End of planned settling: extend by a period while the last two differ."""
        p = self._cur
        n = self._period_samples
        size = self._su.size
        order = (np.arange(j + 1 - size, j + 1)) % size
        u, y = self._su[order], self._sy[order]
        t = np.arange(size) * p.dt_s
        M = np.column_stack([np.ones(n), np.cos(p.w_rad_s * t[:n]), np.sin(p.w_rad_s * t[:n])])
        g = []
        for seg in (slice(0, n), slice(n, 2 * n)):
            M = np.column_stack([np.ones(n), np.cos(p.w_rad_s * t[seg]), np.sin(p.w_rad_s * t[seg])])
            cu = np.linalg.lstsq(M, u[seg], rcond=None)[0]
            cy = np.linalg.lstsq(M, y[seg], rcond=None)[0]
            U, Y = complex(cu[1], -cu[2]), complex(cy[1], -cy[2])
            g.append(Y / U if U != 0 else complex("nan"))
        change = abs(g[1] - g[0]) / abs(g[1]) if abs(g[1]) > 0 else math.inf
        if not (change <= self.plan.settle_tol) and (p.settle_samples + n) * p.dt_s <= self.plan.max_settle_s:
            self._cur = dataclasses.replace(p, settle_samples=p.settle_samples + n)

    def _setup_refiners(self) -> None:
        base = sorted((r for r in self.results if not r.refined), key=lambda r: r.w_rad_s)
        w = np.array([r.w_rad_s for r in base])
        g = np.array([r.gain_db for r in base])
        for kind, i in sorted(candidates(w, g, self.plan.refine_min_prominence_db).items()):
            gen = golden_search(kind, (w[i - 1], g[i - 1]), (w[i], g[i]), (w[i + 1], g[i + 1]), self.plan.refine_tol)
            self._refiners.append((kind, gen, w[i]))

    def _finish_point(self, k: int) -> None:
        p = self._cur
        self._record(p, estimate_point(self._u, self._y, p.w_rad_s, p.dt_s, p.periods))

    def _record(self, p: PointSpec, est: PointEstimate) -> None:
        refined = p.index >= self.base_count
        if refined:
            # Unwrap against the measured point nearest in frequency.
            near = min(self.results, key=lambda r: abs(math.log(r.w_rad_s / p.w_rad_s)))
            ref = near.phase_deg
        else:
            ref = self._last_phase
        ph = float(unwrap_deg(np.array([est.phase_deg]), start_branch_deg=ref)[0]) if ref is not None \
            else float(unwrap_deg(np.array([est.phase_deg]))[0])
        if not refined:
            self._last_phase = ph
        res = PointResult(spec=p, estimate=est, phase_deg=ph, refined=refined)
        self.results.append(res)
        self.events.append(("point", res))
        self._cur = None

    def _progress(self, k: int, phase: str | None = None) -> None:
        p = self._cur
        if phase is None:
            phase = "refining" if (p is not None and p.index >= self.base_count and self._phase == "settling") \
                else self._phase
        self.events.append(("progress", Progress(
            point_index=p.index if p else (self.results[-1].spec.index if self.results else 0),
            point_count=self.point_count(), w_rad_s=p.w_rad_s if p else math.nan, phase=phase,
            eta_s=self.eta_s(k) if p else 0.0, elapsed_s=self.elapsed_s(k) if self._k0 is not None else 0.0)))

    def _build_result(self, status: str, reason: str, failed: int) -> SweepResult:
        pts = sorted(self.results, key=lambda r: r.w_rad_s)
        if pts:
            ph = unwrap_deg(np.array([r.estimate.phase_deg for r in pts]),
                            start_branch_deg=pts[0].phase_deg)
            pts = [dataclasses.replace(r, phase_deg=float(v)) for r, v in zip(pts, ph)]
        return SweepResult(status=status, reason=reason, failed_point_index=failed, points=pts,
                           peak=self._extrema.get("peak"), dip=self._extrema.get("dip"),
                           elapsed_s=self.elapsed_s())


__all__ = ["PointResult", "Progress", "SweepResult", "SweepMachine"]
