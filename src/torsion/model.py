"""The m-inertia coupled drive (docs/model.md), written once for m >= 2.

    J th'' + C th' + K th = e_1 T                      (mechanics)
    L di/dt = V - K_e th_1' - R i,   T = K_t i          (optional motor)
    v_d' = p (V_cmd - v_d)                              (optional drive lag pole p)
    T' = p_T (T_cmd - T)                                (torque input: optional current-loop lag p_T)

State x = [th_1..th_m, w_1..w_m, (i), (v_d)], or with a torque input and a
``torque_lag_rad_s`` x = [th, w, T]. Input u is the torque T
(``input="torque"``), the terminal voltage V (``"voltage"``) or the PWM duty
(``"duty"``, V = duty * supply). Outputs y = [positions (m), velocities (m),
accelerations (m), current, torque], named in ``output_names``.
"""
from __future__ import annotations

import dataclasses
import functools
import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from torsion import lti

if TYPE_CHECKING:
    import control  # imported where used: python-control's import is ~2 s of CPU, the nodes' start-up
from torsion.errors import ModelError
from torsion.params import DriveParams

INPUTS = ("torque", "voltage", "duty")
#: torsion_msgs/Command.mode of each plant input (MODE_TORQUE 0, MODE_VOLTAGE 1, MODE_DUTY 2), and back
MODE_OF_INPUT: dict[str, int] = {name: i for i, name in enumerate(INPUTS)}
INPUT_OF_MODE: dict[int, str] = {i: name for name, i in MODE_OF_INPUT.items()}


def chain_matrices(p: DriveParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Diagonal inertia J, symmetric damping C and stiffness K of a series chain."""
    m = p.m
    J = np.diag(p.inertias)
    K = np.zeros((m, m))
    C = np.diag(np.asarray(p.damping, float))
    for i, (k, c) in enumerate(zip(p.stiffness, p.coupler_damping)):
        K[i:i + 2, i:i + 2] += k * np.array([[1.0, -1.0], [-1.0, 1.0]])
        C[i:i + 2, i:i + 2] += c * np.array([[1.0, -1.0], [-1.0, 1.0]])
    return J, C, K


@dataclasses.dataclass(frozen=True)
class Discrete:
    """Exact zero-order-hold discretization x[k+1] = Ad x[k] + Bd u[k]."""

    Ad: np.ndarray
    Bd: np.ndarray
    dt_s: float


@dataclasses.dataclass(frozen=True)
class Sampled:
    """The sampled plant seen from the held command, with its input delay (see ChainModel.sampled):
    z[k+1] = A z[k] + B u[k], y[k] = C z[k] + D u[k], z = [x, u[k-1], ..., u[k-q]]."""

    A: np.ndarray
    B: np.ndarray        # (n_z,)
    C: np.ndarray        # (outputs, n_z), rows as ChainModel.output_names
    D: np.ndarray        # (outputs,)
    dt_s: float
    n_plant: int         # the first n_plant states are the plant's x

    def response(self, w_rad_s: ArrayLike, row: int) -> np.ndarray:
        """Complex response of output ``row`` at z = exp(j w dt)."""
        return lti.response(self.A, self.B, self.C[row], self.D[row], lti.unit_circle(w_rad_s, self.dt_s))


class ChainModel:
    """Linear model of the chain for one input kind; see the module docstring."""

    def __init__(self, params: DriveParams, input: str = "torque") -> None:
        if input not in INPUTS:
            raise ModelError(f"input must be one of {INPUTS}, got {input!r}")
        if input != "torque" and params.motor is None:
            raise ModelError(f"input {input!r} needs motor electrics: the parameter set has no 'motor' key")
        self.params, self.input, m = params, input, params.m
        J, C, K = chain_matrices(params)
        Ji = np.linalg.inv(J)
        mot = params.motor if input != "torque" else None
        lag = params.torque_lag_rad_s if input == "torque" else None
        n_el = (0 if lag is None else 1) if mot is None else (1 + (mot.drive_pole_rad_s is not None))
        n = 2 * m + n_el
        A = np.zeros((n, n))
        B = np.zeros((n, 1))
        A[:m, m:2 * m] = np.eye(m)
        A[m:2 * m, :m] = -Ji @ K
        A[m:2 * m, m:2 * m] = -Ji @ C
        torque_row = np.zeros(n)  # T = torque_row @ x + torque_d * u
        torque_d = 0.0
        if mot is None and lag is not None:   # the applied torque lags the command: T' = p_T (u - T)
            it = 2 * m
            A[m, it] = 1.0 / J[0, 0]
            A[it, it] = -lag
            B[it, 0] = lag
            torque_row[it] = 1.0
        elif mot is None:
            B[m, 0] = 1.0 / J[0, 0]
            torque_d = 1.0
        else:
            ii = 2 * m
            gain = mot.supply_voltage if input == "duty" else 1.0
            A[m, ii] = mot.torque_constant / J[0, 0]
            A[ii, m] = -mot.back_emf / mot.inductance
            A[ii, ii] = -mot.resistance / mot.inductance
            torque_row[ii] = mot.torque_constant
            if mot.drive_pole_rad_s is None:
                B[ii, 0] = gain / mot.inductance
            else:
                vd, pole = ii + 1, mot.drive_pole_rad_s
                A[ii, vd] = 1.0 / mot.inductance
                A[vd, vd] = -pole
                B[vd, 0] = gain * pole
        if not (np.isfinite(A).all() and np.isfinite(B).all()):
            raise ModelError(f"parameter set {params.name!r}: the state matrix overflows (an inertia or inductance "
                             f"too small for its stiffness, damping or gains: inertias {list(params.inertias)}"
                             + ("" if mot is None else f", inductance {mot.inductance!r}") + ")")
        # Outputs: positions, velocities, accelerations, current, torque.
        Cy = np.zeros((3 * m + 2, n))
        Dy = np.zeros((3 * m + 2, 1))
        Cy[:2 * m, :2 * m] = np.eye(2 * m)
        Cy[2 * m:3 * m] = A[m:2 * m]
        Dy[2 * m:3 * m] = B[m:2 * m]
        if mot is not None:
            Cy[3 * m, 2 * m] = 1.0
        Cy[3 * m + 1] = torque_row
        Dy[3 * m + 1, 0] = torque_d
        self.A, self.B, self.C, self.D = A, B, Cy, Dy
        self.J, self.Cmat, self.K = J, C, K
        self.has_current = mot is not None
        self.output_names = (
            [f"position[{i}]" for i in range(m)] + [f"velocity[{i}]" for i in range(m)]
            + [f"acceleration[{i}]" for i in range(m)] + ["current", "torque"]
        )

    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    def output_index(self, output: str | int) -> int:
        if isinstance(output, (int, np.integer)):
            output = f"position[{int(output)}]"
        try:
            return self.output_names.index(output)
        except ValueError:
            raise ModelError(f"unknown output {output!r}; outputs: {self.output_names}") from None

    def ss(self, output: str | int | None = None) -> control.StateSpace:
        """Continuous state space; all outputs, or the one named."""
        import control
        if output is None:
            return control.ss(self.A, self.B, self.C, self.D)
        i = self.output_index(output)
        return control.ss(self.A, self.B, self.C[i:i + 1], self.D[i:i + 1])

    def tf(self, output: str | int = 0) -> control.TransferFunction:
        """Transfer function from the input to one output, denominator monic.

        Coefficients whose term at the spectral radius is below 1e-10 of the
        largest term are rounding noise (e.g. of the double integrator) and are
        set to exactly zero.
        """
        import control
        i = self.output_index(output)
        num, den = _ss2tf(self.A, self.B[:, 0], self.C[i], float(self.D[i, 0]))
        return control.tf(num, den)

    def frequency_response(self, w_rad_s: ArrayLike, output: str | int = 0) -> np.ndarray:
        """Complex response at s = j w (continuous time)."""
        i = self.output_index(output)
        w = np.atleast_1d(np.asarray(w_rad_s, float))
        return lti.response(self.A, self.B[:, 0], self.C[i], self.D[i, 0], 1j * w)

    @functools.lru_cache(maxsize=512)  # noqa: B019 - models are few and long-lived; the cache is the point
    def discretize(self, dt_s: float) -> Discrete:
        """Exact ZOH discretization at period dt_s (matrix exponential)."""
        import scipy.linalg
        if not (dt_s > 0 and np.isfinite(dt_s)):
            raise ModelError(f"dt_s must be > 0 and finite, got {dt_s!r}")
        n = self.n_states
        M = np.zeros((n + 1, n + 1))
        M[:n, :n], M[:n, n:] = self.A, self.B
        E = scipy.linalg.expm(M * dt_s)
        return Discrete(E[:n, :n].copy(), E[:n, n].copy(), float(dt_s))

    @property
    def delay_s(self) -> float:
        """Pure input delay of the parameter set, s (0: none)."""
        return float(self.params.delay_s)

    @functools.lru_cache(maxsize=512)  # noqa: B019 - shared by every model: a tuning's few hundred plants fit
    def sampled(self, dt_s: float) -> Sampled:
        """The plant as a sampled loop drives it: the command u[k] answering sample k is held
        over [t_k + tau, t_{k+1} + tau), tau = ``delay_s`` = d dt + f (0 <= f < dt). Over one
        period the plant sees u[k-d-1] for f and u[k-d] for dt - f, so with the ZOH blocks of
        :meth:`discretize` (Phi(h), Gamma(h))

            x[k+1] = Phi(dt) x[k] + Phi(dt - f) Gamma(f) u[k-d-1] + Gamma(dt - f) u[k-d]

        (the modified z-transform, exact for any delay), the past commands kept as states.
        Without a delay this is just (Ad, Bd, C, D)."""
        full = self.discretize(dt_s)
        n, tau = self.n_states, self.delay_s
        d = int(math.floor(tau / dt_s + 1e-9))
        f = tau - d * dt_s
        if f <= 1e-9 * dt_s:
            f, b_now, b_prev = 0.0, full.Bd, np.zeros(n)
        else:
            late, early = self.discretize(dt_s - f), self.discretize(f)
            b_now, b_prev = late.Bd, late.Ad @ early.Bd
        q = d + (1 if f else 0)                    # past commands held as states
        A = np.zeros((n + q, n + q))
        B = np.zeros(n + q)
        A[:n, :n] = full.Ad
        if d == 0:
            B[:n] = b_now
        else:
            A[:n, n + d - 1] = b_now
        if f:
            A[:n, n + d] = b_prev
        if q:
            B[n] = 1.0
            A[n + 1:, n:n + q - 1] = np.eye(q - 1)
        C = np.zeros((self.C.shape[0], n + q))
        C[:, :n] = self.C
        D = self.D[:, 0].copy()
        if q:                                      # feedthrough (accelerations, torque) of the applied command
            C[:, n + q - 1] += D
            D[:] = 0.0
        return Sampled(A, B, C, D, float(dt_s), n)

    def modal_frequencies_rad_s(self) -> np.ndarray:
        """Undamped natural frequencies sqrt(eig(J^-1 K)), ascending (0 = rigid-body mode)."""
        lam = np.linalg.eigvals(np.linalg.solve(self.J, self.K)).real
        out: np.ndarray = np.sqrt(np.clip(np.sort(lam), 0.0, None))
        return out

    # --- two-inertia figures (docs/model.md) ----------------------------------
    def _two(self) -> tuple[float, float, float]:
        if self.params.m != 2:
            raise ModelError("w_ar, w_r, peak and dip are defined for m = 2")
        Ja, Jl = self.params.inertias
        return Ja, Jl, self.params.stiffness[0]

    @property
    def w_ar_rad_s(self) -> float:
        Ja, Jl, Kc = self._two()
        return float(np.sqrt(Kc / Jl))

    @property
    def w_r_rad_s(self) -> float:
        Ja, Jl, Kc = self._two()
        return float(np.sqrt(Kc * (Ja + Jl) / (Ja * Jl)))

    @property
    def gain_separation_db(self) -> float:
        return float(40.0 * np.log10(self.w_r_rad_s / self.w_ar_rad_s))

    def gain_db(self, w_rad_s: ArrayLike, output: str | int = 0) -> np.ndarray:
        out: np.ndarray = 20.0 * np.log10(np.abs(self.frequency_response(w_rad_s, output)))
        return out

    def peak_dip(self, output: str | int = 0) -> dict[str, float]:
        """Actuator-response peak near w_r and dip near w_ar (local extrema, dB)."""
        import scipy.optimize
        wr, war = self.w_r_rad_s, self.w_ar_rad_s
        def g(w: float) -> float:
            return float(self.gain_db(w, output)[0])
        pk = scipy.optimize.minimize_scalar(lambda w: -g(w), bounds=(0.9 * wr, 1.1 * wr), method="bounded",
                                            options={"xatol": 1e-9 * wr})
        dp = scipy.optimize.minimize_scalar(g, bounds=(0.9 * war, 1.1 * war), method="bounded",
                                            options={"xatol": 1e-9 * war})
        return {"peak_db": -pk.fun, "peak_w_rad_s": float(pk.x), "dip_db": dp.fun, "dip_w_rad_s": float(dp.x),
                "peak_to_dip_db": -pk.fun - dp.fun}


def _clean(c: np.ndarray, w0: float) -> np.ndarray:
    """Zero the coefficients that are rounding noise: those whose term |c_k| w0^k is
    below 1e-10 of the largest term, with w0 the system's spectral radius (so the
    judgement is scale-aware: a 1e12 coefficient beside a monic s^n is not noise)."""
    c = np.real_if_close(np.asarray(c, float))
    n = c.size - 1
    w0 = w0 if w0 > 0 else 1.0
    with np.errstate(over="ignore"):
        terms = np.abs(c) * w0 ** np.arange(n, -1, -1, dtype=float)
    scale = np.max(terms) if c.size else 0.0
    c = np.where(terms < 1e-10 * scale, 0.0, c)
    nz = np.flatnonzero(c)
    return c[nz[0]:] if nz.size else np.zeros(1)


def _ss2tf(A: np.ndarray, b: np.ndarray, c: np.ndarray, d: float) -> tuple[np.ndarray, np.ndarray]:
    """SISO transfer function by the determinant identity
    num(s) = det(sI - A + b c) - det(sI - A) + d det(sI - A), den = det(sI - A)."""
    den = np.poly(A).real
    num = np.poly(A - np.outer(b, c)).real - den + d * den
    w0 = float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 1.0
    return _clean(num, w0), _clean(den, w0)
