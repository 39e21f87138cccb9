"""The analyzer's weak stabilizing loop for open-loop sweeps of a free plant.

The chain has a double pole at the origin (rigid-body mode). A sine torque
applied to it from rest leaves a velocity offset, so the position ramps, and
a ramp correlated with sin/cos over whole periods is *not* zero
(integral of t sin(w t) over P periods = -2 pi P / w^2): a plain open-loop
lock-in is biased. The analyzer therefore closes a weak PD loop on the
actuator,

    u = r - kp th_a - kd th_a'

with r the excitation, and estimates the plant from the command actually
applied, G = Y/U = (Y/R)/(U/R): both fundamentals are taken over the same
window, and for an LTI plant in periodic steady state Y = G U holds exactly,
whatever the loop, so the estimate is unbiased; the loop only makes every
signal bounded and periodic (it puts the rigid-body poles in the left half
plane, and its actuator velocity feedback also damps the resonance, so
transients die within the settling time). ``gains_for`` puts the rigid-body
closed-loop poles at about ``w_rad_s`` with damping ``zeta`` (rigid-body
approximation, inertia J_total).
"""
from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

from torsion.checks import number
from torsion.fr.errors import PlanError
from torsion.params import DriveParams

if TYPE_CHECKING:
    from torsion.laws.base import LawLTI


def weak_command(kp: float, kd: float, r: float, position_rad: float, velocity_rad_s: float) -> float:
    """u = r - kp th_a - kd th_a': the loop's one formula (:meth:`StabilizingLoop.command` and the
    compiled sample loop, torsion.kernel)."""
    u: float = r - kp * position_rad - kd * velocity_rad_s
    return u


@dataclasses.dataclass(frozen=True)
class StabilizingLoop:
    """u = r - kp * position - kd * velocity (command units per rad, per rad/s)."""

    kp: float = 0.0
    kd: float = 0.0

    def __post_init__(self) -> None:
        for name in ("kp", "kd"):
            v = getattr(self, name)
            f = number(v, name, kind="stabilizing loop gain", error=PlanError, nonneg=True)
            if isinstance(v, str):       # a float literal: keep the number
                object.__setattr__(self, name, f)

    def command(self, r: float, position_rad: float, velocity_rad_s: float) -> float:
        return weak_command(self.kp, self.kd, r, position_rad, velocity_rad_s)

    def lti(self, dt_s: float) -> LawLTI:
        """The loop without its excitation, c = -kp th_a - kd th_a', as a static linear law (a
        :class:`torsion.laws.base.LawLTI`), for the sampled closed loop excited at the plant input
        (:func:`torsion.laws.closed_loop.sampled_loop`: u = c + r)."""
        from torsion.laws.base import static_lti
        return static_lti({"position[0]": -self.kp, "velocity[0]": -self.kd}, dt_s)


def gains_for(params: DriveParams, w_rad_s: float, zeta: float = 1.0, input: str = "torque") -> StabilizingLoop:
    """Weak PD gains placing the rigid-body poles near w_rad_s (damping zeta).

    Torque input: kp = J w^2, kd = 2 zeta w J with J the total inertia. Voltage
    or duty input: the same torque gains through the motor's static torque per
    volt K_t / R (and per duty K_t V_s / R); back EMF only adds damping.
    """
    w_rad_s = number(w_rad_s, "w_rad_s", kind="stabilizing loop frequency", error=PlanError, positive=True)
    J = sum(params.inertias)
    kp, kd = J * w_rad_s ** 2, 2.0 * zeta * w_rad_s * J
    if input != "torque":
        mot = params.motor
        if mot is None:
            raise PlanError(f"input {input!r} needs motor parameters")
        per = mot.torque_constant / mot.resistance * (mot.supply_voltage if input == "duty" else 1.0)
        kp, kd = kp / per, kd / per
    return StabilizingLoop(kp=kp, kd=kd)


__all__ = ["StabilizingLoop", "gains_for", "weak_command"]
