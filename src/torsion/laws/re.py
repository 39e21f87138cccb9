"""Resonance equalization (Bigley & Rizzo), as the thesis' Fig. 29 realizes it.

The rate loop is state feedback of motor current and actuator velocity
around the voltage-driven motor (docs/model.md):

    V = input_gain * v_in - velocity_gain * th_a' - current_gain * i

with the thesis' gains velocity_gain = 20 V s/rad, current_gain = -0.2 V/A
(so the current term is positive feedback: it cancels 0.2 of the 0.38 ohm
armature resistance, R_eff = 0.18 ohm) and the velocity term adds to the
back-EMF (K_e,eff = K_e + 20). ``v_in`` is ``reference.position`` (the rate
loop's input, as in the thesis' Fig. 30 sweep) when ``kp`` = 0, or an outer
position loop kp (r - th_a) when kp > 0.

How the structure was identified: the thesis' Eq. 37 (the TF of its Fig. 29)
is reproduced coefficient by coefficient by exactly this loop with
input_gain = 200 on lofaro2008: denominator s^5 + 217.5 s^4 + 6.261e7 s^3 +
1.035e8 s^2 + 1.043e12 s and numerator 6.244e8 s^2 + 9.461e8 s + 1.041e13
(the thesis prints 1.041E16 and a last term "s^2": typos; its s^4 term fixes
R_eff = 0.18, its s^3 term K_e,eff = 20.04). tests/core/laws/test_re.py checks it.
"""
from __future__ import annotations

from torsion.laws.base import LawLTI, LinearLaw, check_gain, check_mode, static_lti


class RELaw(LinearLaw):
    name = "re"

    def __init__(self, velocity_gain: float = 20.0, current_gain: float = -0.2, input_gain: float = 200.0,
                 kp: float = 0.0, mode: str = "voltage") -> None:
        super().__init__()
        self.velocity_gain = check_gain(velocity_gain, "velocity_gain")
        self.current_gain = check_gain(current_gain, "current_gain")
        self.input_gain = check_gain(input_gain, "input_gain")
        self.kp = check_gain(kp, "kp", nonneg=True)
        self.mode = check_mode(mode, ("voltage",))
        self.needs = (("reference.position", "position[0]") if self.kp else ("reference.position",)) + (
            "velocity[0]", "current")

    def _design(self, dt_s: float) -> LawLTI:
        g = {"reference.position": self.input_gain * (self.kp or 1.0)}
        if self.kp:
            g["position[0]"] = -self.input_gain * self.kp
        g.update({"velocity[0]": -self.velocity_gain, "current": -self.current_gain})
        return static_lti(g, dt_s)
