"""What the driver reports: one sample of the rig (:class:`RigSample`) and its event counters."""
from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True)
class RigSample:
    index: int
    t_s: float                 # monotonic clock, s
    stamp_ns: int              # wall clock (system time), ns
    dt_s: float                # since the previous sample, s (the nominal cycle for the first)
    position_rad: tuple[float, float]
    velocity_rad_s: tuple[float, float]
    acceleration_rad_s2: tuple[float, float]
    duty: float                # duty last sent to the drive (0 while disabled)
    motor_voltage: float       # commanded: duty * supply_voltage, V (not measured)
    counts: tuple[int, int]    # unwrapped counts (motor, load)


@dataclasses.dataclass
class DriverCounters:
    cycles: int = 0
    samples: int = 0
    missed_cycles: int = 0          # a cycle without a sample (timeout, bad frame, port down)
    implausible_reads: int = 0      # reads rejected by the speed bound
    watchdog_trips: int = 0
    faults: int = 0
    drive_status_mismatch: int = 0


__all__ = ["RigSample", "DriverCounters"]
