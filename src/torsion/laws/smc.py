"""Sliding-mode control (Slotine; thesis Eq. 38-56; docs/laws.md) with a boundary layer.

Model th'' = b T - R th', b = 1/J, R = B/J, J in [j_min, j_max]:

    b_hat = sqrt(b_min b_max)      beta = sqrt(b_max / b_min)
    R_ave = (R_max + R_min)/2      R_x = |R_max - R_min|
    f_hat = -R_ave th'             F = R_x |th'|
    s     = x~' + lambda x~        (x~ = th_a - x_d)
    u_hat = b_hat^-1 (x_d'' - f_hat - lambda x~')
    Q     = b_hat^-1 beta (eta + F) + (beta - 1) |u_hat|
    u     = u_hat - Q sat(s / phi)

eta + F, not the thesis' printed eta - F: the sliding condition
s s' <= -eta |s| must hold for the worst model error |f - f_hat| <= F, so
the switching gain has to grow with F (Slotine & Li, Eq. 7.19-7.21). With
B = 0 (lofaro2008) F = 0 and the two coincide.

Sampled-data form (the law is given dt each step; exact in the limit
dt -> 0, where it is the law above):

* lambda_d = (2/dt) tanh(lambda dt / 2) replaces lambda: with a held torque
  the sampled surface s_k = 0 then makes x~ decay by exactly e^(-lambda dt)
  per sample, as the continuous surface does. (lambda = 30000 at 10 kHz has
  lambda dt = 3; the bare continuous law is then unstable: its velocity
  gain alone moves the actuator by 4.7x its velocity error per sample.)
* the lambda and switching terms are divided by 1 + lambda_d dt / 2, the
  one-step ZOH prediction of s under the nominal model;
* the boundary layer is at least what the switching term moves s in one
  sample divided by ``reach_fraction`` (phi_eff = max(phi, dt b_hat Q / g)),
  where g is chosen per dt to minimize the worst-case spectral radius of the
  sampled loop over b in [b_min, b_max]; phi_eff is reported in ``diagnostics``.

Inside the boundary layer the tracking error is bounded by phi_eff / lambda_d.

Small-signal linearization (:meth:`SMCLaw.linearized`): inside the boundary layer
sat(s/phi_eff) = s/phi_eff, and as the signals go to zero Q -> Q0 = b_hat^-1 beta eta
(|u_hat| -> 0, F -> 0), so the sampled law becomes the static linear law

    u = ff + ((u_hat - ff) - (Q0 / phi_eff) s) / (1 + lambda_d dt / 2)

whose sampled closed loop (torsion.laws.closed_loop) is the predicted closed loop of a
small-amplitude sweep. At a finite amplitude the (beta - 1) |u_hat| term of Q adds
switching gain that this prediction leaves out (at the main job's 0.01 rad on lofaro2008:
0.25 dB of the TR dip at 141 rad/s).
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from torsion.errors import LawError
from torsion.laws.base import KIND_SMC, KernelLaw, Law, LawLTI, LinearLaw, check_dt, check_gain, check_mode, static_lti


@dataclasses.dataclass(frozen=True)
class SampledSMC:
    dt_s: float
    lambda_d: float
    predict: float            # 1 + lambda_d dt / 2
    reach_fraction: float     # g
    worst_radius: float       # of the sampled linear loop over b in [b_min, b_max]


def _radius(g: float, rho: float, L: float) -> float:
    den = 1 + L / 2
    A = np.array([[1 - rho * 0.5 * g * L / den, 1 - rho * 0.5 * (L + g) / den],
                  [-rho * g * L / den, 1 - rho * (L + g) / den]])
    return float(max(abs(np.linalg.eigvals(A))))


def smc_update(par: Any, v: Any, diag: np.ndarray) -> float:
    """One sample of the sampled SMC (the module docstring), the one formula the class below runs per
    message and the compiled sample loop (:mod:`torsion.kernel`) per stretch.

    ``par`` = :meth:`SMCLaw.parameters` (j_hat, beta, eta, R_ave, R_x, phi, lambda_d, the
    prediction 1 + lambda_d dt / 2, the reach fraction g, dt); ``v`` = (x_d, x_d', x_d'', th_a,
    th_a'); writes s, phi_eff, u_hat, Q and the error r - th_a into ``diag``; returns the torque."""
    j_hat, beta, eta, r_ave, r_x, phi = par[0], par[1], par[2], par[3], par[4], par[5]
    lambda_d, predict, reach, dt = par[6], par[7], par[8], par[9]
    xd, vd, ad, th, om = v[0], v[1], v[2], v[3], v[4]
    e, ev = th - xd, om - vd
    s = ev + lambda_d * e
    f_hat = -r_ave * om
    F = r_x * abs(om)
    u_hat = j_hat * (ad - f_hat - lambda_d * ev)
    Q = j_hat * beta * (eta + F) + (beta - 1.0) * abs(u_hat)
    phi_eff = max(phi, dt * Q / j_hat / reach)
    sat = max(-1.0, min(1.0, s / phi_eff))
    ff = j_hat * (ad - f_hat)
    u: float = ff + ((u_hat - ff) - Q * sat) / predict
    diag[0], diag[1], diag[2], diag[3], diag[4] = s, phi_eff, u_hat, Q, -e
    return u


class SMCLaw(Law):
    name = "smc"

    def __init__(self, j_min: float, j_max: float, eta: float = 0.3, lam: float = 30000.0, phi: float = 1.0,
                 damping: float = 0.0, mode: str = "torque") -> None:
        self.j_min = check_gain(j_min, "j_min", positive=True)
        self.j_max = check_gain(j_max, "j_max", positive=True)
        if self.j_max < self.j_min:
            raise LawError(f"j_max ({j_max}) must be >= j_min ({j_min})")
        self.eta = check_gain(eta, "eta", nonneg=True)
        self.lam = check_gain(lam, "lambda", positive=True)
        self.phi = check_gain(phi, "phi", positive=True)
        self.damping = check_gain(damping, "damping", nonneg=True)
        self.mode = check_mode(mode, ("torque",))
        self.needs = ("reference.position", "reference.velocity", "reference.acceleration",
                      "position[0]", "velocity[0]")
        self.j_hat = math.sqrt(self.j_min * self.j_max)          # b_hat^-1
        self.beta = math.sqrt(self.j_max / self.j_min)
        r_min, r_max = self.damping / self.j_max, self.damping / self.j_min
        self.r_ave, self.r_x = 0.5 * (r_max + r_min), abs(r_max - r_min)
        self._cache: dict[float, SampledSMC] = {}
        self._par: dict[float, list[float]] = {}
        self.reset()

    #: what :attr:`diag` holds, in order
    DIAGNOSTICS = ("s", "phi_eff", "u_hat", "Q", "error_rad")

    def reset(self) -> None:
        self.diag = np.array([0.0, self.phi, 0.0, 0.0, 0.0])

    @property
    def diagnostics(self) -> dict[str, float]:
        """The last sample's s, phi_eff, u_hat, Q and error (rad) by name (a view of :attr:`diag`,
        which :func:`smc_update` writes each sample)."""
        return dict(zip(self.DIAGNOSTICS, self.diag.tolist()))

    def sampled(self, dt_s: float) -> SampledSMC:
        dt = check_dt(dt_s)
        got = self._cache.get(dt)
        if got is None:
            L = 2.0 * math.tanh(self.lam * dt / 2.0)
            rhos = np.linspace(1.0 / self.beta, self.beta, 25)
            best = (math.inf, 0.0)
            for g in np.linspace(0.01, 1.0, 100):
                worst = max(_radius(g, r, L) for r in rhos)
                best = min(best, (worst, float(g)))
            if best[0] >= 1.0:
                raise LawError(f"SMC cannot be sampled stably at dt {dt:g} s: lambda {self.lam:g} with J in "
                               f"[{self.j_min:g}, {self.j_max:g}] (beta {self.beta:.3g}) has worst-case spectral "
                               f"radius {best[0]:.3g} >= 1; shorten dt or narrow the J bounds")
            got = self._cache[dt] = SampledSMC(dt, L / dt, 1.0 + L / 2.0, best[1], best[0])
        return got

    def parameters(self, dt_s: float) -> list[float]:
        """The parameter list of :func:`smc_update` at dt_s."""
        got = self._par.get(dt_s)
        if got is None:
            sd = self.sampled(dt_s)
            got = self._par[dt_s] = [self.j_hat, self.beta, self.eta, self.r_ave, self.r_x, self.phi, sd.lambda_d,
                                     sd.predict, sd.reach_fraction, float(dt_s)]
        return got

    def _step(self, v: np.ndarray, dt_s: float) -> float:
        return smc_update(self._par.get(dt_s) or self.parameters(dt_s), v.tolist(), self.diag)

    def kernel(self, dt_s: float) -> KernelLaw:
        """The law at dt_s for the compiled sample loop (no state; its diagnostics array is the law's)."""
        return KernelLaw(KIND_SMC, np.array(self.parameters(check_dt(dt_s))), np.zeros(0), self.diag, self.needs)

    def linearized(self) -> SMCSmallSignal:
        """The law inside its boundary layer, as the signals go to zero (see the module docstring)."""
        return SMCSmallSignal(self)


class SMCSmallSignal(LinearLaw):
    """Static linear law: :class:`SMCLaw` with sat(s/phi_eff) = s/phi_eff and Q = Q0 = b_hat^-1 beta eta."""

    name = "smc (small-signal, boundary layer)"
    mode = "torque"

    def __init__(self, law: SMCLaw) -> None:
        super().__init__()
        self.smc = law
        self.needs = law.needs

    def _design(self, dt_s: float) -> LawLTI:
        law, sd = self.smc, self.smc.sampled(dt_s)
        q0 = law.j_hat * law.beta * law.eta
        k = q0 / max(law.phi, dt_s * q0 / law.j_hat / sd.reach_fraction)
        L, P, jh = sd.lambda_d, sd.predict, law.j_hat
        # u = jh (x_d'' + R_ave th') + (-jh L (th' - x_d') - k ((th' - x_d') + L (th - x_d))) / P
        return static_lti({"reference.position": k * L / P, "reference.velocity": (jh * L + k) / P,
                           "reference.acceleration": jh, "position[0]": -k * L / P,
                           "velocity[0]": jh * law.r_ave - (jh * L + k) / P}, dt_s)
