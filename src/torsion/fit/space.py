"""The parameters a fit can vary, named as the parameter YAML names them.

Names are the YAML paths of :mod:`torsion.params`: ``inertias[i]``,
``couplers[i].stiffness``, ``couplers[i].damping``, ``damping[i]`` (to ground),
``motor.resistance``, ``motor.inductance``, ``motor.back_emf``,
``motor.torque_constant``, ``motor.supply_voltage``, ``motor.drive_pole_rad_s``
(the drive lag of a voltage or duty input), ``torque_lag_rad_s`` (the current-loop
lag of a torque input) and ``delay_s``. Short aliases: for two inertias ``J_a J_L K_c B_c B_a B_L``;
for the motor ``R L K_e K_t V_s``, ``p`` (drive pole, or the torque lag with a torque
input) and ``tau`` (delay).

A structure is ``two-inertia`` (= ``chain:2``) or ``chain:M``, with the motor
electrics when the input is voltage or duty, optionally the drive's first-order
lag p/(s + p) (on the voltage, or with a torque input on the torque) and an input delay.
"""
from __future__ import annotations

import dataclasses
import re
from collections.abc import Mapping
from typing import Any

from torsion.fit.errors import FitError
from torsion.params import DriveParams, Motor

MOTOR_KEYS = ("resistance", "inductance", "back_emf", "torque_constant", "supply_voltage")
POLE = "motor.drive_pole_rad_s"
TORQUE_LAG = "torque_lag_rad_s"
DELAY = "delay_s"
ALIASES_TWO = {"J_a": "inertias[0]", "J_L": "inertias[1]", "K_c": "couplers[0].stiffness",
               "B_c": "couplers[0].damping", "B_a": "damping[0]", "B_L": "damping[1]"}
ALIASES = {"R": "motor.resistance", "L": "motor.inductance", "K_e": "motor.back_emf",
           "K_t": "motor.torque_constant", "V_s": "motor.supply_voltage", "tau": DELAY}
#: unit of each kind of parameter, per unit system (for reports)
_UNITS = {"SI": {"inertias": "kg m^2", "stiffness": "N m/rad", "damping": "N m s/rad", "torque_constant": "N m/A"},
          "oz-in": {"inertias": "oz-in-s^2", "stiffness": "oz-in/rad", "damping": "oz-in-s/rad",
                    "torque_constant": "oz-in/A"}}
_FIXED_UNITS = {"resistance": "ohm", "inductance": "H", "back_emf": "V s/rad", "supply_voltage": "V",
                "drive_pole_rad_s": "rad/s", "torque_lag_rad_s": "rad/s", "delay_s": "s"}


def parse_structure(text: str) -> int:
    """Number of inertias of ``two-inertia`` or ``chain:M`` (M >= 2)."""
    if text == "two-inertia":
        return 2
    mt = re.fullmatch(r"chain:(\d+)", text or "")
    if not mt or int(mt.group(1)) < 2:
        raise FitError(f"structure must be 'two-inertia' or 'chain:M' with M >= 2 inertias, got {text!r}")
    return int(mt.group(1))


@dataclasses.dataclass(frozen=True)
class Space:
    """Every parameter of one model structure (see the module docstring)."""

    m: int
    input: str = "torque"          # torque | voltage | duty
    drive_pole: bool = False
    delay: bool = False

    @property
    def mechanics(self) -> tuple[str, ...]:
        m = self.m
        return tuple([f"inertias[{i}]" for i in range(m)] + [f"couplers[{i}].stiffness" for i in range(m - 1)]
                     + [f"couplers[{i}].damping" for i in range(m - 1)] + [f"damping[{i}]" for i in range(m)])

    @property
    def electrics(self) -> tuple[str, ...]:
        if self.input == "torque":
            return ()
        keys = MOTOR_KEYS if self.input == "duty" else MOTOR_KEYS[:4]
        return tuple(f"motor.{k}" for k in keys)

    @property
    def pole(self) -> str:
        """The name of the drive's lag: the voltage's drive pole, or a torque drive's current-loop lag."""
        return TORQUE_LAG if self.input == "torque" else POLE

    @property
    def names(self) -> tuple[str, ...]:
        return self.mechanics + self.electrics + ((self.pole,) if self.drive_pole else ()) + \
            ((DELAY,) if self.delay else ())

    def canonical(self, name: str) -> str:
        """A YAML path from a name or an alias; an error lists the names this structure has."""
        full = (ALIASES_TWO.get(name) if self.m == 2 else None) or ALIASES.get(name, name)
        if full == "p":
            full = self.pole
        if full == "motor.supply_voltage" and self.input == "voltage":
            raise FitError("motor.supply_voltage does not enter a voltage-input model (it scales duty only)")
        if full not in self.names:
            hint = ""
            if full in (POLE, TORQUE_LAG):
                hint = " (add --drive-pole)" if full == self.pole else f" (with {self.input} input: {self.pole})"
            elif full == DELAY:
                hint = " (add --delay)"
            elif full.startswith("motor."):
                hint = " (the motor electrics enter with --input voltage or duty)"
            raise FitError(f"unknown parameter {name!r} for this structure{hint}; parameters: {', '.join(self.names)}")
        return full

    def is_damping(self, name: str) -> bool:
        return name.startswith("damping[") or name.endswith(".damping")

    def unit(self, name: str, units: str) -> str:
        key = name.split(".")[-1]
        if name.startswith("inertias"):
            return _UNITS[units]["inertias"]
        if key == "stiffness":
            return _UNITS[units]["stiffness"]
        if self.is_damping(name):
            return _UNITS[units]["damping"]
        if key == "torque_constant":
            return _UNITS[units]["torque_constant"]
        return _FIXED_UNITS.get(key, "")

    def drive_params(self, v: Mapping[str, float], units: str, name: str = "fit") -> DriveParams:
        """The parameter set of the values ``v`` (every name of :attr:`names`), not validated (fast path)."""
        m = self.m
        motor = None
        if self.input != "torque":
            motor = Motor(resistance=v["motor.resistance"], inductance=v["motor.inductance"],
                          back_emf=v["motor.back_emf"], torque_constant=v["motor.torque_constant"],
                          supply_voltage=v.get("motor.supply_voltage", 24.0),
                          drive_pole_rad_s=v[POLE] if self.drive_pole else None)
        lag = v[TORQUE_LAG] if self.drive_pole and self.input == "torque" else None
        return DriveParams(inertias=tuple(v[f"inertias[{i}]"] for i in range(m)),
                           stiffness=tuple(v[f"couplers[{i}].stiffness"] for i in range(m - 1)),
                           coupler_damping=tuple(v[f"couplers[{i}].damping"] for i in range(m - 1)),
                           damping=tuple(v[f"damping[{i}]"] for i in range(m)), units=units, motor=motor, name=name,
                           delay_s=v.get(DELAY, 0.0), torque_lag_rad_s=lag)

    def shaped(self, v: Mapping[str, float | None]) -> dict[str, Any]:
        """Values arranged as the parameter YAML arranges them (for ``std`` beside ``params``)."""
        m = self.m
        out: dict[str, Any] = {"inertias": [v.get(f"inertias[{i}]") for i in range(m)],
                     "couplers": [{"stiffness": v.get(f"couplers[{i}].stiffness"),
                                   "damping": v.get(f"couplers[{i}].damping")} for i in range(m - 1)],
                     "damping": [v.get(f"damping[{i}]") for i in range(m)]}
        if self.input != "torque":
            out["motor"] = {n.split(".", 1)[1]: v.get(n) for n in self.electrics + ((POLE,) if self.drive_pole else ())}
        elif self.drive_pole:
            out[TORQUE_LAG] = v.get(TORQUE_LAG)
        if self.delay:
            out["delay_s"] = v.get(DELAY)
        return out


def values_of(p: DriveParams, space: Space) -> dict[str, float]:
    """The named values of a parameter set (the inverse of :meth:`Space.drive_params`)."""
    v: dict[str, float] = {}
    for i, x in enumerate(p.inertias):
        v[f"inertias[{i}]"] = x
    for i, (k, c) in enumerate(zip(p.stiffness, p.coupler_damping)):
        v[f"couplers[{i}].stiffness"], v[f"couplers[{i}].damping"] = k, c
    for i, b in enumerate(p.damping):
        v[f"damping[{i}]"] = b
    if p.motor is not None:
        for key in MOTOR_KEYS:
            v[f"motor.{key}"] = getattr(p.motor, key)
        if p.motor.drive_pole_rad_s is not None:
            v[POLE] = p.motor.drive_pole_rad_s
    if p.torque_lag_rad_s is not None:
        v[TORQUE_LAG] = p.torque_lag_rad_s
    v[DELAY] = p.delay_s
    return {k: x for k, x in v.items() if k in space.names}


__all__ = ["Space", "parse_structure", "values_of", "MOTOR_KEYS", "POLE", "TORQUE_LAG", "DELAY", "ALIASES",
           "ALIASES_TWO"]
