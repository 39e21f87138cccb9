"""Discrete filters for the linear laws: Tustin (bilinear) with prewarping, so
the feature frequency (notch centre, low-pass corner) lands exactly where it
was asked in discrete time, whatever the period."""
from __future__ import annotations

import math

import numpy as np
import scipy.signal

from torsion.errors import LawError

Filter = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def _check_below_nyquist(w_rad_s: float, dt_s: float, what: str) -> None:
    if not (0 < w_rad_s < math.pi / dt_s):
        raise LawError(f"{what} {w_rad_s:.6g} rad/s must be > 0 and below the Nyquist frequency "
                       f"{math.pi / dt_s:.6g} rad/s at dt {dt_s:g} s")


def prewarp(w_rad_s: float, dt_s: float) -> float:
    """Continuous frequency that the bilinear map sends to w_rad_s."""
    return 2.0 / dt_s * math.tan(w_rad_s * dt_s / 2.0)


def notch(w0_rad_s: float, width: float, depth: float, dt_s: float) -> Filter:
    """Second-order notch N(s) = (s^2 + 2 depth w0 s + w0^2) / (s^2 + 2 width w0 s + w0^2).

    ``width`` is the pole damping ratio: the -3 dB band (for depth 0) spans
    w0 (sqrt(1 + width^2) -+ width), i.e. w0 (1 -+ width) to first order, so
    width = 0.04 is the thesis' "w_r +- 4 %". ``depth`` = 0 puts the zeros on
    the unit circle at exactly w0 (infinite attenuation there); depth > 0
    gives a finite notch of 20 log10(depth / width) dB. Tustin, prewarped at w0:
    the centre is exact at any period; the band edges are those of the
    continuous prototype while w0 dt is small and narrow towards Nyquist.
    """
    _check_below_nyquist(w0_rad_s, dt_s, "notch frequency")
    if not (0 < width < 1):
        raise LawError(f"notch width must be in (0, 1) (pole damping ratio), got {width!r}")
    if not (0 <= depth < width):
        raise LawError(f"notch depth must be in [0, width), got {depth!r}")
    w = prewarp(w0_rad_s, dt_s)
    num, den = [1.0, 2 * depth * w, w * w], [1.0, 2 * width * w, w * w]
    a, b, c, d = scipy.signal.tf2ss(num, den)
    ad, bd, cd, dd, _ = scipy.signal.cont2discrete((a, b, c, d), dt_s, method="bilinear")
    return ad, bd, cd, dd


def butterworth_lowpass(wc_rad_s: float, order: int, dt_s: float) -> Filter:
    """Butterworth low-pass of the given order, -3 dB at wc (Tustin, prewarped at wc), unity DC gain."""
    _check_below_nyquist(wc_rad_s, dt_s, "low-pass corner")
    if int(order) != order or order < 1:
        raise LawError(f"low-pass order must be a positive integer, got {order!r}")
    z, p, k = scipy.signal.butter(int(order), wc_rad_s / (2 * math.pi), btype="low", output="zpk", fs=1.0 / dt_s)
    a, b, c, d = scipy.signal.zpk2ss(z, p, k)
    return np.atleast_2d(a), np.atleast_2d(b).reshape(-1, 1), np.atleast_2d(c), np.atleast_2d(d)
