"""Sampled-data closed loop of a plant and a linear law, as the lockstep bench runs it.

At sample k the law reads y_k = C x_k and the reference, computes u_k, and
the plant holds u_k over [t_k, t_k + dt) (exact ZOH). With the law's
realization (Ac, Bc, Cc, Dc) over its inputs v = Er r + Ey x:

    [x ]+   [Ad + Bd Dc Ey   Bd Cc] [x ]   [Bd Dc Er]
    [xc]  = [Bc Ey           Ac   ] [xc] + [Bc Er   ] r

Only ``reference.position`` is driven by r; the law's other reference
inputs (velocity, acceleration) are held at 0. Poles are given in z and as
s = ln(z)/dt (1/s). Margins are those of the loop broken at the plant input,
L(z) = -(controller from y) * plant, evaluated on the unit circle.
"""
from __future__ import annotations

import dataclasses
import math

import control
import numpy as np

from torsion.errors import LawError
from torsion.laws.base import LinearLaw
from torsion.model import ChainModel


@dataclasses.dataclass(frozen=True)
class SampledLoop:
    model: ChainModel
    law: LinearLaw
    dt_s: float
    A: np.ndarray
    B: np.ndarray
    C_pos0: np.ndarray
    L: control.StateSpace            # loop gain broken at the plant input

    @property
    def poles_z(self) -> np.ndarray:
        return np.linalg.eigvals(self.A)

    @property
    def poles_s(self) -> np.ndarray:
        z = self.poles_z.astype(complex)
        return np.log(np.where(z == 0, 1e-300, z)) / self.dt_s

    @property
    def stable(self) -> bool:
        """Every pole strictly inside the unit circle."""
        return self.stability == "stable"

    @property
    def stability(self) -> str:
        """stable | marginal (a pole on the unit circle within 1e-9, e.g. a rate loop's integrator) | unstable."""
        r = float(np.max(np.abs(self.poles_z)))
        return "stable" if r < 1.0 - 1e-9 else ("marginal" if r <= 1.0 + 1e-9 else "unstable")

    def response(self, w_rad_s, output: str = "position[0]") -> np.ndarray:
        """Closed-loop response r -> output at z = exp(j w dt)."""
        i = self.model.output_index(output)
        c = np.concatenate([self.model.C[i], np.zeros(self.A.shape[0] - self.model.n_states)])
        w = np.atleast_1d(np.asarray(w_rad_s, float))
        n = self.A.shape[0]
        out = np.empty(w.shape, complex)
        for k, wk in enumerate(w):
            z = np.exp(1j * wk * self.dt_s)
            out[k] = c @ np.linalg.solve(z * np.eye(n) - self.A, self.B[:, 0])
        return out

    def loop_response(self, w_rad_s) -> np.ndarray:
        """L(exp(j w dt)) of the loop broken at the plant input (negative-feedback convention)."""
        w = np.atleast_1d(np.asarray(w_rad_s, float))
        A, B, C = self.L.A, self.L.B[:, 0], self.L.C[0]
        n = A.shape[0]
        return np.array([C @ np.linalg.solve(np.exp(1j * wk * self.dt_s) * np.eye(n) - A, B) for wk in w])

    def margins(self, w_min_rad_s: float = 0.1, points: int = 20000) -> dict[str, float]:
        """Classical margins of L on a log grid from w_min to Nyquist, crossings refined linearly.

        phase_margin_deg: 180 + arg L (wrapped to (-180, 180]) at the gain crossover (|L| = 1)
        where L comes closest in angle to -1 (sign kept: negative = past -180 deg);
        gain_margin_db: smallest -20 log10 |L| over the phase crossovers (arg L = -180 mod 360)
        where |L| < 1 (the gain increase that destabilizes); inf when there is none.
        """
        w = np.geomspace(w_min_rad_s, 0.999 * math.pi / self.dt_s, points)
        Lw = self.loop_response(w)
        mag = np.abs(Lw)
        ph = np.degrees(np.unwrap(np.angle(Lw)))
        out = {"gain_margin_db": math.inf, "gain_margin_w_rad_s": math.nan,
               "phase_margin_deg": math.inf, "phase_margin_w_rad_s": math.nan}
        lm = np.log10(np.maximum(mag, 1e-300))
        for i in np.flatnonzero(np.sign(lm[:-1]) != np.sign(lm[1:])):
            f = lm[i] / (lm[i] - lm[i + 1])
            p = ph[i] + f * (ph[i + 1] - ph[i])
            pm = (p + 180.0) % 360.0
            pm = pm - 360.0 if pm > 180.0 else pm
            if abs(pm) < abs(out["phase_margin_deg"]):
                out["phase_margin_deg"], out["phase_margin_w_rad_s"] = float(pm), float(w[i] + f * (w[i + 1] - w[i]))
        q = (ph + 180.0) / 360.0
        for i in np.flatnonzero(np.floor(q[:-1]) != np.floor(q[1:])):
            k = max(np.floor(q[i]), np.floor(q[i + 1]))
            f = (k - q[i]) / (q[i + 1] - q[i])
            lmi = lm[i] + f * (lm[i + 1] - lm[i])
            if lmi < 0 and -20 * lmi < out["gain_margin_db"]:
                out["gain_margin_db"], out["gain_margin_w_rad_s"] = float(-20 * lmi), float(w[i] + f * (w[i + 1] - w[i]))
        return out


def _measurement_rows(model: ChainModel, names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    n = model.n_states
    Ey, Er = np.zeros((len(names), n)), np.zeros(len(names))
    for j, name in enumerate(names):
        if name.startswith("reference."):
            Er[j] = 1.0 if name == "reference.position" else 0.0
            continue
        i = model.output_index(name)
        if model.D[i, 0] != 0.0:
            raise LawError(f"signal {name!r} has feedthrough from the input; the sampled analysis needs D = 0")
        if name == "current" and not model.has_current:
            raise LawError("the law reads the motor current: the plant must be voltage-driven")
        Ey[j] = model.C[i]
    return Ey, Er


def sampled_loop(model: ChainModel, law: LinearLaw, dt_s: float) -> SampledLoop:
    """The lockstep closed loop of ``model`` and ``law`` at period dt_s."""
    d = model.discretize(dt_s)
    k = law.lti(dt_s)
    Ey, Er = _measurement_rows(model, k.inputs)
    n, nc = model.n_states, k.n_states
    Bd = d.Bd.reshape(n, 1)
    A = np.zeros((n + nc, n + nc))
    A[:n, :n] = d.Ad + Bd @ k.D @ Ey
    A[:n, n:] = Bd @ k.C
    A[n:, :n] = k.B @ Ey
    A[n:, n:] = k.A
    B = np.concatenate([Bd @ k.D @ Er[:, None], k.B @ Er[:, None]])
    AL = np.zeros((n + nc, n + nc))
    AL[:n, :n] = d.Ad
    AL[n:, :n] = k.B @ Ey
    AL[n:, n:] = k.A
    BL = np.concatenate([Bd, np.zeros((nc, 1))])
    CL = -np.concatenate([k.D @ Ey, k.C], axis=1)
    L = control.ss(AL, BL, CL, np.zeros((1, 1)), dt_s)
    c0 = np.concatenate([model.C[model.output_index("position[0]")], np.zeros(nc)])
    return SampledLoop(model, law, float(dt_s), A, B, c0, L)


def continuous_loop_matrix(model: ChainModel, law: LinearLaw) -> tuple[np.ndarray, np.ndarray]:
    """(A_cl, B_cl) of the continuous loop for a static law (no law state): u = D v."""
    k = law.lti(1.0)
    if k.n_states:
        raise LawError(f"law {law.name!r} has internal state; use sampled_loop")
    Ey, Er = _measurement_rows(model, k.inputs)
    return model.A + model.B @ k.D @ Ey, model.B @ k.D @ Er[:, None]


def continuous_response(model: ChainModel, law: LinearLaw, w_rad_s, output: str = "position[0]") -> np.ndarray:
    A, B = continuous_loop_matrix(model, law)
    c = model.C[model.output_index(output)]
    w = np.atleast_1d(np.asarray(w_rad_s, float))
    return np.array([c @ np.linalg.solve(1j * wk * np.eye(A.shape[0]) - A, B[:, 0]) for wk in w])


def resonance_metrics(response, w_ar_rad_s: float, w_r_rad_s: float, points: int = 4001,
                      w_rad_s=None) -> dict[str, float]:
    """Figures of a response around the torsional resonance (TR), all measured on ``response(w)``.

    tr_mag_change_db     peak-to-peak of |G| in dB over [w_ar/2, 2 w_r] after removing the
                         straight line (in log w) through the band's end points
    tr_phase_change_deg  the same for the unwrapped phase
    peak_db, peak_w_rad_s, dip_db, dip_w_rad_s   extremes of that detrended magnitude
    slope_order          n = round(-slope/20 dB/dec) at w_ar/10 (integrators seen at low frequency)
    db_separation_db     |(dB + 20 n log10 w) at w_ar/10  -  (same) at 10 w_r|: the level step
                         between the low- and high-frequency asymptotes (Eq. 29's 40 log10(w_r/w_ar)
                         for the open loop)

    ``w_rad_s`` (optional): evaluate on these frequencies (clipped to the band, its end points
    added) instead of ``points`` log-spaced ones: a sparse measured sweep must put points where
    the narrow TR features are, or it steps over them.
    """
    lo_b, hi_b = 0.5 * w_ar_rad_s, 2.0 * w_r_rad_s
    if w_rad_s is None:
        w = np.geomspace(lo_b, hi_b, points)
    else:
        w = np.unique(np.concatenate([[lo_b, hi_b], np.clip(np.asarray(w_rad_s, float), lo_b, hi_b)]))
    g = response(w)
    db = 20 * np.log10(np.abs(g))
    ph = np.degrees(np.unwrap(np.angle(g)))
    x = np.log10(w)

    def detrend(y):
        return y - (y[0] + (y[-1] - y[0]) * (x - x[0]) / (x[-1] - x[0]))

    rdb, rph = detrend(db), detrend(ph)
    lo, hi = 0.1 * w_ar_rad_s, 10.0 * w_r_rad_s
    g_lo = np.abs(response(np.array([lo, lo * 1.01])))
    slope = 20 * (np.log10(g_lo[1]) - np.log10(g_lo[0])) / np.log10(1.01)
    n = int(round(-slope / 20.0))
    lvl = lambda ww: 20 * math.log10(abs(response(np.array([ww]))[0])) + 20 * n * math.log10(ww)  # noqa: E731
    return {"tr_mag_change_db": float(rdb.max() - rdb.min()), "tr_phase_change_deg": float(rph.max() - rph.min()),
            "peak_db": float(db[np.argmax(rdb)]), "peak_w_rad_s": float(w[np.argmax(rdb)]),
            "dip_db": float(db[np.argmin(rdb)]), "dip_w_rad_s": float(w[np.argmin(rdb)]),
            "slope_order": n, "db_separation_db": float(abs(lvl(lo) - lvl(hi)))}


def resonant_peak(loop: SampledLoop, band: tuple[float, float], points: int = 4001) -> dict[str, float]:
    """Maximum closed-loop gain r -> th_a (dB) in a band of frequencies (rad/s)."""
    w = np.geomspace(band[0], band[1], points)
    db = 20 * np.log10(np.abs(loop.response(w)))
    i = int(np.argmax(db))
    return {"resonant_peak_db": float(db[i]), "resonant_peak_w_rad_s": float(w[i])}
