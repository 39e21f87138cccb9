"""P + low-pass on the actuator angle (thesis Appendix E):

    u = F(z) [kp (r - th_a) + kd (r' - th_a')]

F is a Butterworth low-pass (order 4 by default) with its -3 dB corner at
wc (default (w_ar + w_r) / 2 of the plant), unity DC gain, Tustin prewarped
at wc, redesigned for each period it is stepped at.
"""
from __future__ import annotations

import numpy as np

from torsion.laws import _filters
from torsion.laws.base import LawLTI, LinearLaw, check_gain, check_mode, series


class LowpassLaw(LinearLaw):
    name = "lowpass"

    def __init__(self, kp: float, cutoff_w_rad_s: float, order: int = 4, mode: str = "torque", kd: float = 0.0) -> None:
        super().__init__()
        self.kp = check_gain(kp, "kp")
        self.cutoff_w_rad_s = check_gain(cutoff_w_rad_s, "cutoff_w_rad_s", positive=True)
        self.order = int(check_gain(order, "order", positive=True))
        self.mode = check_mode(mode)
        self.kd = check_gain(kd, "kd")
        self.needs = ("reference.position", "position[0]") + (
            ("reference.velocity", "velocity[0]") if self.kd else ())

    def _design(self, dt_s: float) -> LawLTI:
        f = _filters.butterworth_lowpass(self.cutoff_w_rad_s, self.order, dt_s)
        return series(f, np.array([[self.kp, -self.kp] + ([self.kd, -self.kd] if self.kd else [])]), self.needs, dt_s)
