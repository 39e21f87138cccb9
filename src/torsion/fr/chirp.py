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

import math

import numpy as np

from torsion.fr.broadband import Multisine
from torsion.fr.errors import PlanError


def log_chirp(dt_s: float, w_min_rad_s: float, w_max_rad_s: float, period_s: float, amplitude: float) -> Multisine:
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
    return Multisine(signal=amplitude * np.sin(phi), bins=k, dt_s=float(dt_s))


def period_for(w_min_rad_s: float, features_width_rad_s: float, bins_across: float = 3.0) -> float:
    """A chirp period whose bins resolve a feature of half-power width ``features_width_rad_s``
    (about ``bins_across`` bins across it) and the lowest frequency (>= 4 bins below w_min)."""
    return max(2 * math.pi * bins_across / features_width_rad_s, 8 * math.pi / w_min_rad_s)


__all__ = ["log_chirp", "period_for"]
