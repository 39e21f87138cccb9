"""The thesis' sliding-mode law as written (Eq. 56, sign() and all), in continuous time, solved exactly.

    u = u_hat - Q sign(s),   s = x~' + lambda x~,   u_hat = b_hat^-1 (x_d'' - f_hat - lambda x~'),
    Q = b_hat^-1 beta (eta + F) + (beta - 1) |u_hat|     (symbols as torsion.laws.smc)

acting continuously on the linear chain (torque input) while the reference is
x_d = a sin(w tau), tau the time since the sweep point started. Between
switches the law is linear in z = [x, sin w tau, cos w tau, 1], so the loop is
z' = A_mode z with one matrix per mode and the exact solution z(t) = e^(A t) z(0)
(scipy ``expm``). The modes are sign(s) = +-1, sign(u_hat), sign(th_a') (the
last only when F != 0), and sliding: on s = 0, when the equivalent torque
T_eq (the u that keeps s' = 0) lies within [u_hat - Q, u_hat + Q], the
solution slides with u = T_eq (Filippov's solution of a relay system of
relative degree one: what sign() does in the limit of infinitely fast
switching, with no chattering step). Switches are events: the first zero of
each switching function (s; Q -+ (T_eq - u_hat) while sliding; u_hat; th_a') is
bracketed on a grid of ``substeps`` per output sample and located by Brent's
method on the exact solution, the mode changed there and the solution
continued from that instant.

So nothing is sampled but the output: the only discretization is the event
search grid, and a switch is missed only if a function has two zeros within
one grid step. Halving the grid (``substeps`` x 2) must then move nothing;
the thesis report shows that it does not (by more than 0.01 dB).

Compiled: at each sweep point (w, a) every mode's matrices are built once, in
Python (:func:`tables`); the samples, the event search and the switches then
run in one compiled function (:func:`run`, numba ``njit(cache=True)`` by torsion.kernel.jit, over
plain float arrays; ``TORSION_NUMBA=0`` runs it uncompiled) for as many samples
as asked, without returning to the interpreter. The root search inside it is
Brent's method (R. P. Brent, *Algorithms for Minimization without
Derivatives*, 1973, ch. 4: inverse quadratic interpolation / secant steps,
bisection whenever they do not shrink the bracket fast enough), in the form of
scipy's ``brentq`` (same steps, same ``xtol``/``rtol``), which numba cannot call.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from torsion.errors import LawError
from torsion.kernel.jit import compiled
from torsion.laws.smc import SMCLaw
from torsion.model import ChainModel

SLIDE = 0
#: samples advanced at once while no switching function changes sign
BLOCK = 32
#: switching functions a mode has at most (two while sliding, u_hat, th_a')
ROWS = 4
#: power-series terms at most within one grid step
TERMS = 80
#: switching-function codes: s reached 0; leaving the sliding set below / above; u_hat, th_a' changed sign
S, LEAVE_MINUS, LEAVE_PLUS, U_HAT, WA = 0, 1, 2, 3, 4
#: rows of Tables.F: s, th_a', u_hat, T_eq - u_hat as functionals of z
FS, FWA, FUH, FD = 0, 1, 2, 3
#: what run() returns
OK, SERIES_FAILED, ZENO = 0, 1, 2
MAX_EVENTS = 50_000_000
#: Brent's tolerances on the grid-step fraction sigma (scipy brentq's xtol, rtol)
XTOL, RTOL, MAXITER = 1e-14, 4 * np.finfo(float).eps, 100
#: event-search grid within one grid step: 64 intervals
GRID = 64


class Tables(NamedTuple):
    """One sweep point's modes, indexed by :func:`mode_index` (12 of them), as plain arrays."""

    A: np.ndarray          # (12, nz, nz): z' = A z
    rows: np.ndarray       # (12, ROWS, nz): switching functions (each > 0 inside the mode), nrow of them
    nrow: np.ndarray       # (12,) int64
    code: np.ndarray       # (12, ROWS) int64: S, LEAVE_MINUS, LEAVE_PLUS, U_HAT, WA
    torque: np.ndarray     # (12, nz): T = torque . z
    Ph: np.ndarray         # (12, nz, nz): expm(A h)
    stacked: np.ndarray    # (12, BLOCK substeps ROWS, nz): rows . expm(A j h), j = 1..BLOCK substeps, nrow each
    tol: np.ndarray        # (12,): a switching function counts as crossed below -tol max|z|
    out: np.ndarray        # (12, BLOCK, 2, nz): th_a and torque at the start of sample j of a block
    powers: np.ndarray     # (12, BLOCK + 1, nz, nz): expm(A j dt)
    F: np.ndarray          # (4, nz): FS, FWA, FUH, FD
    Q: np.ndarray          # (2, 2, nz): Q for [su > 0, sw > 0]
    dt: float
    h: float
    substeps: int


def _functionals(model: ChainModel, L: SMCLaw, w: float, a: float) -> dict[str, np.ndarray]:
    """The law's pieces as linear functionals of z = [x, S, C, 1]."""
    n, m = model.n_states, model.params.m
    nz = n + 3
    iS, iC, i1 = n, n + 1, n + 2
    e, ev, ad = np.zeros(nz), np.zeros(nz), np.zeros(nz)
    e[0], e[iS] = 1.0, -a
    ev[m], ev[iC] = 1.0, -a * w
    ad[iS] = -a * w * w
    s = ev + L.lam * e
    wa = np.zeros(nz)
    wa[m] = 1.0
    u_hat = L.j_hat * (ad + L.r_ave * wa - L.lam * ev)
    eta = np.zeros(nz)
    eta[i1] = L.j_hat * L.beta * L.eta
    A = np.zeros((nz, nz))
    A[:n, :n] = model.A
    A[iS, iC], A[iC, iS] = w, -w
    b = np.zeros(nz)
    b[:n] = model.B[:, 0]
    # equivalent torque: s' = s.(A z + b T) = 0
    sb = float(s @ b)
    if sb == 0:
        raise LawError("s' does not depend on the torque: the law needs relative degree one")
    t_eq = -(s @ A) / sb
    return {"s": s, "wa": wa, "u_hat": u_hat, "eta": eta, "A": A, "b": b, "t_eq": t_eq}


def tables(model: ChainModel, L: SMCLaw, w: float, a: float, dt: float, substeps: int) -> Tables:
    """Every mode's matrices at the sweep point (w, a) (expm and its powers, in Python)."""
    import scipy.linalg
    f = _functionals(model, L, w, a)
    nz = model.n_states + 3
    h = dt / substeps
    K = 12
    t = Tables(np.zeros((K, nz, nz)), np.zeros((K, ROWS, nz)), np.zeros(K, np.int64), np.zeros((K, ROWS), np.int64),
               np.zeros((K, nz)), np.zeros((K, nz, nz)), np.zeros((K, BLOCK * substeps * ROWS, nz)), np.zeros(K),
               np.zeros((K, BLOCK, 2, nz)), np.zeros((K, BLOCK + 1, nz, nz)),
               np.array([f["s"], f["wa"], f["u_hat"], f["t_eq"] - f["u_hat"]]), np.zeros((2, 2, nz)),
               float(dt), float(h), int(substeps))
    th = np.zeros(nz)
    th[0] = 1.0
    for su in (-1, 1):
        for sw in (-1, 1):
            Q = f["eta"] + L.j_hat * L.beta * L.r_x * sw * f["wa"] + (L.beta - 1.0) * su * f["u_hat"]
            t.Q[int(su > 0), int(sw > 0)] = Q
            for kind in (-1, SLIDE, 1):
                i = int(mode_index(kind, su, sw))
                if kind == SLIDE:
                    torque = f["t_eq"]
                    d = f["t_eq"] - f["u_hat"]
                    rows, codes = [Q - d, Q + d], [LEAVE_MINUS, LEAVE_PLUS]
                else:
                    torque = f["u_hat"] - kind * Q
                    rows, codes = [kind * f["s"]], [S]
                rows.append(su * f["u_hat"])
                codes.append(U_HAT)
                if L.r_x > 0:
                    rows.append(sw * f["wa"])
                    codes.append(WA)
                A = f["A"] + np.outer(f["b"], torque)
                t.A[i], t.torque[i], t.Ph[i], t.nrow[i] = A, torque, scipy.linalg.expm(A * h), len(rows)
                t.rows[i, :len(rows)], t.code[i, :len(rows)] = rows, codes
                _powers(t, i, th)
                t.tol[i] = 1e-10 * float(np.max(np.abs(t.stacked[i, :BLOCK * substeps * len(rows)]).sum(axis=1)))
    return t


# --- the compiled part: plain floats and arrays ------------------------------------------------
@compiled
def _powers(t: Tables, i: int, th: np.ndarray) -> None:
    """Mode i's expm(A j h) (j = 1..BLOCK substeps) from its Ph: each sample's outputs (th . P,
    torque . P at the start of sample j of a block), its switching functions at every grid point
    (rows . P), the samples' P."""
    nz, nr = th.shape[0], t.nrow[i]
    P, Pn = np.eye(nz), np.empty((nz, nz))
    t.powers[i, 0] = P
    q = 0
    for j in range(BLOCK):
        for c in range(nz):
            t.out[i, j, 0, c] = _dot(th, P[:, c])
            t.out[i, j, 1, c] = _dot(t.torque[i], P[:, c])
        for _ in range(t.substeps):
            for r in range(nz):
                for c in range(nz):
                    Pn[r, c] = _dot(t.Ph[i, r], P[:, c])
            P[:, :] = Pn
            for r in range(nr):
                for c in range(nz):
                    t.stacked[i, q, c] = _dot(t.rows[i, r], P[:, c])
                q += 1
        t.powers[i, j + 1] = P


@compiled
def mode_index(kind: int, su: int, sw: int) -> int:
    """The index of mode (sign(s) or SLIDE, sign(u_hat), sign(th_a')) in :class:`Tables`."""
    return (kind + 1) * 4 + (2 if su > 0 else 0) + (1 if sw > 0 else 0)


@compiled
def _dot(a: np.ndarray, z: np.ndarray) -> float:
    acc = 0.0
    for i in range(z.shape[0]):
        acc += a[i] * z[i]
    return acc


@compiled
def _absmax(z: np.ndarray) -> float:
    big = 0.0
    for i in range(z.shape[0]):
        big = max(big, abs(z[i]))
    return big


@compiled
def classify(z: np.ndarray, t: Tables, hint: int, mode: np.ndarray) -> None:
    """The mode at z (into ``mode``: kind, su, sw), e.g. at the start of a sweep point."""
    uh, wa = _dot(t.F[FUH], z), _dot(t.F[FWA], z)
    su = 1 if uh > 0 or (uh == 0 and hint >= 0) else -1
    sw = 1 if wa >= 0 else -1
    s = _dot(t.F[FS], z)
    scale = 0.0
    for i in range(z.shape[0]):
        scale += abs(t.F[FS, i]) * abs(z[i])
    scale += 1e-300
    if abs(s) > 1e-9 * scale:
        kind = 1 if s > 0 else -1
    else:
        d = _dot(t.F[FD], z)
        if abs(d) < _dot(t.Q[int(su > 0), int(sw > 0)], z):
            kind = SLIDE
        else:       # T_eq beyond the relay's reach: s is pushed to the side where u = u_hat -+ Q applies
            kind = -1 if d > 0 else 1
    mode[0], mode[1], mode[2] = kind, su, sw


@compiled
def _switch(code: int, mode: np.ndarray, z: np.ndarray, t: Tables) -> None:
    if code == U_HAT:
        mode[1] = -mode[1]
    elif code == WA:
        mode[2] = -mode[2]
    elif code == S:
        # s reached 0: slide if the relay can hold it there, else cross to the other side
        d = _dot(t.F[FD], z)
        if abs(d) < _dot(t.Q[int(mode[1] > 0), int(mode[2] > 0)], z):
            mode[0] = SLIDE
        else:
            mode[0] = -mode[0]
    elif code == LEAVE_MINUS:     # T_eq - u_hat reached +Q: even u_hat + Q cannot hold s: s < 0
        mode[0] = -1
    else:
        mode[0] = 1


@compiled
def _series(A: np.ndarray, z0: np.ndarray, step: float, V: np.ndarray) -> int:
    """Rows V[k] = (A step)^k z0 / k!, k = 0.. until a term is below 1e-17 of the largest (e^(A step) z0
    is their sum; with |A step| < 1 here, about 20 terms): their number, -1 if TERMS do not reach it."""
    nz = z0.shape[0]
    V[0, :] = z0
    big = _absmax(z0)
    if big == 0.0:
        big = 1.0
    for k in range(1, TERMS):
        f = step / k
        mv = 0.0
        for i in range(nz):
            V[k, i] = _dot(A[i], V[k - 1]) * f
            mv = max(mv, abs(V[k, i]))
        big = max(big, mv)
        if mv < 1e-17 * big and k > 3:
            return k + 1
    return -1


@compiled
def _horner(c: np.ndarray, n: int, x: float) -> float:
    """sum_k c[k] x^k, k < n."""
    y = 0.0
    for k in range(n - 1, -1, -1):
        y = y * x + c[k]
    return y


@compiled
def _brent(c: np.ndarray, n: int, xa: float, xb: float) -> float:
    """The zero of the polynomial ``c`` (:func:`_horner`) in [xa, xb] (a sign change), Brent's method
    as scipy's brentq runs it: keep the bracket [xcur, xblk] with |f(xcur)| <= |f(xblk)|; try the
    secant (two points) or inverse quadratic (three) step; bisect when that step is not less than
    half the step before last, or would leave 3/4 of the bracket; stop when the bracket is within
    XTOL + RTOL |x|."""
    xpre, xcur = xa, xb
    xblk = fblk = spre = scur = 0.0
    fpre, fcur = _horner(c, n, xpre), _horner(c, n, xcur)
    if fpre == 0.0:
        return xpre
    if fcur == 0.0:
        return xcur
    for _ in range(MAXITER):
        if fpre != 0.0 and fcur != 0.0 and (fpre < 0.0) != (fcur < 0.0):
            xblk, fblk = xpre, fpre
            spre = scur = xcur - xpre
        if abs(fblk) < abs(fcur):
            xpre, xcur, xblk = xcur, xblk, xcur
            fpre, fcur, fblk = fcur, fblk, fcur
        delta = (XTOL + RTOL * abs(xcur)) / 2
        sbis = (xblk - xcur) / 2
        if fcur == 0.0 or abs(sbis) < delta:
            return xcur
        if abs(spre) > delta and abs(fcur) < abs(fpre):
            if xpre == xblk:        # secant
                stry = -fcur * (xcur - xpre) / (fcur - fpre)
            else:                   # inverse quadratic
                dpre = (fpre - fcur) / (xpre - xcur)
                dblk = (fblk - fcur) / (xblk - xcur)
                stry = -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre))
            if 2 * abs(stry) < min(abs(spre), 3 * abs(sbis) - delta):
                spre, scur = scur, stry
            else:
                spre = scur = sbis
        else:
            spre = scur = sbis
        xpre, fpre = xcur, fcur
        xcur += scur if abs(scur) > delta else (delta if sbis > 0 else -delta)
        fcur = _horner(c, n, xcur)
    return xcur


@compiled
def _advance_general(T: float, z: np.ndarray, mode: np.ndarray, st: np.ndarray, ev: np.ndarray, t: Tables,
                     work: np.ndarray, coef: np.ndarray, log: np.ndarray) -> int:
    """Over T, grid step by grid step; within a step the exact solution is the (convergent) power
    series z(sigma h) = sum_k (A h)^k z0 / k! sigma^k, so each switching function is a polynomial
    in sigma: its first zero is bracketed on GRID + 1 points and located by :func:`_brent`."""
    nz = z.shape[0]
    V, zn = work[:TERMS], work[TERMS]
    c, pw = coef[0], coef[1]
    bad = np.zeros(ROWS, np.bool_)
    left = T
    while left > 1e-12 * t.dt:
        mi = mode_index(mode[0], mode[1], mode[2])
        step = min(t.h, left)
        nt = 0
        if step > t.h * (1 - 1e-12):           # a full grid step
            for i in range(nz):
                zn[i] = _dot(t.Ph[mi, i], z)
        else:
            nt = _series(t.A[mi], z, step, V)
            if nt < 0:
                return SERIES_FAILED
            for i in range(nz):
                zn[i] = 0.0
                for k in range(nt):
                    zn[i] += V[k, i]
        thr = -t.tol[mi] * _absmax(zn)
        nr = t.nrow[mi]
        crossed = False
        for r in range(nr):
            bad[r] = _dot(t.rows[mi, r], zn) < thr
            crossed = crossed or bad[r]
        if not crossed:
            if mode[0] == SLIDE:
                st[1] += step
            z[:] = zn
            left -= step
            continue
        if nt == 0:
            nt = _series(t.A[mi], z, step, V)
            if nt < 0:
                return SERIES_FAILED
        best, which = 1.0, -1
        for r in range(nr):
            if not bad[r]:
                continue
            for k in range(nt):
                c[k] = _dot(V[k], t.rows[mi, r])
            j = 0                                   # first grid point past the zero
            for g in range(GRID + 1):
                if _horner(c, nt, g / GRID) < 0:
                    j = g
                    break
            sig = 0.0 if j == 0 else _brent(c, nt, (j - 1) / GRID, j / GRID)
            if sig < best:
                best, which = sig, r
        if which < 0:
            which = nr - 1
        for k in range(nt):
            pw[k] = best ** float(k)
        for i in range(nz):
            z[i] = 0.0
            for k in range(nt):
                z[i] += pw[k] * V[k, i]
        if mode[0] == SLIDE:
            st[1] += best * step
        left -= best * step
        _switch(t.code[mi, which], mode, z, t)
        ev[0] += 1
        if ev[0] <= log.shape[0]:
            log[ev[0] - 1] = st[0] + (T - left)
        if ev[0] > MAX_EVENTS:
            return ZENO
    return OK


@compiled
def run(count: int, z: np.ndarray, mode: np.ndarray, st: np.ndarray, ev: np.ndarray, t: Tables,
        y: np.ndarray, u: np.ndarray, work: np.ndarray, coef: np.ndarray, log: np.ndarray) -> int:
    """``count`` output samples: y[i], u[i] = th_a and torque at the start of sample i, advancing z
    past them (in blocks of BLOCK while no switching function changes sign, else event by event).
    ``st``: [time_s, slide_time_s], ``ev``: [events]; ``log``: the time of each event while it has
    room; ``work`` (TERMS + 1, nz), ``coef`` (2, TERMS): scratch. Returns OK, SERIES_FAILED or ZENO."""
    nz = z.shape[0]
    per = t.substeps
    zn = work[TERMS]
    i = 0
    while i < count:
        mi = mode_index(mode[0], mode[1], mode[2])
        kk = min(count - i, BLOCK)
        nr = t.nrow[mi]
        thr = -t.tol[mi] * _absmax(z)
        clean = kk
        for q in range(kk * per * nr):
            if _dot(t.stacked[mi, q], z) < thr:
                clean = q // (per * nr)
                break
        if clean > 0:
            for j in range(clean):
                y[i + j] = _dot(t.out[mi, j, 0], z)
                u[i + j] = _dot(t.out[mi, j, 1], z)
            for a in range(nz):
                zn[a] = _dot(t.powers[mi, clean, a], z)
            z[:] = zn
            if mode[0] == SLIDE:
                st[1] += clean * t.dt
            st[0] += clean * t.dt
            i += clean
        if clean < kk:                      # a switch within sample i: that one the careful way
            y[i], u[i] = z[0], _dot(t.torque[mi], z)
            status = _advance_general(t.dt, z, mode, st, ev, t, work, coef, log)
            if status != OK:
                return status
            st[0] += t.dt
            i += 1
    return OK


class ContinuousSMC:
    """Plant (torque-driven chain) + Eq. 56 in continuous time; see the module docstring.

    Call :meth:`start_point` at each sweep point (reference a sin(w tau) from now), read
    :attr:`theta_a` / :meth:`torque`, and :meth:`advance` by one output sample dt or take
    :meth:`block` of them. ``record_switches``: keep the times of the first that many switches
    (:attr:`switch_times_s`)."""

    def __init__(self, model: ChainModel, law: SMCLaw, dt_s: float, substeps: int = 16,
                 record_switches: int = 0) -> None:
        if model.input != "torque":
            raise LawError("the continuous SMC acts on the torque-driven chain")
        if substeps < 1:
            raise LawError(f"substeps must be >= 1, got {substeps!r}")
        self.model, self.law, self.dt, self.substeps = model, law, float(dt_s), int(substeps)
        self.h = self.dt / self.substeps
        self.n = model.n_states
        self.nz = self.n + 3
        self.z = np.zeros(self.nz)
        self.z[self.n + 1], self.z[self.n + 2] = 1.0, 1.0
        self._mode = np.array([-1, 1, 1], np.int64)
        self._st = np.zeros(2)
        self._ev = np.zeros(1, np.int64)
        self._log = np.full(int(record_switches), math.nan)
        self._work = np.zeros((TERMS + 1, self.nz))
        self._coef = np.zeros((2, TERMS))
        self._t: Tables | None = None
        self._w = self._a = math.nan

    @property
    def time_s(self) -> float:
        return float(self._st[0])

    @property
    def slide_time_s(self) -> float:
        return float(self._st[1])

    @property
    def events(self) -> int:
        return int(self._ev[0])

    @property
    def mode(self) -> tuple[int, int, int]:
        """(sign(s) or SLIDE, sign(u_hat), sign(th_a'))"""
        return int(self._mode[0]), int(self._mode[1]), int(self._mode[2])

    @property
    def switch_times_s(self) -> np.ndarray:
        """Times of the switches so far (at most ``record_switches`` of them)."""
        return np.array(self._log[:min(self.events, self._log.size)])

    def start_point(self, w_rad_s: float, amplitude: float) -> None:
        """A new sweep point: the reference restarts as amplitude sin(w tau), tau = 0 now."""
        if self._t is None or (w_rad_s, amplitude) != (self._w, self._a):
            self._w, self._a = float(w_rad_s), float(amplitude)
            self._t = tables(self.model, self.law, self._w, self._a, self.dt, self.substeps)
        self.z[self.n], self.z[self.n + 1], self.z[self.n + 2] = 0.0, 1.0, 1.0
        classify(self.z, self._t, 0, self._mode)

    def _tables(self) -> Tables:
        if self._t is None:
            raise LawError("continuous SMC: start_point(w, amplitude) first")
        return self._t

    @property
    def theta_a(self) -> float:
        return float(self.z[0])

    def torque(self) -> float:
        t = self._tables()
        return float(t.torque[mode_index(*self.mode)] @ self.z)

    def advance(self) -> None:
        """Exact solution over one output sample dt (events located inside it)."""
        self.block(1)

    def block(self, count: int) -> tuple[np.ndarray, np.ndarray]:
        """th_a and torque at the start of each of the next ``count`` samples, advancing past them
        (what ``count`` calls of theta_a / torque / advance give), compiled, in one call."""
        y, u = np.empty(count), np.empty(count)
        status = run(int(count), self.z, self._mode, self._st, self._ev, self._tables(), y, u, self._work,
                     self._coef, self._log)
        if status == SERIES_FAILED:
            raise LawError("continuous SMC: the grid step is too long for the series (|A h| too large)")
        if status == ZENO:
            raise LawError("continuous SMC: too many switches (Zeno?)")
        return y, u


__all__ = ["ContinuousSMC", "BLOCK", "Tables", "tables", "run", "classify", "mode_index"]
