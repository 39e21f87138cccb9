"""The continuous SMC as it was before it was compiled (torsion.laws.smc_continuous up to issue 24):
the interpreted event-driven exact solution (numpy power series, np.polyval, scipy's brentq) and
its sample-by-sample sweep driver, kept here only as the reference the compiled one is tested
against (tests/core/laws/test_smc_continuous.py). ``switch_log``: the time of every switch."""
from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, cast

import numpy as np
import scipy.linalg
import scipy.optimize

from torsion.errors import LawError
from torsion.fr.plan import SweepPlan
from torsion.fr.results import SweepResult
from torsion.fr.sweep import SweepMachine
from torsion.laws.smc import SMCLaw
from torsion.model import ChainModel

if TYPE_CHECKING:
    from torsion.fr.plan import PointSpec

SLIDE = 0
#: samples advanced at once while no switching function changes sign
BLOCK = 32


def _series(A: np.ndarray, z0: np.ndarray, step: float) -> np.ndarray:
    """Rows (A step)^k z0 / k!, k = 0.. until a term is below 1e-17 of the largest (e^(A step) z0
    is their sum; with |A step| < 1 here, about 20 terms)."""
    out = [z0]
    v = z0
    big = float(np.max(np.abs(z0))) or 1.0
    for k in range(1, 80):
        v = (A @ v) * (step / k)
        out.append(v)
        mv = float(np.max(np.abs(v)))
        big = max(big, mv)
        if mv < 1e-17 * big and k > 3:
            break
    else:
        raise LawError("continuous SMC: the grid step is too long for the series (|A h| too large)")
    return np.array(out)


@dataclasses.dataclass
class _Mode:
    A: np.ndarray
    rows: np.ndarray            # switching functions (each > 0 inside the mode), one per row
    names: tuple[str, ...]
    torque: np.ndarray          # T = torque . z
    Ph: np.ndarray              # expm(A h)
    Pdt: np.ndarray             # expm(A dt)
    stacked: np.ndarray         # rows . expm(A j h), j = 1..BLOCK * substeps, stacked
    tol: float                  # a switching function counts as crossed below -tol max|z|
    out: np.ndarray             # (BLOCK, 2, nz): th_a and torque at the start of sample j of a block
    powers: np.ndarray          # (BLOCK + 1, nz, nz): expm(A j dt)


class ContinuousSMC:
    """Plant (torque-driven chain) + Eq. 56 in continuous time; see the module docstring.

    Call :meth:`start_point` at each sweep point (reference a sin(w tau) from now), read
    :attr:`theta_a` / :meth:`torque`, and :meth:`advance` by one output sample dt."""

    def __init__(self, model: ChainModel, law: SMCLaw, dt_s: float, substeps: int = 16) -> None:
        # (the compiled law checks its arguments; this reference is called with valid ones only)
        self.model, self.law, self.dt, self.substeps = model, law, float(dt_s), int(substeps)
        self.h = self.dt / self.substeps
        self.m, self.n = model.params.m, model.n_states
        self.nz = self.n + 3
        self.events = 0
        self.slide_time_s = 0.0
        self.time_s = 0.0
        self.z = np.zeros(self.nz)
        self.z[self.n + 1], self.z[self.n + 2] = 1.0, 1.0
        self.mode = (-1, 1, 1)
        self._modes: dict[tuple[int, int, int], _Mode] = {}
        self._w = self._a = math.nan
        self.switch_log: list[float] = []

    # --- the law's pieces as linear functionals of z = [x, S, C, 1] -----------------
    def _functionals(self, w: float, a: float) -> dict[str, np.ndarray]:
        n, m, L = self.n, self.m, self.law
        def z() -> np.ndarray:
            return np.zeros(self.nz)
        iS, iC, i1 = n, n + 1, n + 2
        e, ev, ad = z(), z(), z()
        e[0], e[iS] = 1.0, -a
        ev[m], ev[iC] = 1.0, -a * w
        ad[iS] = -a * w * w
        s = ev + L.lam * e
        wa = z()
        wa[m] = 1.0
        u_hat = L.j_hat * (ad + L.r_ave * wa - L.lam * ev)
        eta = z()
        eta[i1] = L.j_hat * L.beta * L.eta
        A = np.zeros((self.nz, self.nz))
        A[:n, :n] = self.model.A
        A[iS, iC], A[iC, iS] = w, -w
        b = np.zeros(self.nz)
        b[:n] = self.model.B[:, 0]
        # equivalent torque: s' = s.(A z + b T) = 0
        sb = float(s @ b)
        if sb == 0:
            raise LawError("s' does not depend on the torque: the law needs relative degree one")
        t_eq = -(s @ A) / sb
        return {"s": s, "wa": wa, "u_hat": u_hat, "eta": eta, "A": A, "b": b, "t_eq": t_eq}

    def _mode(self, key: tuple[int, int, int]) -> _Mode:
        got = self._modes.get(key)
        if got is not None:
            return got
        f, L = self._f, self.law
        kind, su, sw = key
        Q = f["eta"] + L.j_hat * L.beta * L.r_x * sw * f["wa"] + (L.beta - 1.0) * su * f["u_hat"]
        if kind == SLIDE:
            torque = f["t_eq"]
            d = f["t_eq"] - f["u_hat"]
            rows, names = [Q - d, Q + d], ["leave-", "leave+"]
        else:
            torque = f["u_hat"] - kind * Q
            rows, names = [kind * f["s"]], ["s"]
        rows.append(su * f["u_hat"])
        names.append("u_hat")
        if L.r_x > 0:
            rows.append(sw * f["wa"])
            names.append("wa")
        A = f["A"] + np.outer(f["b"], torque)
        R = np.array(rows)
        Ph = scipy.linalg.expm(A * self.h)
        P = np.eye(self.nz)
        st = []
        powers = [P]
        out = []
        th = np.zeros(self.nz)
        th[0] = 1.0
        for _ in range(BLOCK):
            out.append(np.array([th @ P, torque @ P]))
            for _ in range(self.substeps):
                P = Ph @ P
                st.append(R @ P)
            powers.append(P)
        stacked = np.vstack(st)
        tol = 1e-10 * float(np.max(np.abs(stacked).sum(axis=1)))
        got = self._modes[key] = _Mode(A, R, tuple(names), torque, Ph, powers[1], stacked, tol, np.array(out),
                                       np.array(powers))
        return got

    # --- driving ------------------------------------------------------------------------
    def start_point(self, w_rad_s: float, amplitude: float) -> None:
        """A new sweep point: the reference restarts as amplitude sin(w tau), tau = 0 now."""
        if (w_rad_s, amplitude) != (self._w, self._a):
            self._w, self._a = float(w_rad_s), float(amplitude)
            self._f = self._functionals(self._w, self._a)
            self._modes = {}
        self.z[self.n], self.z[self.n + 1], self.z[self.n + 2] = 0.0, 1.0, 1.0
        self.mode = self._classify(self.z)

    @property
    def theta_a(self) -> float:
        return float(self.z[0])

    def torque(self) -> float:
        return float(self._mode(self.mode).torque @ self.z)

    def _classify(self, z: np.ndarray, hint: int = 0) -> tuple[int, int, int]:
        f, L = self._f, self.law
        uh, wa = float(f["u_hat"] @ z), float(f["wa"] @ z)
        su = 1 if uh > 0 or (uh == 0 and hint >= 0) else -1
        sw = 1 if wa >= 0 else -1
        s = float(f["s"] @ z)
        scale = float(np.abs(f["s"]) @ np.abs(z)) + 1e-300
        if abs(s) > 1e-9 * scale:
            return (1 if s > 0 else -1, su, sw)
        d = float((f["t_eq"] - f["u_hat"]) @ z)
        Q = float((f["eta"] + L.j_hat * L.beta * L.r_x * sw * f["wa"] + (L.beta - 1.0) * su * f["u_hat"]) @ z)
        if abs(d) < Q:
            return (SLIDE, su, sw)
        # T_eq beyond the relay's reach: s is pushed to the side where u = u_hat -+ Q applies
        return (-1 if d > 0 else 1, su, sw)

    def advance(self) -> None:
        """Exact solution over one output sample dt (events located inside it)."""
        md = self._mode(self.mode)
        vals = md.stacked @ self.z
        if vals.min() >= -md.tol * float(np.max(np.abs(self.z))):
            self.z = md.Pdt @ self.z
            if self.mode[0] == SLIDE:
                self.slide_time_s += self.dt
        else:
            self._advance_general(self.dt)
        self.time_s += self.dt

    def block(self, count: int) -> tuple[np.ndarray, np.ndarray]:
        """th_a and torque at the start of each of the next ``count`` samples, advancing past them
        (what ``count`` calls of theta_a / torque / advance give, in blocks while nothing switches)."""
        y, u = np.empty(count), np.empty(count)
        i = 0
        while i < count:
            md = self._mode(self.mode)
            kk = min(count - i, BLOCK)
            nrow = md.rows.shape[0] * self.substeps
            vals = md.stacked[:kk * nrow] @ self.z
            bad = np.flatnonzero(vals < -md.tol * float(np.max(np.abs(self.z))))
            clean = kk if bad.size == 0 else int(bad[0] // nrow)
            if clean:
                yu = md.out[:clean] @ self.z
                y[i:i + clean], u[i:i + clean] = yu[:, 0], yu[:, 1]
                self.z = md.powers[clean] @ self.z
                if self.mode[0] == SLIDE:
                    self.slide_time_s += clean * self.dt
                self.time_s += clean * self.dt
                i += clean
            if clean < kk:                      # a switch within sample i: that one the careful way
                y[i], u[i] = self.theta_a, self.torque()
                self._advance_general(self.dt)
                self.time_s += self.dt
                i += 1
        return y, u

    def _advance_general(self, T: float) -> None:
        """Grid step by grid step; within a step the exact solution is the (convergent) power
        series z(sigma h) = sum_k (A h)^k z0 / k! sigma^k, so each switching function is a
        polynomial in sigma: its first zero is bracketed on 64 points and refined by brentq."""
        left = T
        while left > 1e-12 * self.dt:
            md = self._mode(self.mode)
            step = min(self.h, left)
            z0 = self.z
            full = step > self.h * (1 - 1e-12)
            V = None if full else _series(md.A, z0, step)
            zn = md.Ph @ z0 if full else cast(np.ndarray, V).sum(axis=0)  # V is None only for a full step
            g = md.rows @ zn
            bad = np.flatnonzero(g < -md.tol * float(np.max(np.abs(zn))))
            if bad.size == 0:
                if self.mode[0] == SLIDE:
                    self.slide_time_s += step
                self.z, left = zn, left - step
                continue
            if V is None:
                V = _series(md.A, z0, step)
            best, which = 1.0, -1
            grid = np.linspace(0.0, 1.0, 65)
            for i in bad:
                c = (V @ md.rows[i])[::-1]                      # polynomial in sigma, highest power first
                vals = np.polyval(c, grid)
                j = int(np.argmax(vals < 0))                    # first grid point past the zero
                if j == 0:
                    sig = 0.0
                else:
                    sig = scipy.optimize.brentq(lambda x, c=c: float(np.polyval(c, x)), grid[j - 1], grid[j],
                                                xtol=1e-14, rtol=4 * np.finfo(float).eps)
                if sig < best:
                    best, which = sig, int(i)
            powers = np.power(best, np.arange(V.shape[0]))
            if self.mode[0] == SLIDE:
                self.slide_time_s += best * step
            self.z = powers @ V
            left -= best * step
            self._switch(md.names[which])
            self.events += 1
            self.switch_log.append(self.time_s + (T - left))
            if self.events > 50_000_000:
                raise LawError("continuous SMC: too many switches (Zeno?)")

    def _switch(self, name: str) -> None:
        kind, su, sw = self.mode
        if name == "u_hat":
            self.mode = (kind, -su, sw)
        elif name == "wa":
            self.mode = (kind, su, -sw)
        elif name == "s":
            # s reached 0: slide if the relay can hold it there, else cross to the other side
            f, L = self._f, self.law
            d = float((f["t_eq"] - f["u_hat"]) @ self.z)
            Q = float((f["eta"] + L.j_hat * L.beta * L.r_x * sw * f["wa"] + (L.beta - 1.0) * su * f["u_hat"])
                      @ self.z)
            self.mode = (SLIDE, su, sw) if abs(d) < Q else (-kind, su, sw)
        elif name == "leave-":        # T_eq - u_hat reached +Q: even u_hat + Q cannot hold s: s < 0
            self.mode = (-1, su, sw)
        elif name == "leave+":
            self.mode = (1, su, sw)
        else:                          # pragma: no cover
            raise LawError(f"unknown switching function {name!r}")


def sweep_reference(model: ChainModel, law: SMCLaw, plan: SweepPlan, *, substeps: int = 16,
                     max_samples: int = 50_000_000) -> tuple[SweepResult | None, ContinuousSMC]:
    """As torsion.fr.continuous.sweep_continuous (a reference sweep of a plan whose injection is
    ``reference``), sample by sample in Python. Returns (SweepResult, ContinuousSMC)."""
    sim = ContinuousSMC(model, law, plan.dt_s, substeps)
    sweep = SweepMachine(plan, output_name="position[0]", input_name="reference")
    cur, k_start = None, 0
    k = 0
    while not sweep.finished and k < max_samples:
        r = sweep.excitation(k)
        if sweep.finished:
            break
        p = cast("PointSpec", sweep.current)  # a point is current until the sweep is finished
        if p.index != cur:            # a new point (adaptive settling replaces the spec, same index)
            cur, k_start = p.index, k
            sim.start_point(p.w_rad_s, p.amplitude)
        # up to the point's next decision (end of settling: maybe extended; end of the point)
        edge = k_start + (p.settle_samples if k < k_start + p.settle_samples else p.total_samples)
        y, u = sim.block(max(1, min(edge - k, BLOCK)))
        for i in range(y.size):
            if i:
                r = sweep.excitation(k + i)
            sweep.feed(k + i, r, float(y[i]), command=float(u[i]))
            if sweep.aborted:
                break
        k += y.size
    if not sweep.finished:
        sweep.abort(f"sample budget {max_samples} exhausted", k)
    return sweep.result, sim
