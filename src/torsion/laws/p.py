"""P and PD position control on the actuator angle:

    u = kp (r - th_a) + kd (r' - th_a')

u is a torque or a voltage (``mode``). kd = 0 is plain P. Static, so exact at any period.
"""
from __future__ import annotations

from torsion.laws.base import LawLTI, LinearLaw, check_gain, check_mode, static_lti


class PLaw(LinearLaw):
    name = "p"

    def __init__(self, kp: float, kd: float = 0.0, mode: str = "torque") -> None:
        super().__init__()
        self.kp = check_gain(kp, "kp")
        self.kd = check_gain(kd, "kd")
        self.mode = check_mode(mode)
        self.needs = ("reference.position", "position[0]") + (
            ("reference.velocity", "velocity[0]") if self.kd else ())

    def _design(self, dt_s: float) -> LawLTI:
        g = {"reference.position": self.kp, "position[0]": -self.kp}
        if self.kd:
            g.update({"reference.velocity": self.kd, "velocity[0]": -self.kd})
        return static_lti(g, dt_s)
