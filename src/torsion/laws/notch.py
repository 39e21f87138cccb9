"""P + notch on the actuator angle (thesis Appendix D):

    u = N(z) [kp (r - th_a) + kd (r' - th_a')]

N is the second-order notch of :func:`torsion.laws._filters.notch` centred on
w0 (default: the plant's w_r) with width +-4 %: the pole damping ratio is
0.04, so the -3 dB band is w0 (1 -+ 0.04) to first order. Tustin prewarped
at w0, redesigned for each period it is stepped at, or designed once at
``period_s`` when that is set (a host whose sample time jitters, the rig: a
stall must not move the design, let alone put Nyquist below the notch).
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from torsion import lti
from torsion.errors import LawError
from torsion.laws import _filters
from torsion.laws.base import LawLTI, LinearLaw, check_gain, check_mode, series

if TYPE_CHECKING:
    from torsion.model import ChainModel


class NotchLaw(LinearLaw):
    name = "notch"

    def __init__(self, kp: float, w0_rad_s: float, width: float = 0.04, depth: float = 0.0,
                 mode: str = "torque", kd: float = 0.0, period_s: float = 0.0) -> None:
        super().__init__()
        self.kp = check_gain(kp, "kp")
        self.w0_rad_s = check_gain(w0_rad_s, "notch_w_rad_s", positive=True)
        self.width = check_gain(width, "notch_width", positive=True)
        self.depth = check_gain(depth, "notch_depth", nonneg=True)
        self.mode = check_mode(mode)
        self.kd = check_gain(kd, "kd")
        self.needs = ("reference.position", "position[0]") + (
            ("reference.velocity", "velocity[0]") if self.kd else ())
        self.period_s = check_gain(period_s, "period_s", nonneg=True)
        _filters.notch(self.w0_rad_s, self.width, self.depth, self.period_s or 1e-6)  # validate now

    def lti(self, dt_s: float) -> LawLTI:
        """The law at period dt_s; with ``period_s`` set, the one design at that period whatever dt_s."""
        return super().lti(self.period_s or dt_s)

    def _design(self, dt_s: float) -> LawLTI:
        f = _filters.notch(self.w0_rad_s, self.width, self.depth, dt_s)
        return series(f, np.array([[self.kp, -self.kp] + ([self.kd, -self.kd] if self.kd else [])]), self.needs, dt_s)


def design_notch(model: ChainModel, dt_s: float, *, crossover_rad_s: float, phase_margin_deg: float = 45.0,
                 w0_rad_s: float | None = None, width: float = 0.04, depth: float = 0.0,
                 velocity: bool = False) -> NotchLaw:
    """PD + notch for a plant model (``model.input`` is the command): notch at w0 (default the
    model's w_r, its first flexible mode), and the loop L = N(z) (kp P_th + kd P_w) broken at the
    plant input (P_th, P_w: the sampled responses of th_a and th_a' to the command, with the ZOH
    and the set's delay) crossing 0 dB with the phase margin asked.

    ``velocity=False`` (P + notch, kd = 0: the law then needs no velocity reference): the
    crossover is the highest frequency up to ``crossover_rad_s`` where P alone has the margin,
    kp = 1 / |N P_th| there. ``velocity=True``: the crossover is ``crossover_rad_s`` and

        kp a + kd b = exp(j (-180 + PM) deg),   a = N P_th(w_c),  b = N P_w(w_c)

    one complex equation for the two real gains. The law is designed at ``dt_s`` (its ``period_s``).
    Raises LawError when no gains give the margin."""
    w0 = float(w0_rad_s if w0_rad_s else model.modal_frequencies_rad_s()[1])
    plant = model.sampled(dt_s)
    filt = [np.atleast_2d(np.asarray(x, float)) for x in _filters.notch(w0, width, depth, dt_s)]

    def loop_parts(w: float) -> tuple[complex, complex]:
        fa, fb, fc, fd = filt
        n = complex(lti.response(fa, fb[:, 0], fc[0], fd[0, 0], lti.unit_circle(w, dt_s))[0])
        return (n * plant.response([w], model.output_index("position[0]"))[0],
                n * plant.response([w], model.output_index("velocity[0]"))[0])

    def margin(a: complex) -> float:
        return float((180.0 + np.degrees(np.angle(a))) % 360.0)
    if not velocity:
        for wc in np.geomspace(crossover_rad_s, crossover_rad_s / 100, 400):
            a, _ = loop_parts(wc)
            if phase_margin_deg <= margin(a) < 180.0:
                return NotchLaw(kp=1.0 / abs(a), w0_rad_s=w0, width=width, depth=depth, mode=model.input,
                                period_s=dt_s)
        raise LawError(f"P + notch has {phase_margin_deg:g} deg of phase margin nowhere below "
                       f"{crossover_rad_s:g} rad/s "
                       f"(a torque-driven plant is a double integrator): add velocity feedback (PD)")
    kp, kd = pd_gains(*loop_parts(crossover_rad_s), phase_margin_deg, crossover_rad_s)
    return NotchLaw(kp=float(kp), w0_rad_s=w0, width=width, depth=depth, mode=model.input, kd=float(kd),
                    period_s=dt_s)


def pd_gains(a: complex, b: complex, phase_margin_deg: float, crossover_rad_s: float) -> tuple[float, float]:
    """The PD gains that put kp a + kd b at exp(j (-180 + PM) deg): the loop L = kp a + kd b (a, b:
    the loop's responses through the position and the velocity at the crossover) crossing 0 dB
    there with the phase margin asked. Raises LawError when that needs kp <= 0 or kd < 0."""
    t = np.exp(1j * np.radians(-180.0 + phase_margin_deg))
    kp, kd = np.linalg.solve(np.array([[a.real, b.real], [a.imag, b.imag]]), np.array([t.real, t.imag]))
    if kp <= 0 or kd < 0:
        raise LawError(f"no PD gains give {phase_margin_deg:g} deg of phase margin at {crossover_rad_s:g} rad/s "
                       f"(kp {kp:.3g}, kd {kd:.3g}): choose another crossover")
    return float(kp), float(kd)
