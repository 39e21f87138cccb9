"""The driver's options and the link budget they imply (what the serial lines allow, how long to wait).

A cycle reads both AD4-B (``01`` out, 4 bytes back: 5 bytes on each encoder
line) and sends the drive one ``W`` (silent); 8N1 is 10 bits a byte, so the
busiest line sets the cycle rate the wires allow (``link_limit_hz``: 192 Hz at
9600 baud). Reply timeouts default to 3 x the transaction's wire time + 20 ms.
"""
from __future__ import annotations

import dataclasses
import math

from torsion.rig import ad4, mvp
from torsion.rig.encoder import RigGeometry
from torsion.rig.errors import RigConfigError


@dataclasses.dataclass
class DriverConfig(RigGeometry):
    """The driver's options; the encoder geometry (motor_cpr, load_cpr, gear_ratio) is :class:`RigGeometry`'s."""

    motor_port: str = "/dev/ttyUSB0"
    load_port: str = "/dev/ttyUSB1"
    drive_port: str = "/dev/ttyUSB2"
    encoder_baud: int = 9600
    drive_baud: int = 38400
    node: int = 1
    byte3: str = "ignore"
    checksum: bool = False
    reply_timeout_s: float = 0.0        # 0: 3 x the transaction's wire time + 20 ms
    command_timeout_s: float = 0.1
    duty_limit: float = 1.0
    supply_voltage: float = 24.0
    velocity_window: int = 5
    max_speed_rad_s: float = 1000.0     # plausibility bound per shaft, rad/s (1.8 x the 24 V no-load 562 rad/s)
    period_s: float = 0.0               # minimum cycle period; 0 = as fast as the links allow
    status_every_s: float = 0.1
    backoff_initial_s: float = 0.05
    backoff_max_s: float = 2.0
    lost_after_timeouts: int = 5
    rt_priority: int = 0                # SCHED_FIFO priority of the cycle and drive threads (0 = normal)

    def validate(self) -> None:
        if not 1 <= self.node <= 63:
            raise RigConfigError(f"parameter 'node' must be 1..63, got {self.node!r}")
        for k in ("encoder_baud", "drive_baud", "motor_cpr", "load_cpr", "lost_after_timeouts"):
            if getattr(self, k) <= 0:
                raise RigConfigError(f"parameter '{k}' must be > 0, got {getattr(self, k)!r}")
        for k in ("command_timeout_s", "supply_voltage", "max_speed_rad_s", "status_every_s", "backoff_initial_s",
                  "backoff_max_s", "gear_ratio"):
            v = getattr(self, k)
            if not (v > 0 and math.isfinite(v)):
                raise RigConfigError(f"parameter '{k}' must be > 0 and finite, got {v!r}")
        if not 0 < self.duty_limit <= 1:
            raise RigConfigError(f"parameter 'duty_limit' must be within (0, 1], got {self.duty_limit!r}")
        if self.byte3 not in ad4.BYTE3_MODES:
            raise RigConfigError(f"parameter 'byte3' must be one of {ad4.BYTE3_MODES}, got {self.byte3!r}")
        if self.velocity_window < 2:
            raise RigConfigError(f"parameter 'velocity_window' must be >= 2, got {self.velocity_window!r}")
        if self.period_s < 0 or self.reply_timeout_s < 0:
            raise RigConfigError("parameters 'period_s' and 'reply_timeout_s' must be >= 0")

    # --- link figures --------------------------------------------------------
    @property
    def encoder_bytes_per_cycle(self) -> int:
        return ad4.REQUEST_LEN[ad4.READ_POSITION] + ad4.REPLY_LEN["read_position"]

    def drive_bytes_per_cycle(self) -> int:
        return len(mvp.encode_request(self.node, "W", 4095, checksum_mode=self.checksum))

    def link_limit_hz(self) -> float:
        """Cycles per second the busiest port allows on the wire alone (10 bits a byte, 8N1)."""
        enc = self.encoder_bytes_per_cycle * 10.0 / self.encoder_baud
        drv = self.drive_bytes_per_cycle() * 10.0 / self.drive_baud
        return 1.0 / max(enc, drv)

    def nominal_period_s(self) -> float:
        """The cycle the links allow (wire time of the busiest port) or ``period_s`` if longer."""
        return max(self.period_s, 1.0 / self.link_limit_hz())

    def encoder_timeout_s(self) -> float:
        # +20 ms: a host (or an emulator sharing a throttled container) may stall that long;
        # a device that really stopped answering costs lost_after_timeouts such waits
        return self.reply_timeout_s or (3.0 * self.encoder_bytes_per_cycle * 10.0 / self.encoder_baud + 20e-3)

    def drive_timeout_s(self) -> float:
        return self.reply_timeout_s or (3.0 * 20 * 10.0 / self.drive_baud + 20e-3)


__all__ = ["DriverConfig"]
