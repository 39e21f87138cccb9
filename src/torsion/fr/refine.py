"""Locating resonance and anti-resonance from measured points.

The base grid gives candidates: interior local extrema of the gain that stand
out from the grid's straight-line trend (dB against log w, which takes the
-40 dB/dec of the double integrator out). Each candidate is then bracketed by
its grid neighbours and narrowed by golden-section search in log w, one
measured point per step, until the bracket is narrower than the tolerance;
the reported frequency is the vertex of the parabola through the final
bracket (clipped to it), so it lies inside a bracket of relative width < tol.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Generator

import numpy as np
from numpy.typing import ArrayLike

_R = 0.3819660112501051  # 2 - golden ratio


@dataclasses.dataclass(frozen=True)
class Extremum:
    kind: str              # "peak" or "dip"
    w_rad_s: float
    gain_db: float
    bracket_rad_s: tuple[float, float]
    evaluations: int


def candidates(w_rad_s: np.ndarray, gain_db: np.ndarray, min_prominence_db: float) -> dict[str, int]:
    """Grid indices of the most prominent interior local maximum and minimum."""
    w = np.asarray(w_rad_s, float)
    g = np.asarray(gain_db, float)
    out: dict[str, int] = {}
    if w.size < 3:
        return out
    lw = np.log10(w)
    slope, icpt = np.polyfit(lw, g, 1)
    resid = g - (slope * lw + icpt)
    base = float(np.median(resid))
    best_pk, best_dp = None, None
    for i in range(1, w.size - 1):
        if g[i] > g[i - 1] and g[i] > g[i + 1]:
            prom = resid[i] - base
            if prom >= min_prominence_db and (best_pk is None or prom > best_pk[0]):
                best_pk = (prom, i)
        if g[i] < g[i - 1] and g[i] < g[i + 1]:
            prom = base - resid[i]
            if prom >= min_prominence_db and (best_dp is None or prom > best_dp[0]):
                best_dp = (prom, i)
    if best_pk:
        out["peak"] = best_pk[1]
    if best_dp:
        out["dip"] = best_dp[1]
    return out


def golden_search(kind: str, a: tuple[float, float], b: tuple[float, float], c: tuple[float, float],
                  tol: float) -> Generator[float, tuple[float, float], Extremum]:
    """Coroutine: yields the next frequency (rad/s) to measure, is sent back
    (w_measured_rad_s, gain_db), returns the :class:`Extremum`.

    ``a``, ``b``, ``c`` are (w_rad_s, gain_db) with a < b < c and b the best.
    """
    sign = -1.0 if kind == "peak" else 1.0     # minimize sign * gain
    (xa, fa), (xb, fb), (xc, fc) = [(math.log(w), sign * g) for w, g in (a, b, c)]
    tol_log = math.log1p(tol)
    n = 0
    while xc - xa > tol_log:
        if xc - xb > xb - xa:
            x = xb + _R * (xc - xb)
        else:
            x = xb - _R * (xb - xa)
        w_meas, g_meas = yield math.exp(x)
        n += 1
        x, fx = math.log(w_meas), sign * g_meas
        if not (xa < x < xc) or abs(x - xb) < 1e-12:
            break  # snapping pushed the probe out of the bracket: stop here
        if fx < fb:
            if x > xb:
                xa, fa = xb, fb
            else:
                xc, fc = xb, fb
            xb, fb = x, fx
        else:
            if x > xb:
                xc, fc = x, fx
            else:
                xa, fa = x, fx
    return vertex(kind, (math.exp(xa), sign * fa), (math.exp(xb), sign * fb), (math.exp(xc), sign * fc), n)


def golden_steps(bracket_ratio: float, tol: float) -> int:
    """Probes :func:`golden_search` plans for a bracket w_hi / w_lo = ``bracket_ratio``: each
    narrows the bracket by about the golden ratio 1 / (1 - R) until its log width is below
    log(1 + tol), ceil(ln(ln(ratio) / ln(1 + tol)) / ln(1 / (1 - R))) (exact to +-1 step: the first
    probes depend on where the middle point sits)."""
    width, tol_log = math.log(bracket_ratio), math.log1p(tol)
    if not width > tol_log:
        return 0
    return int(math.ceil(math.log(width / tol_log) / math.log(1.0 / (1.0 - _R))))


def vertex(kind: str, a: tuple[float, float], b: tuple[float, float], c: tuple[float, float],
           evaluations: int = 0) -> Extremum:
    """Extremum of the parabola (gain dB against log w) through a < b < c, clipped to [a, c]."""
    sign = -1.0 if kind == "peak" else 1.0
    (xa, fa), (xb, fb), (xc, fc) = [(math.log(w), sign * g) for w, g in (a, b, c)]
    den = (xb - xa) * (fb - fc) - (xb - xc) * (fb - fa)
    num = (xb - xa) ** 2 * (fb - fc) - (xb - xc) ** 2 * (fb - fa)
    xv = xb - 0.5 * num / den if den != 0 else xb
    xv = min(max(xv, xa), xc)
    coef = np.polyfit([xa, xb, xc], [fa, fb, fc], 2)
    fv = min(float(np.polyval(coef, xv)), fb)
    return Extremum(kind=kind, w_rad_s=math.exp(xv), gain_db=sign * fv,
                    bracket_rad_s=(math.exp(xa), math.exp(xc)), evaluations=evaluations)


def locate(w_rad_s: ArrayLike, gain_db: ArrayLike, min_prominence_db: float) -> dict[str, Extremum]:
    """Peak and dip from a set of measured points (e.g. recomputed offline): the
    most prominent local extrema and the parabola through each and its two
    neighbours (what the online refinement's final bracket is)."""
    w = np.asarray(w_rad_s, float)
    g = np.asarray(gain_db, float)
    order = np.argsort(w)
    w, g = w[order], g[order]
    out = {}
    for kind, i in candidates(w, g, min_prominence_db).items():
        out[kind] = vertex(kind, (w[i - 1], g[i - 1]), (w[i], g[i]), (w[i + 1], g[i + 1]))
    return out


__all__ = ["Extremum", "candidates", "golden_search", "golden_steps", "vertex", "locate"]
