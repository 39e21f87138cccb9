"""The fast survey: a continuous logarithmic chirp (swept sine), H1 estimate with coherence.

One period of N samples (T = N dt) sweeps the instantaneous frequency
exponentially from w1 to w2,

    w(t) = w1 (w2 / w1)^(t / T),    x[n] = A sin(phi_n),    phi_n = sum_{k < n} w(k dt) dt,

(the classic exponential sweep: equal time per octave, so the excitation's
energy per log band is even), with the frequency profile scaled by a factor
within 1/K of 1 so that phi_N is a whole number K of turns: repeated back to
back, the chirp is an N-periodic signal, continuous in value, that restarts at
w1 after each sweep. After ``settle_periods`` sweeps the loop is in periodic
steady state and every later sweep is one whole period of a periodic input
and output: exactly the segments of the broadband H1 estimate
(:func:`torsion.fr.broadband.h1_estimate`, scipy's csd / welch / coherence,
boxcar, no leakage), evaluated on every DFT bin of the period inside
[w1, w2] (spacing 2 pi / T):

    H1(w_k) = S_uy(w_k) / S_uu(w_k),   coherence(w_k) = |S_uy|^2 / (S_uu S_yy)   over the measured sweeps.

In periodic steady state the bins are the exact sampled frequency response,
whatever the sweep rate (no quasi-static approximation); the coherence drops
where transients, noise or nonlinearity are not periodic, and where the
output is tiny (at w_ar) against them. The period must resolve the narrowest
feature: about 3 bins across the resonance's half-power width 2 zeta w_r.
"""
from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from torsion.fr.broadband import Multisine, h1_estimate
from torsion.fr.errors import EstimateError, PlanError, SweepStateError
from torsion.fr.results import Outcome

if TYPE_CHECKING:
    from torsion.fr.plan import PointSpec
    from torsion.fr.results import PointResult, SweepResult

#: Excitation header.frame_id of a chirp run starts with this (the offline recompute reads the rest).
CHIRP_MARK = "excitation=chirp"


@dataclasses.dataclass(frozen=True)
class Chirp(Multisine):
    """One period of the periodic log chirp: a periodic broadband excitation (``signal``, the
    excited DFT ``bins``, ``dt_s``: what :func:`torsion.fr.broadband.h1_estimate` and
    ``simulate_multisine`` take) with its instantaneous frequency (rad/s) and phase at each sample."""

    w_inst: np.ndarray
    phi: np.ndarray
    amplitude: float

    def derivatives(self, n: int) -> tuple[float, float, float]:
        """Value, rate (/s) and acceleration (/s^2) of the excitation at sample n of the period."""
        a, w, ph = self.amplitude, float(self.w_inst[n]), float(self.phi[n])
        dw = w * math.log(self.w_inst[-1] / self.w_inst[0]) / (self.period_samples * self.dt_s)
        return a * math.sin(ph), a * w * math.cos(ph), a * (dw * math.cos(ph) - w * w * math.sin(ph))


def log_chirp(dt_s: float, w_min_rad_s: float, w_max_rad_s: float, period_s: float, amplitude: float) -> Chirp:
    """One period of the periodic log chirp (see the module docstring) as a periodic broadband
    excitation: its samples, the DFT bins it excites in [w_min, w_max], dt."""
    if not (dt_s > 0 and amplitude > 0 and period_s > 0):
        raise PlanError(f"chirp needs dt_s, amplitude and period_s > 0, got {dt_s!r}, {amplitude!r}, {period_s!r}")
    if not 0 < w_min_rad_s < w_max_rad_s:
        raise PlanError(f"chirp needs 0 < w_min_rad_s < w_max_rad_s, got {w_min_rad_s!r}, {w_max_rad_s!r}")
    if w_max_rad_s >= math.pi / dt_s:
        raise PlanError(f"chirp w_max_rad_s = {w_max_rad_s:g} is at or above Nyquist {math.pi / dt_s:g} rad/s")
    n = int(round(period_s / dt_s))
    res = 2 * math.pi / (n * dt_s)
    if w_min_rad_s < 2 * res:
        raise PlanError(f"chirp period {period_s:g} s is too short for w_min_rad_s = {w_min_rad_s:g}: the bins are "
                        f"{res:.3g} rad/s apart (need period_s >= {4 * math.pi / w_min_rad_s:.3g} s)")
    t = np.arange(n) * dt_s
    w = w_min_rad_s * (w_max_rad_s / w_min_rad_s) ** (t / (n * dt_s))
    turns = np.sum(w) * dt_s / (2 * math.pi)
    w *= round(turns) / turns                     # a whole number of turns per period
    phi = np.concatenate([[0.0], np.cumsum(w[:-1]) * dt_s])
    k = np.arange(int(math.ceil(w_min_rad_s / res)), int(math.floor(w_max_rad_s / res)) + 1)
    return Chirp(signal=amplitude * np.sin(phi), bins=k, dt_s=float(dt_s), w_inst=w, phi=phi,
                 amplitude=float(amplitude))


def period_for(w_min_rad_s: float, features_width_rad_s: float, bins_across: float = 3.0) -> float:
    """A chirp period whose bins resolve a feature of half-power width ``features_width_rad_s``
    (about ``bins_across`` bins across it) and the lowest frequency (>= 4 bins below w_min)."""
    return max(2 * math.pi * bins_across / features_width_rad_s, 8 * math.pi / w_min_rad_s)


@dataclasses.dataclass(frozen=True)
class ChirpPlan:
    """A chirp survey: ``measure_periods`` sweeps from w_min to w_max estimated after
    ``settle_periods`` sweeps; the period resolves ``resolution_rad_s`` (the bins' spacing, so the
    period is 2 pi / resolution). Units as :class:`torsion.fr.plan.SweepPlan`; the guards likewise
    (0 = off). Only the ``samples`` timebase: the DFT needs evenly spaced samples (the rig's
    stamped samples take the stepped sine)."""

    dt_s: float
    w_min_rad_s: float = 20.0
    w_max_rad_s: float = 1000.0
    amplitude: float = 0.05
    resolution_rad_s: float = 2.0
    settle_periods: int = 1
    measure_periods: int = 2
    injection: str = "plant_input"
    output_limit: float = 0.0
    command_limit: float = 0.0
    timebase: str = "samples"

    def __post_init__(self) -> None:
        from torsion.checks import number
        from torsion.fr.plan import INJECTIONS
        for name, sign in (("dt_s", "positive"), ("w_min_rad_s", "positive"), ("w_max_rad_s", "positive"),
                           ("amplitude", "positive"), ("resolution_rad_s", "positive"), ("output_limit", "nonneg"),
                           ("command_limit", "nonneg")):
            object.__setattr__(self, name, number(getattr(self, name), name, kind="chirp plan field", error=PlanError,
                                                  **{sign: True}))
        if self.timebase != "samples":
            raise PlanError(f"chirp: timebase {self.timebase!r}: the chirp's DFT needs evenly spaced samples "
                            f"(timebase samples); sweep a stamped plant (the rig) with the stepped sine")
        if self.injection not in INJECTIONS:
            raise PlanError(f"chirp: injection must be one of {sorted(INJECTIONS)}, got {self.injection!r}")
        for name in ("settle_periods", "measure_periods"):
            v = getattr(self, name)
            least = 1 if name == "settle_periods" else 2
            if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < least:
                raise PlanError(f"chirp: {name} must be an integer >= {1 if name == 'settle_periods' else 2} "
                                f"(coherence needs two measured sweeps), got {v!r}")
        self.chirp()      # validates the band, the period and the amplitude

    @property
    def period_s(self) -> float:
        return 2 * math.pi / self.resolution_rad_s

    def chirp(self) -> Chirp:
        return log_chirp(self.dt_s, self.w_min_rad_s, self.w_max_rad_s, self.period_s, self.amplitude)

    def grid(self) -> np.ndarray:
        """The frequencies estimated: the DFT bins of the period in the band, rad/s."""
        return self.chirp().w_rad_s

    def duration_s(self) -> float:
        return (self.settle_periods + self.measure_periods) * self.chirp().period_samples * self.dt_s

    def frame_id(self) -> str:
        """What the Excitation messages carry so that an offline recompute rebuilds the same chirp."""
        return (f"{CHIRP_MARK} w_min_rad_s={self.w_min_rad_s!r} w_max_rad_s={self.w_max_rad_s!r} "
                f"resolution_rad_s={self.resolution_rad_s!r} amplitude={self.amplitude!r} "
                f"settle_periods={self.settle_periods} measure_periods={self.measure_periods}")

    @staticmethod
    def from_frame_id(text: str, dt_s: float, injection: str = "plant_input") -> ChirpPlan:
        if not text.startswith(CHIRP_MARK):
            raise EstimateError(f"not a chirp run: Excitation frame_id {text!r}")
        kv = dict(item.split("=", 1) for item in text[len(CHIRP_MARK):].split())
        try:
            return ChirpPlan(dt_s=dt_s, w_min_rad_s=float(kv["w_min_rad_s"]), w_max_rad_s=float(kv["w_max_rad_s"]),
                             resolution_rad_s=float(kv["resolution_rad_s"]), amplitude=float(kv["amplitude"]),
                             settle_periods=int(kv["settle_periods"]), measure_periods=int(kv["measure_periods"]),
                             injection=injection)
        except (KeyError, ValueError) as err:
            raise EstimateError(f"chirp run: Excitation frame_id {text!r} lacks {err}") from None


def chirp_result(h: dict[str, np.ndarray], chirp: Chirp, plan: ChirpPlan, elapsed_s: float, status: str = "complete",
                 reason: str = "") -> SweepResult:
    """A :class:`torsion.fr.SweepResult` of the chirp's bins (one point per bin, phase unwrapped
    along the bins; quality_db is the signal-to-noise ratio the coherence implies,
    10 log10(coh / (1 - coh)); THD is not measured: NaN), the resonance and anti-resonance located
    on the bins (torsion.fr.refine.locate)."""
    from torsion.fr import PointResult, PointSpec, SweepResult
    from torsion.fr.lockin import PointEstimate, unwrap_deg
    from torsion.fr.refine import locate
    n = chirp.period_samples
    w, H, coh = h["w_rad_s"], h["response"], h["coherence"]
    ph = unwrap_deg(np.degrees(np.angle(H)))
    pts = []
    for j in range(w.size):
        c = float(coh[j])
        q = 10 * math.log10(c / (1 - c)) if 0 < c < 1 else (300.0 if c >= 1 else -300.0)
        spec = PointSpec(index=j, w_rad_s=float(w[j]), w_target_rad_s=float(w[j]), amplitude=plan.amplitude,
                         settle_samples=plan.settle_periods * n, measure_samples=plan.measure_periods * n,
                         periods=plan.measure_periods, dt_s=plan.dt_s)
        est = PointEstimate(w_rad_s=float(w[j]), response=complex(H[j]), gain_db=float(h["gain_db"][j]),
                            phase_deg=float(np.degrees(np.angle(H[j]))), input_amplitude=math.nan,
                            output_amplitude=math.nan, quality_db=min(q, 300.0), coherence=c, thd=math.nan,
                            periods=plan.measure_periods, samples=plan.measure_periods * n)
        pts.append(PointResult(spec, est, float(ph[j]), False))
    ext = locate(w, h["gain_db"], 3.0) if w.size >= 3 else {}
    return SweepResult(status, reason, 0 if status == "complete" else -1, pts, ext.get("peak"), ext.get("dip"),
                       elapsed_s)


class ChirpMachine(Outcome):
    """The chirp survey driven one sample at a time, with the analyzer's interface of
    :class:`torsion.fr.SweepMachine`: ``excitation(k)``, ``feed(k, input, output, command=)``,
    ``current`` / ``measuring`` (the sweep number as the point, the instantaneous frequency),
    ``value`` / ``rate`` / ``accel``, ``events`` / ``pop_events`` (progress at each sweep, done),
    ``result`` (a SweepResult of the bins)."""

    def __init__(self, plan: ChirpPlan, *, output_name: str = "position[0]", input_name: str | None = None,
                 clock: Callable[[], float] = time.monotonic, progress_every_s: float = 10.0, **_ignored: Any) -> None:
        from torsion.sim.injection import injection
        self.plan, self.output_name = plan, output_name
        self.input_name = input_name or injection(plan.injection).input_name
        self.chirp = plan.chirp()
        self.n = self.chirp.period_samples
        self.total = (plan.settle_periods + plan.measure_periods) * self.n
        m = plan.measure_periods * self.n
        self.u, self.y = np.empty(m), np.empty(m)
        self.events: list[tuple[str, Any]] = []
        self.result: SweepResult | None = None
        self._faults: list[str] = []
        self._k0: int | None = None
        self._fed = 0
        self._spec: PointSpec | None = None
        self.value = self.rate = self.accel = 0.0
        self._clock = clock
        self._wall0: float | None = None

    # --- what the node asks ----------------------------------------------------
    @property
    def next_sample(self) -> int | None:
        return None if self._k0 is None else self._k0 + self._fed

    @property
    def base_count(self) -> int:
        return int(self.chirp.bins.size)

    @property
    def sweep_index(self) -> int:
        return self._fed // self.n

    @property
    def measuring(self) -> bool:
        return not self.finished and self.sweep_index >= self.plan.settle_periods

    @property
    def current(self) -> PointSpec | None:
        return None if self.finished else self._spec

    @property
    def results(self) -> list[PointResult]:
        """The bins measured so far: all at the end (every bin is estimated from the whole record)."""
        return list(self.result.points) if self.result is not None else []

    def elapsed_s(self) -> float:
        """Simulated time since the chirp started, s."""
        return self._fed * self.plan.dt_s

    def heartbeat(self, k: int | None = None) -> bool:
        return False          # a sweep is a few seconds: each one reports when it starts

    # --- per sample --------------------------------------------------------------
    def excitation(self, k: int, t_s: float | None = None) -> float:
        if self.finished:
            self.value = self.rate = self.accel = 0.0
            return 0.0
        if self._k0 is None:
            self._k0 = int(k)
            self._wall0 = self._clock()
        if k != self.next_sample:
            raise SweepStateError(f"chirp: excitation asked for sample {k}, expected {self.next_sample}")
        i = self._fed % self.n
        self.value, self.rate, self.accel = self.chirp.derivatives(i)
        from torsion.fr.plan import PointSpec
        p = self.plan
        self._spec = PointSpec(index=self.sweep_index, w_rad_s=float(self.chirp.w_inst[i]),
                               w_target_rad_s=float(self.chirp.w_inst[i]), amplitude=p.amplitude,
                               settle_samples=p.settle_periods * self.n, measure_samples=p.measure_periods * self.n,
                               periods=p.measure_periods, dt_s=p.dt_s)
        if i == 0:
            self._progress("measuring" if self.measuring else "settling")
        return self.value

    def feed(self, k: int, input_value: float, output_value: float, command: float | None = None,
             t_s: float | None = None) -> None:
        if self.finished:
            return
        if k != self.next_sample:
            raise SweepStateError(f"chirp: fed sample {k}, expected {self.next_sample}")
        p = self.plan
        cmd = input_value if command is None else command
        why = ""
        if not (math.isfinite(input_value) and math.isfinite(output_value) and math.isfinite(cmd)):
            why = f"non-finite sample (input {input_value!r}, output {output_value!r})"
        elif p.output_limit and abs(output_value) > p.output_limit:
            why = f"|{self.output_name}| = {abs(output_value):.5g} exceeds output_limit {p.output_limit:g}"
        elif p.command_limit and abs(cmd) > p.command_limit:
            why = f"command |u| = {abs(cmd):.5g} exceeds command_limit {p.command_limit:g}"
        if why:
            self.abort(why, k)
            return
        j = self._fed - p.settle_periods * self.n
        if j >= 0:
            self.u[j], self.y[j] = input_value, output_value
        self._fed += 1
        if self._fed == self.total:
            h = h1_estimate(self.u, self.y, self.chirp)
            self.result = chirp_result(h, self.chirp, p, self.total * p.dt_s)
            if self._faults:        # every bin is estimated from the whole record: a fault marks them all
                self.result.points = [dataclasses.replace(q, faults=tuple(self._faults)) for q in self.result.points]
            self._progress("done")
            self.events.append(("done", self.result))

    def note(self, why: str) -> None:
        """A fault outside the machine's view while the chirp runs (as SweepMachine.note): every bin is
        marked with it."""
        if not self.finished and why not in self._faults:
            self._faults.append(why)

    def hold(self, on: bool) -> None:
        """The plant still faulted (as SweepMachine.hold): the chirp is not restarted; the bins are
        marked (note)."""

    def abort(self, why: str, k: int | None = None) -> None:
        if self.finished:
            return
        from torsion.fr import SweepResult
        w = float(self.chirp.w_inst[self._fed % self.n])
        reason = f"sweep {self.sweep_index} of the chirp (w = {w:.5g} rad/s): {why}"
        self.result = SweepResult("aborted", reason, self.sweep_index, [], None, None, self._fed * self.plan.dt_s)
        self._progress("aborted")
        self.events.append(("done", self.result))

    def _progress(self, phase: str) -> None:
        from torsion.fr import Progress
        left, done = (self.total - self._fed) * self.plan.dt_s, self._fed * self.plan.dt_s
        wall = self._clock() - self._wall0 if self._wall0 is not None else 0.0
        eta_wall = left * wall / done if done > 0 and wall > 0 else math.nan     # wall s per simulated s so far
        w = float(self.chirp.w_inst[self._fed % self.n]) if self._fed < self.total else self.plan.w_max_rad_s
        self.events.append(("progress", Progress(point_index=self.sweep_index, point_count=self.plan.settle_periods
                                                 + self.plan.measure_periods, w_rad_s=w, phase=phase,
                                                 eta_s=left, elapsed_s=done, eta_wall_s=eta_wall,
                                                 elapsed_wall_s=wall)))


__all__ = ["log_chirp", "period_for", "Chirp", "ChirpPlan", "ChirpMachine", "chirp_result", "CHIRP_MARK"]
