"""Sampled-data closed loop of a plant and a linear law, as the lockstep bench runs it.

At sample k the law reads y_k = C x_k and the reference, computes c_k, and
the plant holds u_k over [t_k, t_k + dt) (exact ZOH). With the law's
realization (Ac, Bc, Cc, Dc) over its inputs v = Er r + Ey x, an excitation r
at the reference (``injection="reference"``, u = c):

    [x ]+   [Ad + Bd Dc Ey   Bd Cc] [x ]   [Bd Dc Er]
    [xc]  = [Bc Ey           Ac   ] [xc] + [Bc Er   ] r

or added to the command (``"plant_input"``, ``"controller_output"``: u = c + r,
the law's reference 0): the same A, B = [Bd; 0]. Only ``reference.position``
is driven by r; the law's other reference inputs (velocity, acceleration) are
held at 0, unless ``response(..., derivatives=True)`` drives them with r's
exact derivatives (the analyzer's reference injection). The rows of the
controller's command c and of the plant command u over [x; xc; r] give any
signal of the loop (the response pair of the injection,
:class:`torsion.sim.Injection`). This is the one assembly of a
closed loop: the block simulation of sweeps (``torsion.fr.blocksim``) runs it,
and the analyzer's weak loop of an open-loop sweep is a static law here too
(``torsion.fr.loop.StabilizingLoop.lti``).

Poles are given in z and as s = ln(z)/dt (1/s). Margins are those of the loop
broken at the plant input, L(z) = -(controller from y) * plant, evaluated on
the unit circle.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from torsion import lti

if TYPE_CHECKING:
    import control  # imported where used: python-control's import is ~2 s of CPU, the nodes' start-up
from torsion.errors import LawError
from torsion.laws.base import LinearLaw
from torsion.model import ChainModel
from torsion.sim.injection import Injection
from torsion.sim.injection import injection as injection_point


@dataclasses.dataclass(frozen=True)
class SampledLoop:
    model: ChainModel
    law: LinearLaw
    dt_s: float
    A: np.ndarray
    B: np.ndarray
    C_pos0: np.ndarray
    L_abc: tuple[np.ndarray, np.ndarray, np.ndarray]   # loop gain broken at the plant input: (A, b, c)
    injection: Injection             # where r enters
    controller_row: tuple[np.ndarray, float]   # c = row . [x; xc] + d r
    command_row: tuple[np.ndarray, float]      # u = row . [x; xc] + d r
    B_derivatives: np.ndarray | None = None    # reference injection: the input columns of r' and r''

    @property
    def L(self) -> control.StateSpace:
        """The loop gain broken at the plant input, as a python-control system (built when asked:
        its import and construction are most of a loop's cost, and the figures need neither)."""
        import control
        a, b, c = self.L_abc
        return control.ss(a, b[:, None], c[None, :], np.zeros((1, 1)), self.dt_s)

    def output_row(self, output: str = "position[0]") -> tuple[np.ndarray, float]:
        """y = row . [x; xc] (+ 0 r) for a plant output without feedthrough."""
        i = self.model.output_index(output)
        if self.model.D[i, 0] != 0.0:
            raise LawError(f"output {output!r} has feedthrough from the input; the sampled loop needs D = 0")
        c = self.model.sampled(self.dt_s).C[i]       # the plant's state with its delayed commands
        return np.concatenate([c, np.zeros(self.A.shape[0] - c.size)]), 0.0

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

    def response(self, w_rad_s: ArrayLike, output: str = "position[0]", *, derivatives: bool = False) -> np.ndarray:
        """Closed-loop response r -> output at z = exp(j w dt).

        ``derivatives``: the reference carries its exact derivatives r' = j w r and r'' = -w^2 r
        at every sample, as the analyzer's reference injection sends them (a sine and its
        analytic rate and acceleration); without, only reference.position is driven.
        """
        c = self.output_row(output)[0]
        out = _evaluate(self.A, self.B[:, 0], c, w_rad_s, self.dt_s)
        if derivatives and self.B_derivatives is not None:
            w = np.atleast_1d(np.asarray(w_rad_s, float))
            bv, ba = self.B_derivatives[:, 0], self.B_derivatives[:, 1]
            if np.any(bv):
                out = out + 1j * w * _evaluate(self.A, bv, c, w, self.dt_s)
            if np.any(ba):
                out = out - w * w * _evaluate(self.A, ba, c, w, self.dt_s)
        return out

    def loop_response(self, w_rad_s: ArrayLike) -> np.ndarray:
        """L(exp(j w dt)) of the loop broken at the plant input (negative-feedback convention)."""
        a, b, c = self.L_abc
        return _evaluate(a, b, c, w_rad_s, self.dt_s)

    def loop_at_nyquist(self) -> complex:
        """L(z = -1), solved exactly (real for a real loop)."""
        a, b, c = self.L_abc
        return complex(lti.response(a, b, c, 0.0, -1.0)[0])

    def crossovers(self, w_min_rad_s: float = 0.1, points: int = 20000) -> dict[str, list[tuple[float, float]]]:
        """Where L crosses |L| = 1 and arg L = -180 deg (mod 360), from w_min to the Nyquist frequency.

        On a log grid up to 0.999 pi/dt, crossings refined linearly, plus the Nyquist frequency
        itself when L(-1) is real negative (a sampled loop's last chance to reach -180 deg):

            gain:  [(w_rad_s, phase_margin_deg), ...]   180 + arg L wrapped to (-180, 180]
            phase: [(w_rad_s, gain_margin_db), ...]     -20 log10 |L| (negative where |L| > 1)
        """
        w = margin_grid(self.dt_s, w_min_rad_s, points)
        return crossings(w, self.loop_response(w), self.dt_s, self.loop_at_nyquist())

    def margins(self, w_min_rad_s: float = 0.1, points: int = 20000) -> dict[str, float]:
        """Classical margins of L from :meth:`crossovers`.

        phase_margin_deg: at the gain crossover where L comes closest in angle to -1 (sign kept:
        negative = past -180 deg); inf when |L| never crosses 1. gain_margin_db: the smallest
        positive -20 log10 |L| over the phase crossovers (the gain increase that destabilizes);
        inf when there is none. The frequencies are nan where the margin is inf.
        """
        return margins_of(self.crossovers(w_min_rad_s, points))


def margin_grid(dt_s: float, w_min_rad_s: float = 0.1, points: int = 20000) -> np.ndarray:
    """The log grid the margins are read on: w_min .. 0.999 pi/dt, rad/s."""
    return np.geomspace(w_min_rad_s, 0.999 * math.pi / dt_s, points)


def crossings(w: np.ndarray, Lw: np.ndarray, dt_s: float, L_nyq: complex) -> dict[str, list[tuple[float, float]]]:
    """:meth:`SampledLoop.crossovers` of a loop response ``Lw`` on the grid ``w`` (rad/s) with
    L(-1) = ``L_nyq``: the gain crossings (w, phase margin deg) and the phase crossings (w, gain
    margin dB), refined linearly between grid points."""
    lm = np.log10(np.maximum(np.abs(Lw), 1e-300))
    ph = np.degrees(np.unwrap(np.angle(Lw)))
    gain, phase = [], []
    for i in np.flatnonzero(np.sign(lm[:-1]) != np.sign(lm[1:])):
        f = lm[i] / (lm[i] - lm[i + 1])
        pm = (ph[i] + f * (ph[i + 1] - ph[i]) + 180.0) % 360.0
        gain.append((float(w[i] + f * (w[i + 1] - w[i])), float(pm - 360.0 if pm > 180.0 else pm)))
    q = (ph + 180.0) / 360.0
    for i in np.flatnonzero(np.floor(q[:-1]) != np.floor(q[1:])):
        k = max(np.floor(q[i]), np.floor(q[i + 1]))
        f = (k - q[i]) / (q[i + 1] - q[i])
        phase.append((float(w[i] + f * (w[i + 1] - w[i])), float(-20.0 * (lm[i] + f * (lm[i + 1] - lm[i])))))
    if L_nyq.real < 0 and abs(L_nyq.imag) <= 1e-9 * abs(L_nyq):
        phase.append((math.pi / dt_s, float(-20.0 * math.log10(abs(L_nyq)))))
    return {"gain": gain, "phase": phase}


def margins_of(c: dict[str, list[tuple[float, float]]]) -> dict[str, float]:
    """The classical margins of :meth:`SampledLoop.margins` from :func:`crossings`."""
    out = {"gain_margin_db": math.inf, "gain_margin_w_rad_s": math.nan,
           "phase_margin_deg": math.inf, "phase_margin_w_rad_s": math.nan}
    if c["gain"]:
        w, pm = min(c["gain"], key=lambda t: abs(t[1]))
        out["phase_margin_deg"], out["phase_margin_w_rad_s"] = pm, w
    pos = [t for t in c["phase"] if t[1] > 0]
    if pos:
        w, gm = min(pos, key=lambda t: t[1])
        out["gain_margin_db"], out["gain_margin_w_rad_s"] = gm, w
    return out


def _evaluate(A: np.ndarray, b: np.ndarray, c: np.ndarray, w_rad_s: ArrayLike, dt_s: float) -> np.ndarray:
    """c (z I - A)^-1 b at z = exp(j w dt)."""
    return lti.response(A, b, c, 0.0, lti.unit_circle(w_rad_s, dt_s))


def _measurement_rows(model: ChainModel, names: tuple[str, ...], C: np.ndarray | None = None) -> tuple[np.ndarray,
                      np.ndarray]:
    """Rows of the law's inputs over the plant state (``C``: the model's output rows, or those of
    its sampled form with the delayed commands as states)."""
    C = model.C if C is None else C
    Ey, Er = np.zeros((len(names), C.shape[1])), np.zeros(len(names))
    for j, name in enumerate(names):
        if name.startswith("reference."):
            Er[j] = 1.0 if name == "reference.position" else 0.0
            continue
        i = model.output_index(name)
        if model.D[i, 0] != 0.0:
            raise LawError(f"signal {name!r} has feedthrough from the input; the sampled analysis needs D = 0")
        if name == "current" and not model.has_current:
            raise LawError("the law reads the motor current: the plant must be voltage-driven")
        Ey[j] = C[i]
    return Ey, Er


def sampled_loop(model: ChainModel, law: LinearLaw, dt_s: float,
                 injection: str | Injection = "reference") -> SampledLoop:
    """The lockstep closed loop of ``model`` and ``law`` at period dt_s, excited at ``injection``.
    The plant is ``model.sampled(dt_s)``: the exact ZOH, and the parameter set's input delay
    (``delay_s``) with the delayed commands as states (without a delay, x alone)."""
    inj = injection_point(injection)
    d = model.sampled(dt_s)
    k = law.lti(dt_s)
    Ey, Er = _measurement_rows(model, k.inputs, d.C)
    n, nc = d.A.shape[0], k.n_states
    Bd = d.B.reshape(n, 1)
    A = np.zeros((n + nc, n + nc))
    A[:n, :n] = d.A + Bd @ k.D @ Ey
    A[:n, n:] = Bd @ k.C
    A[n:, :n] = k.B @ Ey
    A[n:, n:] = k.A
    AL = np.zeros((n + nc, n + nc))
    AL[:n, :n] = d.A
    AL[n:, :n] = k.B @ Ey
    AL[n:, n:] = k.A
    BL = np.concatenate([Bd, np.zeros((nc, 1))])
    CL = -np.concatenate([k.D @ Ey, k.C], axis=1)
    c_row = np.concatenate([k.D @ Ey, k.C], axis=1)[0]
    B_der = None
    if inj.drives_reference:
        B = np.concatenate([Bd @ k.D @ Er[:, None], k.B @ Er[:, None]])
        Erd = np.array([[1.0 * (nm == f"reference.{q}") for q in ("velocity", "acceleration")] for nm in k.inputs])
        B_der = np.concatenate([Bd @ k.D @ Erd, k.B @ Erd]) if Erd.size else None
        c_d = float((k.D @ Er)[0])
        u_row = (c_row, c_d)
    else:
        B = BL
        c_d = 0.0
        u_row = (c_row, 1.0)
    c0 = np.concatenate([d.C[model.output_index("position[0]")], np.zeros(nc)])
    return SampledLoop(model, law, float(dt_s), A, B, c0, (AL, BL[:, 0], CL[0]), inj, (c_row, c_d), u_row, B_der)


def continuous_loop_matrix(model: ChainModel, law: LinearLaw) -> tuple[np.ndarray, np.ndarray]:
    """(A_cl, B_cl) of the continuous loop for a static law (no law state): u = D v."""
    k = law.lti(1.0)
    if k.n_states:
        raise LawError(f"law {law.name!r} has internal state; use sampled_loop")
    Ey, Er = _measurement_rows(model, k.inputs)
    return model.A + model.B @ k.D @ Ey, model.B @ k.D @ Er[:, None]


def continuous_response(model: ChainModel, law: LinearLaw, w_rad_s: ArrayLike,
                        output: str = "position[0]") -> np.ndarray:
    A, B = continuous_loop_matrix(model, law)
    c = model.C[model.output_index(output)]
    w = np.atleast_1d(np.asarray(w_rad_s, float))
    return lti.response(A, B[:, 0], c, 0.0, 1j * w)


def resonance_metrics(response: Callable[[np.ndarray], np.ndarray], w_ar_rad_s: float, w_r_rad_s: float,
                      points: int = 4001,
                      w_rad_s: ArrayLike | None = None) -> dict[str, float]:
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

    def detrend(y: np.ndarray) -> np.ndarray:
        out: np.ndarray = y - (y[0] + (y[-1] - y[0]) * (x - x[0]) / (x[-1] - x[0]))
        return out

    rdb, rph = detrend(db), detrend(ph)
    lo, hi = 0.1 * w_ar_rad_s, 10.0 * w_r_rad_s
    g_lo = np.abs(response(np.array([lo, lo * 1.01])))
    slope = 20 * (np.log10(g_lo[1]) - np.log10(g_lo[0])) / np.log10(1.01)
    n = int(round(-slope / 20.0))
    def lvl(ww: float) -> float:
        return 20 * math.log10(abs(response(np.array([ww]))[0])) + 20 * n * math.log10(ww)
    return {"tr_mag_change_db": float(rdb.max() - rdb.min()), "tr_phase_change_deg": float(rph.max() - rph.min()),
            "peak_db": float(db[np.argmax(rdb)]), "peak_w_rad_s": float(w[np.argmax(rdb)]),
            "dip_db": float(db[np.argmin(rdb)]), "dip_w_rad_s": float(w[np.argmin(rdb)]),
            "slope_order": n, "db_separation_db": float(abs(lvl(lo) - lvl(hi)))}


def resonant_peak(loop: SampledLoop, band: tuple[float, float], points: int = 4001, *,
                  response: Callable[[np.ndarray], np.ndarray] | None = None) -> dict[str, float]:
    """Maximum closed-loop gain r -> th_a (dB) in a band of frequencies (rad/s); ``response``: the
    response to search instead of ``loop.response`` (e.g. with the reference's derivatives)."""
    w = np.geomspace(band[0], band[1], points)
    db = 20 * np.log10(np.abs((response or loop.response)(w)))
    i = int(np.argmax(db))
    return {"resonant_peak_db": float(db[i]), "resonant_peak_w_rad_s": float(w[i])}
