"""Discrete filters for the linear laws: Tustin (bilinear) with prewarping, so
the feature frequency (notch centre, low-pass corner) lands exactly where it
was asked in discrete time, whatever the period."""
from __future__ import annotations

import math

import numpy as np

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
    import scipy.signal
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
    """Butterworth low-pass of the given order, -3 dB at wc (Tustin, prewarped at wc), unity DC gain.

    Realized as a cascade of second-order sections (``scipy.signal.butter(output="sos")``): a
    single companion-form realization of the whole polynomial has eigenvalues as ill-conditioned
    as the polynomial's roots, which cluster at z = 1 when wc dt is small (at wc dt = 1.2e-3 the
    4th-order filter's computed poles moved by ~10 rad/s and a stable loop read as unstable).
    """
    import scipy.signal
    _check_below_nyquist(wc_rad_s, dt_s, "low-pass corner")
    if int(order) != order or order < 1:
        raise LawError(f"low-pass order must be a positive integer, got {order!r}")
    z, p, k = scipy.signal.butter(int(order), wc_rad_s / (2 * math.pi), btype="low", output="zpk", fs=1.0 / dt_s)
    # no padding poles at z = 0 (the ignore: scipy-stubs types the poles real; butter's are complex)
    sos = scipy.signal.zpk2sos(z, p, k, pairing="minimal")  # type: ignore[arg-type]
    first = (sos[:, 0] == 0.0) & (sos[:, 3] == 0.0)               # a first-order section, as (b1 z + b2) / (z + a2)
    sos[first] = np.column_stack([sos[first][:, [1, 2]], np.zeros(first.sum()), sos[first][:, [4, 5]],
                                  np.zeros(first.sum())])
    sos = sos / sos[:, 3:4]
    dc = sos[:, :3].sum(axis=1) / sos[:, 3:].sum(axis=1)
    sos[:, :3] /= dc[:, None]        # unity DC gain per section: no 1e7 gains between sections at small wc dt
    A, B, C, D = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.full((1, 1), float(np.prod(dc)))
    for (b0, b1, b2, _a0, a1, a2) in sos:
        # (b0 + b1 z^-1 + b2 z^-2) / (1 + a1 z^-1 + a2 z^-2) in controllable canonical form
        # (written out: scipy.signal.tf2ss strips a numerator whose coefficients are ~1e-13,
        # which these are at microsecond periods)
        if b2 == 0.0 and a2 == 0.0:
            ai, bi, ci = np.array([[-a1]]), np.array([[1.0]]), np.array([[b1 - a1 * b0]])
        else:
            ai, bi = np.array([[-a1, -a2], [1.0, 0.0]]), np.array([[1.0], [0.0]])
            ci = np.array([[b1 - a1 * b0, b2 - a2 * b0]])
        n, m = A.shape[0], ai.shape[0]
        A = np.block([[A, np.zeros((n, m))], [bi @ C, ai]])
        B = np.vstack([B, bi @ D])
        C = np.hstack([b0 * C, ci])
        D = b0 * D
    return A, B, C, D
