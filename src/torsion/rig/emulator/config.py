"""The emulator's options: bauds, turnarounds, encoder geometry, fault rates, the plant's parameter set."""
from __future__ import annotations

import dataclasses

from torsion import params as params_mod
from torsion.rig import ad4
from torsion.rig.encoder import RigGeometry
from torsion.rig.errors import RigConfigError

PORT_NAMES = ("motor_encoder", "load_encoder", "drive")


@dataclasses.dataclass
class EmulatorConfig(RigGeometry):
    """The emulator's options; the encoder geometry (motor_cpr, load_cpr, gear_ratio) is :class:`RigGeometry`'s."""

    params: str = "lofaro2008"
    drive_pole_rad_s: float | None = None     # None: the parameter set's; 0: none
    supply_voltage: float | None = None       # None: the parameter set's
    encoder_baud: int = 9600
    drive_baud: int = 38400
    encoder_turnaround_s: float = 100e-6
    drive_turnaround_s: float = 200e-6
    node: int = 1
    initial_motor_count: int = 0
    initial_load_count: int = 0
    byte3: str = "ignore"
    step_s: float = 1e-4
    banner: bool = True
    strict_baud: bool = True
    drop_rate: float = 0.0
    garbage_rate: float = 0.0
    stall_rate: float = 0.0
    stall_s: float = 0.05
    seed: int = 0

    def validate(self) -> None:
        for key in ("encoder_baud", "drive_baud"):
            if getattr(self, key) <= 0:
                raise RigConfigError(f"emulator option '{key}' must be > 0, got {getattr(self, key)!r}")
        for key in ("encoder_turnaround_s", "drive_turnaround_s", "stall_s"):
            if not getattr(self, key) >= 0:
                raise RigConfigError(f"emulator option '{key}' must be >= 0 s, got {getattr(self, key)!r}")
        for key in ("drop_rate", "garbage_rate", "stall_rate"):
            if not 0 <= getattr(self, key) <= 1:
                raise RigConfigError(f"emulator option '{key}' must be within 0..1, got {getattr(self, key)!r}")
        if self.byte3 not in ad4.BYTE3_MODES:
            raise RigConfigError(f"emulator option 'byte3' must be one of {ad4.BYTE3_MODES}, got {self.byte3!r}")

    def drive_params(self) -> params_mod.DriveParams:
        p = params_mod.load(self.params)
        if p.motor is None:
            raise RigConfigError(f"parameter set {self.params!r} has no motor electrics; the rig needs them")
        motor = p.motor
        if self.drive_pole_rad_s is not None:
            motor = dataclasses.replace(motor, drive_pole_rad_s=self.drive_pole_rad_s or None)
        if self.supply_voltage is not None:
            motor = dataclasses.replace(motor, supply_voltage=float(self.supply_voltage))
        return p.with_motor(motor)


__all__ = ["EmulatorConfig", "PORT_NAMES"]
