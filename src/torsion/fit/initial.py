"""Starting values of a fit from the features of the measured response.

The measured response is first turned into the mechanics' own torque response
G_m(j w) (th_1 / T): the ZOH's half period and a delay tau are taken off,
e^{j w (dt/2 + tau)}, a drive pole p/(s + p) (or a torque drive's lag) is divided out, and with motor
electrics the known R, L, K_e, K_t (and the supply V_s for duty) are undone,

    G_m = H (L s + R) / (K_t (1 - K_e s H)),    H = th_1 / V = G_duty / V_s.

Above its rigid-body corner an undamped chain's collocated response is

    G_m(s) = prod(s^2 + w_a,i^2) / (J_1 s^2 prod(s^2 + w_r,i^2)),   J_1 = J_t prod(w_a,i^2) / prod(w_r,i^2)

with w_a,i the antiresonances (dips) and w_r,i the resonances (peaks), which
interlace. The dips and peaks are located on the measured points (scipy's
``find_peaks`` on the gain with the -40 dB/dec double integrator taken out,
then the parabola through each and its neighbours); the total inertia J_t is
the low-frequency asymptote, |G_m| w^2 J_t -> 1, read at every point through the
shape above (the median, points below 0.7 w_a,1 preferred). For two inertias
this is the closed form

    J_a = J_t w_ar^2 / w_r^2,   J_L = J_t - J_a,   K_c = J_L w_ar^2,

and for m inertias the impedance 1/G_m in lambda = s^2 is expanded as a Cauer
continued fraction J_1 lambda + 1/(1/K_1 + 1/(J_2 lambda + ...)), which gives the
chain (J_i, K_i) uniquely. Coupler damping starts at one modal damping ratio,
scanned on a log grid; ground damping from the lowest point's drop below the
asymptote. The drive pole (when fitted) is scanned on a log grid, the delay
is the slope of the phase left over.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
import scipy.signal

from torsion.fit.errors import FitError
from torsion.fit.space import DELAY, POLE, TORQUE_LAG
from torsion.fr.refine import vertex

#: a dip or peak must stand out this much (dB) from its surroundings
MIN_PROMINENCE_DB = 3.0
_ZETA_GRID = np.logspace(-4, math.log10(0.5), 28)


def torque_equivalent(w: np.ndarray, G: np.ndarray, values: dict[str, Any], input: str,
                      dt_s: float | None) -> np.ndarray:
    """The mechanics' torque response G_m implied by the measured G (module docstring)."""
    s = 1j * np.asarray(w, float)
    H = G * np.exp(s * ((dt_s or 0.0) / 2 + values.get(DELAY, 0.0)))
    pole = values.get(POLE, values.get(TORQUE_LAG))
    if pole is not None:
        H = H * (s + pole) / pole
    if input == "torque":
        out: np.ndarray = H
        return out
    if input == "duty":
        H = H / values["motor.supply_voltage"]
    R, L, Ke, Kt = (values[f"motor.{k}"] for k in ("resistance", "inductance", "back_emf", "torque_constant"))
    out = H * (L * s + R) / (Kt * (1 - Ke * s * H))
    return out


def extrema(w: np.ndarray, Gm: np.ndarray, n_pairs: int, band: str) -> tuple[np.ndarray, np.ndarray]:
    """The n antiresonances and n resonances of a collocated response, ascending, interlaced.

    The dips are the n most prominent local minima of the gain with the double integrator taken
    out; each resonance is the highest point between its dip and the next (or the band's end),
    which must itself be a local maximum standing out by MIN_PROMINENCE_DB. (Taking the peaks
    first would also find the top of the rigid-body corner's rise below w_ar.)
    """
    w = np.asarray(w, float)
    g = 20 * np.log10(np.abs(Gm)) + 40 * np.log10(w)     # the double integrator taken out
    need = f"a {'two-inertia' if n_pairs == 1 else f'{n_pairs + 1}-inertia chain'} response needs {n_pairs} "
    idx, props = scipy.signal.find_peaks(-g, prominence=MIN_PROMINENCE_DB)
    if idx.size < n_pairs:
        got = "no" if idx.size == 0 else f"only {idx.size}"
        raise FitError(f"{got} antiresonance{'s' if n_pairs > 1 else ''} in the band {band} (no dip standing out by >= "
                       f"{MIN_PROMINENCE_DB:g} dB): {need}antiresonance(s) inside the band, with points on both sides")
    dips = np.sort(idx[np.argsort(props["prominences"])[::-1][:n_pairs]])
    pk_idx, pk_props = scipy.signal.find_peaks(g, prominence=MIN_PROMINENCE_DB)
    prominent = set(pk_idx.tolist())
    peaks = []
    for j, i in enumerate(dips):
        hi = dips[j + 1] if j + 1 < dips.size else w.size
        k = i + 1 + int(np.argmax(g[i + 1:hi])) if hi > i + 1 else -1
        if k < 0 or k not in prominent:
            raise FitError(f"no resonance above the antiresonance at {w[i]:.4g} rad/s in the band {band} (no peak "
                           f"standing out by >= {MIN_PROMINENCE_DB:g} dB): {need}resonance(s) inside the band, "
                           f"with points on both sides")
        peaks.append(k)
    a = np.array([vertex("dip", (w[i - 1], g[i - 1]), (w[i], g[i]), (w[i + 1], g[i + 1])).w_rad_s for i in dips])
    r = np.array([vertex("peak", (w[i - 1], g[i - 1]), (w[i], g[i]), (w[i + 1], g[i + 1])).w_rad_s for i in peaks])
    return a, r


def total_inertia(w: np.ndarray, Gm: np.ndarray, a: np.ndarray, r: np.ndarray) -> float:
    """J_t from |G_m| w^2 J_t = |prod(1 - w^2/w_a^2) / prod(1 - w^2/w_r^2)| (undamped shape), median."""
    w = np.asarray(w, float)
    shape = np.abs(np.prod(1 - (w[:, None] / a) ** 2, axis=1) / np.prod(1 - (w[:, None] / r) ** 2, axis=1))
    jt = shape / (np.abs(Gm) * w ** 2)
    away = np.all(np.abs(np.log(w[:, None] / np.concatenate([a, r]))) > math.log(1.15), axis=1)
    low = away & (w < 0.7 * a[0])
    sel = low if low.sum() >= 1 else away
    if not sel.any():
        raise FitError("no point away from the antiresonance and resonance: the low-frequency asymptote "
                       "(total inertia) needs points below 0.7 w_ar")
    return float(np.median(jt[sel]))


def chain_from_modes(jt: float, a: np.ndarray, r: np.ndarray) -> tuple[list[float], list[float]]:
    """Inertias and stiffnesses of the undamped chain with antiresonances a, resonances r (Cauer)."""
    a2, r2 = np.asarray(a, float) ** 2, np.asarray(r, float) ** 2
    j1 = jt * np.prod(a2) / np.prod(r2)
    num = j1 * np.poly(np.concatenate([[0.0], -r2]))      # J_1 lambda prod(lambda + w_r^2)
    den = np.poly(-a2)                                    # prod(lambda + w_a^2)
    J, K = [], []
    while True:
        jk = num[0] / den[0]
        J.append(float(jk))
        rem = (num - jk * np.append(den, 0.0))[1:]        # leading term cancels
        if den.size == 1:
            break
        kk = rem[0] / den[0]
        K.append(float(kk))
        num, den = rem, (den - rem / kk)[1:]               # the leading term of den cancels
    if min(J) <= 0 or min(K) <= 0:
        raise FitError(f"antiresonances {np.round(a, 2).tolist()} and resonances {np.round(r, 2).tolist()} rad/s "
                       f"give no physical chain (non-positive inertia or stiffness)")
    return J, K


def mechanics(w: np.ndarray, Gm: np.ndarray, m: int, band: str) -> tuple[dict[str, float], np.ndarray, np.ndarray]:
    """Undamped mechanics values from the torque-equivalent response (damping filled in by the caller)."""
    a, r = extrema(w, Gm, m - 1, band)
    jt = total_inertia(w, Gm, a, r)
    J, K = chain_from_modes(jt, a, r)
    v = {f"inertias[{i}]": J[i] for i in range(m)}
    v.update({f"couplers[{i}].stiffness": K[i] for i in range(m - 1)})
    # ground damping: the lowest point's drop below the asymptote, 1/|G| = w sqrt(J_t^2 w^2 + B^2)
    w0, g0 = float(w[0]), float(abs(Gm[0]))
    drop = 1.0 / (g0 * w0 ** 2 * jt)
    b_tot = jt * w0 * math.sqrt(drop ** 2 - 1) if drop > 1.05 else 0.01 * jt * w0
    for i in range(m):
        v[f"damping[{i}]"] = b_tot * J[i] / jt
    return v, a, r


def coupler_damping(v: dict[str, Any], m: int, zeta: float) -> dict[str, Any]:
    out = dict(v)
    for i in range(m - 1):
        j1, j2, k = v[f"inertias[{i}]"], v[f"inertias[{i + 1}]"], v[f"couplers[{i}].stiffness"]
        out[f"couplers[{i}].damping"] = 2 * zeta * math.sqrt(k * j1 * j2 / (j1 + j2))
    return out


def phase_slope_delay(w: np.ndarray, G: np.ndarray, G_model: np.ndarray, sigma: np.ndarray) -> float:
    """Delay that best explains the phase left over (weighted slope through the origin), s."""
    ph = np.unwrap(np.angle(G / G_model))
    ph -= 2 * math.pi * round(float(ph[0]) / (2 * math.pi))
    wt = 1.0 / np.asarray(sigma) ** 2
    return -float(np.sum(wt * w * ph) / np.sum(wt * w * w))


__all__ = ["torque_equivalent", "extrema", "total_inertia", "chain_from_modes", "mechanics", "coupler_damping",
           "phase_slope_delay", "MIN_PROMINENCE_DB"]
