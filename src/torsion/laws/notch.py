"""P + notch on the actuator angle (thesis Appendix D):

    u = N(z) [kp (r - th_a) + kd (r' - th_a')]

N is the second-order notch of :func:`torsion.laws._filters.notch` centred on
w0 (default: the plant's w_r) with width +-4 %: the pole damping ratio is
0.04, so the -3 dB band is w0 (1 -+ 0.04) to first order. Tustin prewarped
at w0, redesigned for each period it is stepped at.
"""
from __future__ import annotations

import numpy as np

from torsion.laws import _filters
from torsion.laws.base import LawLTI, LinearLaw, check_gain, check_mode, series


class NotchLaw(LinearLaw):
    name = "notch"

    def __init__(self, kp: float, w0_rad_s: float, width: float = 0.04, depth: float = 0.0,
                 mode: str = "torque", kd: float = 0.0) -> None:
        super().__init__()
        self.kp = check_gain(kp, "kp")
        self.w0_rad_s = check_gain(w0_rad_s, "notch_w_rad_s", positive=True)
        self.width = check_gain(width, "notch_width", positive=True)
        self.depth = check_gain(depth, "notch_depth", nonneg=True)
        self.mode = check_mode(mode)
        self.kd = check_gain(kd, "kd")
        self.needs = ("reference.position", "position[0]") + (
            ("reference.velocity", "velocity[0]") if self.kd else ())
        _filters.notch(self.w0_rad_s, self.width, self.depth, 1e-6)  # validate width/depth now

    def _design(self, dt_s: float) -> LawLTI:
        f = _filters.notch(self.w0_rad_s, self.width, self.depth, dt_s)
        return series(f, np.array([[self.kp, -self.kp] + ([self.kd, -self.kd] if self.kd else [])]), self.needs, dt_s)
