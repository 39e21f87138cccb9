"""P and PD position control on the actuator angle:

    u = kp (r - th_a) + kd (r' - th_a')

u is a torque or a voltage (``mode``). kd = 0 is plain P. Static, so exact at any period.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

from torsion.laws.base import LawLTI, LinearLaw, check_gain, check_mode, static_lti

if TYPE_CHECKING:
    from torsion.model import ChainModel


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


def design_pd(model: ChainModel, dt_s: float, *, crossover_rad_s: float, phase_margin_deg: float = 45.0) -> PLaw:
    """PD for a plant model (``model.input`` is the command): the loop L = kp P_th + kd P_w broken
    at the plant input (the sampled responses of th_a and th_a' with the ZOH and the set's delay)
    crosses 0 dB at ``crossover_rad_s`` with the phase margin asked: the rule of
    :func:`torsion.laws.notch.design_notch` without the notch."""
    from torsion.laws.notch import pd_gains
    plant = model.sampled(dt_s)
    a = complex(plant.response([crossover_rad_s], model.output_index("position[0]"))[0])
    b = complex(plant.response([crossover_rad_s], model.output_index("velocity[0]"))[0])
    kp, kd = pd_gains(a, b, phase_margin_deg, crossover_rad_s)
    return PLaw(kp, kd, model.input)
