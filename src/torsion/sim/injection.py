"""Where a sweep's excitation r enters the loop, and which pair of signals its response is.

Three injection points (``SweepPlan.injection``, the analyzer's ``injection``
parameter, ``torsion_msgs/Excitation.injection``):

=====================  =====================  ==============================  ==========================
injection              controller reference   plant command u                 response input / output
=====================  =====================  ==============================  ==========================
``plant_input``        0                      c + r                           u / y      (plant G = Y/U)
``reference``          r (and r', r'')        c                               r / y      (closed loop Y/R)
``controller_output``  0                      c + r                           u / -c     (loop gain L = -C/U)
=====================  =====================  ==============================  ==========================

with c the controller's command for the sample and y the measured output. An
open-loop sweep of a free plant has no controller: the analyzer's weak loop
shapes the command, u = r - kp th_a - kd th_a' (:class:`torsion.fr.loop.StabilizingLoop`).

One object per point, used alike by the core simulations
(``torsion.fr.simulate``), the block simulation (``torsion.fr.blocksim``, on
rows of the sampled closed loop: the pair is linear), the closed-loop matrix
(``torsion.laws.closed_loop.sampled_loop``), the analyzer node and the offline
recomputation from a bag (``torsion.fr.offline``, from the recorded excitation,
output and command: there c = u - r).
"""
from __future__ import annotations

import dataclasses
from typing import Any

from torsion.errors import ParameterError
from torsion.sim.signals import Reference

_ZERO_REFERENCE = Reference()


@dataclasses.dataclass(frozen=True)
class Injection:
    """An injection point; see the module docstring."""

    name: str               # plan / node parameter value
    code: int               # torsion_msgs/Excitation.injection
    input_name: str         # the response's input signal: "command" or "reference"
    drives_reference: bool  # the excitation is the controller's reference (else it is added to its command)
    loop_gain: bool = False  # the response's output is minus the controller's command (else the plant output)

    @property
    def uses_command(self) -> bool:
        """Whether the response needs the plant command (a recording must hold the Command topic)."""
        return not self.drives_reference

    def reference(self, r: float, rate: float = 0.0, accel: float = 0.0) -> Reference:
        """The controller's reference at this sample (r and its derivatives, /s and /s^2)."""
        return Reference(position=r, velocity=rate, acceleration=accel) if self.drives_reference else _ZERO_REFERENCE

    def command(self, r: float, c: float) -> float:
        """The plant command from the excitation r and the controller's command c."""
        return c if self.drives_reference else c + r

    def pair(self, r: Any, y: Any, u: Any, c: Any) -> tuple[Any, Any]:
        """(input, output) of the response from excitation, output, command and controller command
        (floats, arrays, or rows of a linear system: the map is linear)."""
        if self.drives_reference:
            return r, y
        return (u, -c) if self.loop_gain else (u, y)

    def recorded_pair(self, e: Any, y: Any, u: Any) -> tuple[Any, Any]:
        """:meth:`pair` from a recording: excitation e, output y, command u (None for a reference
        injection), the controller's command being u - e."""
        return self.pair(e, y, u, None if u is None else u - e)


PLANT_INPUT = Injection("plant_input", 0, "command", False)
REFERENCE = Injection("reference", 1, "reference", True)
CONTROLLER_OUTPUT = Injection("controller_output", 2, "command", False, loop_gain=True)

#: By name and by Excitation.injection code.
INJECTIONS: dict[str, Injection] = {i.name: i for i in (PLANT_INPUT, REFERENCE, CONTROLLER_OUTPUT)}
BY_CODE: dict[int, Injection] = {i.code: i for i in INJECTIONS.values()}


def injection(name: str | Injection) -> Injection:
    """The injection point called ``name``."""
    if isinstance(name, Injection):
        return name
    try:
        return INJECTIONS[name]
    except (KeyError, TypeError):
        raise ParameterError(f"injection must be one of {sorted(INJECTIONS)}, got {name!r}") from None


__all__ = ["Injection", "PLANT_INPUT", "REFERENCE", "CONTROLLER_OUTPUT", "INJECTIONS", "BY_CODE", "injection"]
