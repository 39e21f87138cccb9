"""Broadband cross-check: periodic multisine with an H1 estimate and coherence.

A Schroeder-phased multisine of period N samples excites log-spaced DFT bins
k (w_k = 2 pi k / (N dt)). After settling, the input u (the command actually
applied) and output y are cut into one-period segments (boxcar window, no
overlap: each segment is exactly periodic, so there is no leakage) and

    H1(w) = S_uy(w) / S_uu(w),   coherence = |S_uy|^2 / (S_uu S_yy)

from ``scipy.signal.csd`` / ``welch`` / ``coherence``. Only the excited bins
are reported. In periodic steady state the coherence is 1; transients,
noise or nonlinearity lower it, which is what the cross-check looks at.
"""
from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, Any

import numpy as np

from torsion.fr.errors import EstimateError, PlanError

if TYPE_CHECKING:
    from torsion.fr.loop import StabilizingLoop
    from torsion.model import ChainModel


@dataclasses.dataclass(frozen=True)
class Multisine:
    signal: np.ndarray        # one period, N samples
    bins: np.ndarray          # excited DFT bins
    dt_s: float

    @property
    def w_rad_s(self) -> np.ndarray:
        return 2 * np.pi * self.bins / (self.signal.size * self.dt_s)

    @property
    def period_samples(self) -> int:
        return int(self.signal.size)


def multisine(dt_s: float, period_samples: int, w_min_rad_s: float, w_max_rad_s: float, lines: int,
              peak: float, bin_multiple: int = 1) -> Multisine:
    """Schroeder multisine on ~``lines`` log-spaced bins in [w_min, w_max], scaled to ``peak``.

    ``bin_multiple`` > 1 keeps only bins that are multiples of it (so that a
    stepped sine can hit the same frequencies with short whole-period windows).
    """
    if not (dt_s > 0 and period_samples >= 8 and lines >= 1 and peak > 0):
        raise PlanError(f"multisine needs dt_s > 0, period_samples >= 8, lines >= 1, peak > 0; got "
                        f"{dt_s!r}, {period_samples!r}, {lines!r}, {peak!r}")
    if w_min_rad_s >= w_max_rad_s:
        raise PlanError(f"multisine needs w_min_rad_s < w_max_rad_s, got {w_min_rad_s:g} >= {w_max_rad_s:g}")
    if w_max_rad_s >= math.pi / dt_s:
        raise PlanError(f"multisine w_max_rad_s = {w_max_rad_s:g} is at or above Nyquist {math.pi / dt_s:g} rad/s")
    res = 2 * math.pi / (period_samples * dt_s)
    q = max(1, int(bin_multiple))
    kmin = max(1, int(math.ceil(w_min_rad_s / (res * q))))
    kmax = int(math.floor(w_max_rad_s / (res * q)))
    if kmax < kmin:
        raise PlanError(f"no DFT bin of a {period_samples}-sample period lies in "
                        f"[{w_min_rad_s:g}, {w_max_rad_s:g}] rad/s")
    bins = q * np.unique(np.round(np.logspace(math.log10(kmin), math.log10(kmax), lines)).astype(int))
    n = np.arange(period_samples)
    K = bins.size
    phases = -np.pi * np.arange(K) * (np.arange(K) + 1) / K
    x = np.sum(np.cos(2 * np.pi * np.outer(bins, n) / period_samples + phases[:, None]), axis=0)
    x *= peak / np.max(np.abs(x))
    return Multisine(signal=x, bins=bins, dt_s=float(dt_s))


def h1_estimate(u: np.ndarray, y: np.ndarray, ms: Multisine) -> dict[str, np.ndarray]:
    """H1 and coherence at the excited bins from whole-period segments of u and y."""
    import scipy.signal
    u, y = np.asarray(u, float), np.asarray(y, float)
    N = ms.period_samples
    if u.shape != y.shape or u.size < 2 * N or u.size % N:
        raise EstimateError(f"need equal-length signals holding >= 2 whole periods of {N} samples, got {u.size}")
    fs = 1.0 / ms.dt_s
    kw: dict[str, Any] = dict(fs=fs, window="boxcar", nperseg=N, noverlap=0, detrend="constant")
    _, Puy = scipy.signal.csd(u, y, **kw)
    _, Puu = scipy.signal.welch(u, **kw)
    with np.errstate(invalid="ignore", divide="ignore"):   # non-excited bins are 0/0
        _, Cuy = scipy.signal.coherence(u, y, **kw)
    H = Puy[ms.bins] / Puu[ms.bins]
    return {"w_rad_s": ms.w_rad_s, "response": H, "gain_db": 20 * np.log10(np.abs(H)),
            "phase_deg": np.degrees(np.angle(H)), "coherence": Cuy[ms.bins]}


def simulate_multisine(model: ChainModel, ms: Multisine, *, loop: StabilizingLoop | None = None,
                       settle_periods: int = 1, measure_periods: int = 4,
                       output: str = "position[0]") -> tuple[np.ndarray, np.ndarray]:
    """Drive the core model (:class:`torsion.sim.PlantSim`, lockstep ZOH, as the plant node) with the
    multisine through the weak loop; returns (u, y) over the measurement periods."""
    from torsion.fr.loop import StabilizingLoop
    from torsion.sim import PlantSim, signal_getter
    lp = loop or StabilizingLoop()
    sim = PlantSim(model, ms.dt_s)
    out_of = signal_getter(output)
    model.output_index(output)
    total = (settle_periods + measure_periods) * ms.period_samples
    u = np.empty(total)
    y = np.empty(total)
    sig = ms.signal
    for k in range(total):
        meas = sim.measurement()
        y[k] = out_of(meas)
        u[k] = lp.command(sig[k % sig.size], meas.position[0], meas.velocity[0])
        sim.step(u[k])
    s = settle_periods * ms.period_samples
    return u[s:], y[s:]


__all__ = ["Multisine", "multisine", "h1_estimate", "simulate_multisine"]
