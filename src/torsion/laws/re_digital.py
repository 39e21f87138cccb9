"""Digital resonance equalization: the continuous RE loop (torsion.laws.re) matched at the loop's period.

What it matches. The continuous RE, V = input_gain v_in - velocity_gain th_a' -
current_gain i, equalizes TR through where it puts the loop's poles p_i (the
rigid-body integrator, the torsional pair pulled onto the anti-resonance
zeros, a fast electromechanical pair: 7.9 krad/s, damping 0.014 with the
thesis gains); state feedback does not move the plant's zeros, so its closed
loop is th_a/v_in = input_gain n(s) / prod(s - p_i), n the plant's own numerator.

How. Full state feedback on the exact ZOH model of the plant at the period T
the law runs at (python-control ``c2d``), optionally with a one-sample
computation delay (the command computed from sample k acts from t_k+1) and the
drive's lag pole:

    u_k = N v_in,k - K x_k      x = chain twists, velocities, motor current (, drive lag) (, u_k-1)

K by pole placement (python-control ``place``, i.e. scipy's ``place_poles``)
so that the sampled loop's poles are z_i = exp(p_i T), the continuous loop's
poles mapped exactly; N so that the low-frequency gain v_in -> th_a' equals the
continuous loop's. The sampled loop is then N n_d(z) / prod(z - e^(p_i T)) with
n_d the ZOH plant numerator (zeros ~ e^(z_i T)): the continuous response in the
TR band, up to the hold's half-sample delay. The rigid-body pole stays at z = 1
(the design uses relative angles only: it is a rate loop, as RE is).

Robustness: the torsional pair is matched with the continuous loop's damping (~0.006), so it
cancels the lightly damped anti-resonance zeros; the continuous RE does that robustly with a
high loop gain, a slow digital loop only by model: at a 4 ms period a 10 % error in the delay
brings back 10-20 dB of TR. ``min_damping`` raises the matched poles' damping ratio (e.g. 0.1:
robust to +-50 % of delay, at the price of a shallower equalization).

Poles out of reach at T: a continuous pole with |p| T > ``REACH_RAD`` (the fast
pair once T > 0.13 ms), and the states the continuous RE does not have (drive
lag, delay), are placed on the real axis at z = exp(-REACH_RAD (1 + j/2)), j =
0, 1, ...: about a sample's time constant, fast without deadbeat gains. Then the
equalization is only as good as the rate allows (``Design.matched`` says which
poles are the continuous loop's).

The law needs the full state: measured (``observer: off``: positions,
velocities, motor current from the State) or estimated from the encoder angles
and the applied command by the Kalman current estimator of
:mod:`torsion.laws.observer` (``observer: on``; ``auto``: when the State says
``current_measured: false``, as on the rig). With the observer the law is still
linear (the estimator is part of its state), so ``lti(dt)`` and
:mod:`torsion.laws.closed_loop` give its sampled closed loop.
"""
from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from numpy.typing import ArrayLike

from torsion import lti

if TYPE_CHECKING:
    pass  # imported where used: python-control's import is ~2 s of CPU, the nodes' start-up
from torsion import params as params_mod
from torsion.errors import LawError
from torsion.laws.base import LawLTI, LinearLaw, check_dt, check_gain, check_mode
from torsion.laws.observer import CurrentEstimator, kalman_estimator
from torsion.laws.re import RELaw
from torsion.model import ChainModel
from torsion.params import DriveParams, Motor
from torsion.rig.encoder import RIG_RESOLUTION_RAD

#: a continuous pole p is matched as exp(p T) while |p| T <= REACH_RAD
REACH_RAD = 1.0
OBSERVER_MODES = ("auto", "on", "off")


@dataclasses.dataclass(frozen=True)
class Design:
    """The digital RE at one period: u_k = N v_in,k - K xi_k, xi = [plant state, past commands].

    ``plant`` = (A, B, n_x) of :meth:`torsion.model.ChainModel.sampled`: the ZOH model with the
    command acting ``delay_s`` after its sample; the past commands u_k-1.. are the law's own."""

    dt_s: float
    delay_s: float
    model: ChainModel              # design model (input voltage or duty, drive lag if any)
    plant: tuple[Any, ...]                   # (A, B, n_x) on xi
    K: np.ndarray                  # gains on xi
    N: float                       # input gain, command units per unit v_in
    reference_poles_s: np.ndarray  # continuous RE loop poles (rigid body dropped), 1/s
    target_poles_z: np.ndarray     # what was placed (reduced coordinates: rigid body excluded)
    matched: np.ndarray            # per target: True = exp(p T) of a continuous pole

    @property
    def A_cl(self) -> np.ndarray:
        A, B, _ = self.plant
        a_cl: np.ndarray = A - B @ self.K[None, :]
        return a_cl

    @property
    def poles_z(self) -> np.ndarray:
        z: np.ndarray = np.linalg.eigvals(self.A_cl)
        return z

    @property
    def stable(self) -> bool:
        """Every pole inside the unit circle except the rate loop's integrator at z = 1."""
        z = np.sort(np.abs(self.poles_z))[::-1]
        return bool(abs(z[0] - 1.0) < 1e-9 and z[1] < 1.0 - 1e-12)

    def response(self, w_rad_s: ArrayLike, output: str = "position[0]") -> np.ndarray:
        """Sampled closed loop v_in -> output at z = exp(j w T) (the design's own prediction)."""
        i = self.model.output_index(output)
        A, B = self.A_cl, self.plant[1][:, 0] * self.N
        c = np.concatenate([self.model.C[i], np.zeros(A.shape[0] - self.model.n_states)])
        return lti.response(A, B, c, 0.0, lti.unit_circle(w_rad_s, self.dt_s))


def _reduction(model: ChainModel, extra: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """P, Q with x_r = P x (angles relative to inertia 0, velocities, electrics, then ``extra``
    states kept as they are) and A = A Q P for the chain's A."""
    m, n = model.params.m, model.n_states
    P = np.zeros((n - 1 + extra, n + extra))
    Q = np.zeros((n + extra, n - 1 + extra))
    for i in range(1, m):
        P[i - 1, i], P[i - 1, 0], Q[i, i - 1] = 1.0, -1.0, 1.0
    P[m - 1:, m:] = np.eye(n - m + extra)
    Q[m:, m - 1:] = np.eye(n - m + extra)
    common = np.zeros(n)
    common[:m] = 1.0
    if np.max(np.abs(model.A @ common)) > 1e-9 * max(1.0, np.max(np.abs(model.A))):
        raise LawError("digital RE: the chain has stiffness to ground; the rate-loop design needs a free rigid body")
    return P, Q


def reference_loop_poles(params: DriveParams, velocity_gain: float = 20.0, current_gain: float = -0.2,
                         input_gain: float = 200.0) -> np.ndarray:
    """Poles (1/s) of the continuous RE loop on the voltage-driven chain without the drive lag,
    the rigid-body pole dropped, sorted by magnitude."""
    from torsion.laws.closed_loop import continuous_loop_matrix
    A, _ = continuous_loop_matrix(_voltage_model(params), RELaw(velocity_gain, current_gain, input_gain))
    p = np.linalg.eigvals(A)
    p = p[np.argsort(np.abs(p))]
    if abs(p[0]) > 1e-6 * max(1.0, abs(p[-1])):
        raise LawError(f"digital RE: the continuous RE loop has no rigid-body pole at 0 (smallest {p[0]:.3g})")
    if np.max(p[1:].real) >= 0:
        raise LawError("digital RE: the continuous RE loop it should match is unstable on this plant")
    return p[1:]


def _voltage_model(params: DriveParams) -> ChainModel:
    motor = cast(Motor, params.motor)  # the voltage model needs the motor electrics
    return ChainModel(params.with_motor(dataclasses.replace(motor, drive_pole_rad_s=None)), "voltage")


def _damped(p: np.ndarray, zeta: float) -> np.ndarray:
    """The poles with their damping ratio raised to at least zeta (natural frequency kept)."""
    out = []
    for q in p:
        wn = abs(q)
        if q.imag != 0 and -q.real / wn < zeta:
            q = complex(-zeta * wn, math.copysign(wn * math.sqrt(1.0 - zeta * zeta), q.imag))
        out.append(q)
    return np.array(out)


def design(params: DriveParams, dt_s: float, *, input: str = "voltage", velocity_gain: float = 20.0,
           current_gain: float = -0.2, input_gain: float = 200.0, min_damping: float = 0.0) -> Design:
    """The digital RE for ``params`` at period dt_s (see the module docstring); the parameter
    set's ``delay_s`` (the command acting that long after its sample) is designed for.
    ``min_damping`` > 0 raises the damping ratio of the matched poles to at least that (a robust
    variant for slow, jittery loops; 0 = the continuous RE's own poles)."""
    import control
    dt = check_dt(dt_s)
    if params.motor is None:
        raise LawError("digital RE needs a parameter set with motor electrics ('motor' key)")
    if not (0.0 <= min_damping < 1.0):
        raise LawError(f"min_damping must be in [0, 1), got {min_damping!r}")
    model = ChainModel(params, input)
    m = params.m
    pc = _damped(reference_loop_poles(params, velocity_gain, current_gain, input_gain), min_damping)
    smp = model.sampled(dt)
    A, B, n_x = smp.A, smp.B.reshape(-1, 1), smp.n_plant
    P, Q = _reduction(model, A.shape[0] - n_x)
    Ad, Bd = P @ A @ Q, P @ B
    reach = np.abs(pc) * dt <= REACH_RAD
    targets = list(np.exp(pc[reach] * dt))
    n_free = Ad.shape[0] - len(targets)
    targets += [math.exp(-REACH_RAD * (1.0 + 0.5 * j)) for j in range(n_free)]
    matched = np.array([True] * int(reach.sum()) + [False] * n_free)
    target = np.array(targets)
    Kr = np.asarray(control.place(Ad, Bd, target))[0]
    # N: the low-frequency gain v_in -> th_a' of the continuous RE loop on the same chain
    volt = _voltage_model(params)
    Pv, Qv = _reduction(volt)
    Kc = np.zeros(volt.n_states)
    Kc[m], Kc[2 * m] = velocity_gain, current_gain
    Arv, Brv = Pv @ volt.A @ Qv, Pv @ volt.B
    g_c = input_gain * lti.state_response(Arv - Brv @ (Kc @ Qv)[None, :], Brv[:, 0], 0.0)[0, m - 1].real  # s = 0
    g_d = lti.state_response(Ad - Bd @ Kr[None, :], Bd[:, 0], 1.0)[0, m - 1].real                       # z = 1
    # back to xi: no weight on the common angle (K = Kr P)
    return Design(dt, float(params.delay_s), model, (A, B, n_x), Kr @ P, float(g_c / g_d), pc, target, matched)


class REDigitalLaw(LinearLaw):
    """Digital RE (see the module docstring); ``lti(dt)`` designs for period dt (or ``period_s``)."""

    name = "re_digital"

    def __init__(self, params: DriveParams | str = "lofaro2008", *, mode: str = "voltage", delay_s: float = 0.0,
                 period_s: float = 0.0, observer: str = "auto", velocity_gain: float = 20.0,
                 current_gain: float = -0.2, input_gain: float = 200.0, kp: float = 0.0,
                 encoder_resolution_rad: tuple[float, ...] = RIG_RESOLUTION_RAD, observer_input_noise: float = 0.01,
                 observer_torque_noise: float = 0.01, drive_pole_rad_s: float = 0.0,
                 min_damping: float = 0.0) -> None:
        super().__init__()
        p = params_mod.load(params) if isinstance(params, str) else params
        if p.motor is None:
            raise LawError("digital RE needs a parameter set with motor electrics ('motor' key)")
        if check_gain(drive_pole_rad_s, "drive_pole_rad_s", nonneg=True) > 0:
            p = p.with_motor(dataclasses.replace(p.motor, drive_pole_rad_s=float(drive_pole_rad_s)))
        if check_gain(delay_s, "delay_s", nonneg=True) > 0:
            p = p.replace(delay_s=float(delay_s))
        self.params = p
        self.mode = check_mode(mode, ("voltage", "duty"))
        self.delay_s = p.delay_s
        self.period_s = check_gain(period_s, "period_s", nonneg=True)
        if observer not in OBSERVER_MODES:
            raise LawError(f"parameter 'observer' must be one of {OBSERVER_MODES}, got {observer!r}")
        self.observer = observer
        self.gains = (check_gain(velocity_gain, "velocity_gain"), check_gain(current_gain, "current_gain"),
                      check_gain(input_gain, "input_gain"))
        self.kp = check_gain(kp, "kp", nonneg=True)
        self.min_damping = check_gain(min_damping, "min_damping", nonneg=True)
        if self.min_damping >= 1.0:
            raise LawError(f"parameter 'min_damping' must be < 1, got {min_damping!r}")
        self.resolution = tuple(check_gain(r, "encoder_resolution_rad", positive=True)
                                for r in encoder_resolution_rad)
        if len(self.resolution) != p.m:
            raise LawError(f"parameter 'encoder_resolution_rad' needs {p.m} values (one per inertia), "
                           f"got {len(self.resolution)}")
        self.noise = (check_gain(observer_input_noise, "observer_input_noise", nonneg=True),
                      check_gain(observer_torque_noise, "observer_torque_noise", nonneg=True))
        self.has_drive_lag = cast(Motor, p.motor).drive_pole_rad_s is not None  # RE needs the motor
        if self.has_drive_lag and observer == "off":
            raise LawError("digital RE with a drive lag pole needs the observer (the lag's state is not measured): "
                           "set observer to auto or on")
        self.estimating = observer == "on" or self.has_drive_lag
        self._set_needs()
        self._u_last = 0.0
        self._applied_col = np.zeros(0)

    # --- which signals -------------------------------------------------------------
    def _set_needs(self) -> None:
        m = self.params.m
        pos = tuple(f"position[{i}]" for i in range(m))
        extra = () if self.estimating else tuple(f"velocity[{i}]" for i in range(m)) + ("current",)
        self.needs = ("reference.position",) + pos + extra

    def sensors(self, current_measured: bool) -> None:
        """Told by the supervisor what the State carries: ``auto`` estimates when there is no current."""
        want = self.observer == "on" or self.has_drive_lag or (self.observer == "auto" and not current_measured)
        if want != self.estimating:
            self.estimating = want
            self._cache.clear()
            self._packed.clear()
            self._set_needs()
            self.reset()

    # --- design ----------------------------------------------------------------------
    def lti(self, dt_s: float) -> LawLTI:
        """The law at period dt_s; with ``period_s`` set, the one design at that period whatever dt
        the State says (the rig's measured dt_s changes every sample)."""
        return super().lti(self.period_s or dt_s)

    def design(self, dt_s: float) -> Design:
        T = self.period_s or check_dt(dt_s)
        return design(self.params, T, input=self.mode, velocity_gain=self.gains[0], current_gain=self.gains[1],
                      input_gain=self.gains[2], min_damping=self.min_damping)

    def estimator(self, dt_s: float) -> CurrentEstimator:
        T = self.period_s or check_dt(dt_s)
        return kalman_estimator(ChainModel(self.params.replace(delay_s=0.0), self.mode), T,
                                measured=range(self.params.m),
                                resolution_rad=self.resolution, input_noise=self.noise[0],
                                torque_noise=self.noise[1])

    def _design(self, dt_s: float) -> LawLTI:
        """The law as u = C s + D v, s+ = A s + B v over v = needs (r first), s its state:

        measured:  s = past commands p;      u = N r - Kx x - Kp p,  p+ = App p + Bp u
        observer:  s = [xbar, p];  xhat = (I - M C) xbar + M y,  u = N r - Kx xhat - Kp p,
                   xbar+ = Axx xhat + Axp p + Bx u,  p+ = App p + Bp u
        (A, B of the delayed ZOH plant split at n_x; App, Bp shift the past commands.)"""
        d = self.design(dt_s)
        A, B, n = d.plant
        Axx, Axp, App = A[:n, :n], A[:n, n:], A[n:, n:]
        Bx, Bp = B[:n, 0], B[n:, 0]
        Kx, Kp = d.K[:n], d.K[n:]
        N = d.N * (self.kp or 1.0)
        npast = App.shape[0]
        if not self.estimating:
            # v = [r, x]: the measured state in model order (positions, velocities, current)
            Cu = -Kp[None, :]
            Du = np.concatenate([[N], -Kx])[None, :]
            As = App + np.outer(Bp, -Kp)
            Bs = np.outer(Bp, Du[0])
            self._applied_col = Bp.copy()
            return self._with_kp(LawLTI(As, Bs, Cu, Du, self.needs, dt_s))
        e = self.estimator(dt_s)
        M, C = e.M, e.C
        ny = C.shape[0]
        IMC = np.eye(n) - M @ C
        # u = cx xbar + cp p + cy y + N r
        cx, cp, cy = -Kx @ IMC, -Kp, -Kx @ M
        ns = n + npast
        As = np.zeros((ns, ns))
        Bs = np.zeros((ns, 1 + ny))
        As[:n, :n] = Axx @ IMC + np.outer(Bx, cx)
        As[:n, n:] = Axp + np.outer(Bx, cp)
        Bs[:n, 0] = Bx * N
        Bs[:n, 1:] = Axx @ M + np.outer(Bx, cy)
        As[n:, :n] = np.outer(Bp, cx)
        As[n:, n:] = App + np.outer(Bp, cp)
        Bs[n:, 0] = Bp * N
        Bs[n:, 1:] = np.outer(Bp, cy)
        Cu = np.concatenate([cx, cp])[None, :]
        Du = np.concatenate([[N], cy])[None, :]
        self._applied_col = np.concatenate([Bx, Bp])
        return self._with_kp(LawLTI(As, Bs, Cu, Du, self.needs, dt_s))

    def _with_kp(self, sys: LawLTI) -> LawLTI:
        """An outer position loop v_in = kp (r - th_a): the r column carries kp N; -kp N goes onto th_a."""
        if not self.kp:
            return sys
        i_r, i_p = self.needs.index("reference.position"), self.needs.index("position[0]")
        B, D = sys.B.copy(), sys.D.copy()
        B[:, i_p] -= B[:, i_r]
        D[:, i_p] -= D[:, i_r]
        return LawLTI(sys.A, B, sys.C, D, sys.inputs, sys.dt_s)

    # --- running ------------------------------------------------------------------------
    def _step(self, v: np.ndarray, dt_s: float) -> float:
        u = super()._step(v, dt_s)
        self._u_last = u
        return u

    def applied(self, u_applied: float) -> None:
        """The command actually applied (after the supervisor's limit): the estimator and the
        past-command state continue with it instead of the computed one."""
        if self._x is None or not math.isfinite(u_applied):
            return
        du = float(u_applied) - self._u_last
        n = self._applied_col.shape[0]
        if du and 2 * n == self._x.shape[0]:      # the state, then lti_update's scratch
            self._x[:n] += self._applied_col * du
            self._u_last = float(u_applied)


__all__ = ["Design", "REDigitalLaw", "REACH_RAD", "design", "reference_loop_poles"]
