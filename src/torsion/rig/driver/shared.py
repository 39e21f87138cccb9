"""What the encoder cycle and the drive worker use of the driver that runs them (RigDriver has it all).

One lock (a Condition) guards the gate, ``drive_state`` and the port states;
the drive thread waits on it and is woken by every command and fault.
"""
from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any, Protocol

from torsion.rig.driver.config import DriverConfig
from torsion.rig.driver.gate import RigGate
from torsion.rig.driver.samples import DriverCounters, RigSample
from torsion.rig.link import SerialPort


class Shared(Protocol):
    cfg: DriverConfig
    ports: dict[str, SerialPort]
    lock: threading.Condition
    gate: RigGate
    counters: DriverCounters
    drive_state: dict[str, Any]  # enabled_sent, word_sent, status_word, configured
    timeouts_in_row: dict[str, int]
    running: bool
    wall_offset_ns: int
    clock: Callable[[], float]
    on_sample: Callable[[RigSample], None]
    on_event: Callable[[str, str], None]

    def open_port(self, name: str) -> bool: ...

    def port_failed(self, name: str) -> None: ...

    def link_up(self, name: str) -> None: ...

    def link_down(self, name: str, reason: str) -> None: ...


__all__ = ["Shared"]
