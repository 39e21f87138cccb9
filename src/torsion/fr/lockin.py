"""Lock-in (single-bin DFT) estimate of one stepped-sine point.

Over a window of N samples holding exactly P periods (``N dt w = 2 pi P``)
the complex fundamental of a signal x is

    X = (2 / N) sum_n x[n] exp(-j w n dt)

and a constant offset or a harmonic k w (k integer) contributes exactly
nothing. The response is G = Y / U of the output fundamental over the input
fundamental, both taken over the same samples, so it does not matter how the
input was produced (an open-loop excitation, or a command that a stabilizing
loop shaped): for an LTI plant in periodic steady state Y = G U holds bin by
bin.

Quality figures, all from the same window:

* ``quality_db``: fundamental-to-residual ratio of the output, the residual
  being what is left after removing its mean and its fundamental (harmonics,
  transients, noise), 20 log10(rms fundamental / rms residual);
* ``thd``: total harmonic distortion of the output, harmonics 2..5 (those
  below Nyquist) over the fundamental;
* ``coherence``: the window is split in P one-period segments; each segment's
  input and output are fitted by least squares with offset + cos + sin
  (:func:`period_fits`: exact for a sinusoid whatever the segment length), and
  |sum Y_i U_i*|^2 / (sum |U_i|^2 sum |Y_i|^2) is 1 when the ratio is the same
  in every period and drops with transients, drift, noise or nonlinearity.

Non-uniform sampling (the rig's measured sample times): :func:`estimate_point_t`
fits sin/cos + offset + drift at the actual sample times by least squares.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from torsion.fr.errors import EstimateError

#: Ratio cap for noise-free data (a residual of exactly zero).
QUALITY_CAP_DB = 300.0


def _quality_db(Y: complex, resid: np.ndarray) -> float:
    """Fundamental-to-residual ratio of the output, dB (capped at +-QUALITY_CAP_DB)."""
    rms_fund = abs(Y) / math.sqrt(2.0)
    rms_res = float(np.sqrt(np.mean(resid ** 2)))
    if rms_res == 0.0:
        return QUALITY_CAP_DB
    if rms_fund == 0.0:
        return -QUALITY_CAP_DB
    return min(QUALITY_CAP_DB, 20.0 * math.log10(rms_fund / rms_res))


@dataclasses.dataclass(frozen=True)
class PointEstimate:
    """Frequency-response estimate of one point."""

    w_rad_s: float
    response: complex         # G = Y / U
    gain_db: float
    phase_deg: float          # principal value, (-180, 180]
    input_amplitude: float    # |U|, input fundamental amplitude
    output_amplitude: float   # |Y|
    quality_db: float
    coherence: float
    thd: float
    periods: int
    samples: int
    dt_median_s: float = math.nan   # stamp-based estimate: achieved sample times in the window
    dt_max_s: float = math.nan


def fundamental(x: np.ndarray, w_rad_s: float, dt_s: float, harmonic: int = 1) -> complex:
    """Complex amplitude (2/N) sum x[n] e^{-j h w n dt} over the given samples."""
    x = np.asarray(x, float)
    n = np.arange(x.size)
    return complex(2.0 / x.size * np.dot(x, np.exp(-1j * harmonic * w_rad_s * dt_s * n)))


def period_fits(x: np.ndarray, ph: np.ndarray, segments: Sequence[slice | np.ndarray]) -> np.ndarray:
    """Complex amplitude of x on each segment, least squares with an offset of its own:

        x[n] ~ c_i + Re(X_i e^{j ph[n]}) = c_i + a cos ph[n] + b sin ph[n],   X_i = a - j b,   n in segment i

    exact for an offset plus a sinusoid on any subset of its samples, whatever the segment
    length. ``ph`` is the excitation phase at each sample (w n dt on a uniform grid, w t at
    measured times); a segment is a slice (possibly strided) or an index or mask array into x and
    ph. The one period fit: the coherence of both estimators (one segment per period) and the
    sweep's settled test (its last two periods, :class:`torsion.fr.windows.SampleWindow`)."""
    out = np.empty(len(segments), complex)
    for i, seg in enumerate(segments):
        p = ph[seg]
        M = np.column_stack([np.ones(p.size), np.cos(p), np.sin(p)])
        coef, *_ = np.linalg.lstsq(M, x[seg], rcond=None)
        out[i] = complex(coef[1], -coef[2])   # x ~ Re(X e^{j w t}) = Xr cos - Xi sin
    return out


def coherence(Us: np.ndarray, Ys: np.ndarray) -> float:
    """|sum Y_i U_i*|^2 / (sum |U_i|^2 sum |Y_i|^2) of per-period amplitudes (1 when the ratio is the
    same in every period)."""
    den = float(np.sum(np.abs(Us) ** 2) * np.sum(np.abs(Ys) ** 2))
    return float(abs(np.sum(Ys * np.conj(Us))) ** 2 / den) if den > 0 else 0.0


def estimate_point(u: np.ndarray, y: np.ndarray, w_rad_s: float, dt_s: float, periods: int) -> PointEstimate:
    """Lock-in estimate of G = Y/U from input u and output y over P whole periods.

    Raises:
        EstimateError: on mismatched lengths, non-finite samples, too few
            samples, or an input with no fundamental.
    """
    u = np.asarray(u, float)
    y = np.asarray(y, float)
    if u.shape != y.shape or u.ndim != 1:
        raise EstimateError(f"input and output must be 1-D of equal length, got {u.shape} and {y.shape}")
    if u.size < 3:
        raise EstimateError(f"need at least 3 samples, got {u.size}")
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(y))):
        raise EstimateError("non-finite samples in the measurement window")
    if not (w_rad_s > 0 and periods >= 1):
        raise EstimateError(f"need w_rad_s > 0 and periods >= 1, got {w_rad_s!r}, {periods!r}")
    # Lock-in on de-meaned signals (the mean is orthogonal anyway; de-meaning
    # keeps a large position offset from costing floating-point digits).
    uc, yc = u - u.mean(), y - y.mean()
    U = fundamental(uc, w_rad_s, dt_s)
    Y = fundamental(yc, w_rad_s, dt_s)
    if abs(U) == 0 or not math.isfinite(abs(U)):
        raise EstimateError(f"input has no fundamental at {w_rad_s:g} rad/s (|U| = {abs(U)!r})")
    G = Y / U
    n = np.arange(y.size)
    fit = np.real(Y * np.exp(1j * w_rad_s * dt_s * n))
    resid = yc - fit
    quality = _quality_db(Y, resid)
    nyq = math.pi / dt_s
    harm = [abs(fundamental(yc, w_rad_s, dt_s, h)) for h in range(2, 6) if h * w_rad_s < nyq]
    thd = float(np.sqrt(np.sum(np.square(harm))) / abs(Y)) if harm and abs(Y) > 0 else 0.0
    if periods >= 2:
        edges = np.round(np.linspace(0, y.size, periods + 1)).astype(int)
        segs = [slice(edges[i], edges[i + 1]) for i in range(periods)]
        ph = w_rad_s * dt_s * n
        coh = coherence(period_fits(uc, ph, segs), period_fits(yc, ph, segs))
    else:
        coh = float("nan")
    return PointEstimate(
        w_rad_s=float(w_rad_s), response=complex(G), gain_db=20.0 * math.log10(abs(G)) if abs(G) > 0 else -math.inf,
        phase_deg=math.degrees(math.atan2(G.imag, G.real)), input_amplitude=abs(U), output_amplitude=abs(Y),
        quality_db=quality, coherence=min(1.0, coh) if math.isfinite(coh) else coh, thd=thd,
        periods=int(periods), samples=int(y.size))


def _ls_phasor(M: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares coefficients of x on the columns of M, and the residual."""
    coef, *_ = np.linalg.lstsq(M, x, rcond=None)
    return coef, x - M @ coef


def estimate_point_t(t_s: np.ndarray, u: np.ndarray, y: np.ndarray, w_rad_s: float, periods: int, *,
                     drift: bool = True, harmonics: int = 5) -> PointEstimate:
    """Stamp-based estimate of G = Y/U at w from samples taken at arbitrary times ``t_s``.

    For non-uniform sampling (the rig: the sample time is measured and jitters) the
    single-bin DFT is no longer orthogonal to an offset or to harmonics, so each signal
    x is fitted by least squares (numpy lstsq) at its actual sample times:

        x(t) ~ a cos(w t) + b sin(w t) + c0 + c1 (t - mean t)     (c1 only with ``drift``)

    plus cos/sin of the harmonics 2..``harmonics`` below pi / median dt (fitted
    jointly: on a non-uniform grid they are not orthogonal to the fundamental), and
    its phasor is X = a - j b (x ~ Re(X e^{j w t}), the lock-in's convention). On a
    uniform grid over whole periods, with no drift in the data, this equals the
    lock-in estimate of :func:`estimate_point` to rounding. Quality figures from the
    same window:

    * ``quality_db``: 20 log10(rms fundamental / rms of what the offset, drift and
      fundamental leave: harmonics, transients, noise);
    * ``thd``: sqrt(sum |Y_h|^2) / |Y_1| of the fitted harmonics;
    * ``coherence``: the window split in ``periods`` equal time segments, each fitted
      with [1, cos, sin] at its sample times, |sum Y_i U_i*|^2 / (sum |U_i|^2 sum |Y_i|^2).

    Raises:
        EstimateError: mismatched lengths, non-finite values, times not strictly
            increasing, fewer than 6 samples, or an input with no fundamental.
    """
    t = np.asarray(t_s, float)
    u = np.asarray(u, float)
    y = np.asarray(y, float)
    if not (t.shape == u.shape == y.shape and u.ndim == 1):
        raise EstimateError(f"times, input and output must be 1-D of equal length, got {t.shape}, {u.shape}, {y.shape}")
    if u.size < 6:
        raise EstimateError(f"need at least 6 samples, got {u.size}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(u)) and np.all(np.isfinite(y))):
        raise EstimateError("non-finite samples or times in the measurement window")
    dts = np.diff(t)
    if np.any(dts <= 0):
        raise EstimateError("sample times must be strictly increasing")
    if not (w_rad_s > 0 and periods >= 1):
        raise EstimateError(f"need w_rad_s > 0 and periods >= 1, got {w_rad_s!r}, {periods!r}")
    tc = t - t[0]
    ph = w_rad_s * tc
    dt_med = float(np.median(dts))
    base = [np.cos(ph), np.sin(ph), np.ones_like(tc)] + ([tc - tc.mean()] if drift else [])
    # harmonics below the achieved Nyquist frequency are fitted jointly (on a non-uniform grid
    # they are not orthogonal to the fundamental), as far as the samples allow
    hs = [h for h in range(2, harmonics + 1) if h * w_rad_s < math.pi / dt_med]
    while hs and u.size < 2 * (len(base) + 2 * len(hs)):
        hs.pop()
    M = np.column_stack(base + [f(h * ph) for h in hs for f in (np.cos, np.sin)])
    cu, _ = _ls_phasor(M, u - u.mean())
    cy, _ = _ls_phasor(M, y - y.mean())
    U, Y = complex(cu[0], -cu[1]), complex(cy[0], -cy[1])
    if abs(U) == 0 or not math.isfinite(abs(U)):
        raise EstimateError(f"input has no fundamental at {w_rad_s:g} rad/s (|U| = {abs(U)!r})")
    G = Y / U
    nb = len(base)
    resid = (y - y.mean()) - M[:, :nb] @ cy[:nb]     # what offset, drift and fundamental leave
    quality = _quality_db(Y, resid)
    harm = cy[nb:]
    thd = float(np.sqrt(np.sum(harm ** 2)) / abs(Y)) if harm.size and abs(Y) > 0 else 0.0
    coh = float("nan")
    if periods >= 2:
        span = t[-1] - t[0] + dt_med
        seg = np.minimum(np.floor(tc / span * periods + 1e-9).astype(int), periods - 1)
        segs = [m for m in (seg == i for i in range(periods)) if m.sum() >= 4]
        if len(segs) >= 2:
            coh = coherence(period_fits(u, ph, segs), period_fits(y, ph, segs))
    return PointEstimate(
        w_rad_s=float(w_rad_s), response=complex(G), gain_db=20.0 * math.log10(abs(G)) if abs(G) > 0 else -math.inf,
        phase_deg=math.degrees(math.atan2(G.imag, G.real)), input_amplitude=abs(U), output_amplitude=abs(Y),
        quality_db=quality, coherence=min(1.0, coh) if math.isfinite(coh) else coh, thd=thd,
        periods=int(periods), samples=int(y.size), dt_median_s=dt_med, dt_max_s=float(dts.max()))


def unwrap_deg(phases_deg: np.ndarray, start_branch_deg: float | None = None) -> np.ndarray:
    """Unwrap a phase sequence (deg) along the sweep.

    The first value is put on the branch nearest ``start_branch_deg`` when
    given (e.g. the model's phase), else on (-180, 180] with a value within
    1 deg of +-180 put at -180 side (a double integrator reads -180).
    """
    p: np.ndarray = np.asarray(phases_deg, float).copy()
    if p.size == 0:
        return p
    if start_branch_deg is not None:
        p[0] = start_branch_deg + ((p[0] - start_branch_deg + 180.0) % 360.0 - 180.0)
    elif p[0] > 179.0:
        p[0] -= 360.0
    for i in range(1, p.size):
        p[i] = p[i - 1] + ((p[i] - p[i - 1] + 180.0) % 360.0 - 180.0)
    return p


def wrap_deg(d: np.ndarray | float) -> np.ndarray | float:
    """Wrap a phase difference to [-180, 180)."""
    return (np.asarray(d, float) + 180.0) % 360.0 - 180.0


__all__ = ["PointEstimate", "estimate_point", "estimate_point_t", "fundamental", "period_fits", "coherence",
           "unwrap_deg", "wrap_deg", "QUALITY_CAP_DB"]
