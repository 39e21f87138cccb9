"""The signals of a loop, sample by sample: what the plant measures and what the controller is asked.

:class:`Measurement` is what :meth:`torsion.sim.PlantSim.measurement` gives (and what a
controller node builds from a State message); :class:`Reference` is the set point a controller is
given (a sweep's reference injection drives it: :class:`torsion.sim.Injection`). Laws
(``torsion.laws``) take both: ``step(measurement, reference, dt_s)``.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np


@dataclasses.dataclass(frozen=True)
class Measurement:
    """One sample of the drive: arrays index 0 = actuator; rad, rad/s, rad/s^2, A, V, torque units.

    ``PlantSim.measurement()`` gives the simulated plant's; ``torque`` (the drive torque, what
    State.torque reports) is NaN where nothing reports it. The per-inertia values are read by
    index (a numpy array from the simulation, a State's array.array from a topic)."""

    position: np.ndarray | Sequence[float]
    velocity: np.ndarray | Sequence[float]
    acceleration: np.ndarray | Sequence[float]
    current: float = math.nan
    voltage: float = math.nan
    torque: float = math.nan

    @classmethod
    def of(cls, position: Sequence[float], velocity: Sequence[float] | None = None,
           acceleration: Sequence[float] | None = None, current: float = math.nan,
           voltage: float = math.nan) -> Measurement:
        pos = np.asarray(position, float)
        z = np.zeros_like(pos)
        return cls(pos, z if velocity is None else np.asarray(velocity, float),
                   z if acceleration is None else np.asarray(acceleration, float), float(current), float(voltage))


@dataclasses.dataclass(frozen=True)
class Reference:
    """Set point (rad) with its first and second derivatives (rad/s, rad/s^2)."""

    position: float = 0.0
    velocity: float = 0.0
    acceleration: float = 0.0


__all__ = ["Measurement", "Reference"]
