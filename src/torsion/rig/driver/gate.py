"""The rig's command policy over :class:`torsion.gate.CommandGate`: fault epochs and the watchdog (pure logic).

The gate (the one the simulated plant uses too) applies a command only if it
is duty, finite, and answers a sample in the window from the first sample of
this "epoch" to the last one published (an epoch starts at each fault and at
each recovery: commands answering earlier samples are stale). |duty| above
``duty_limit`` is clipped and counted. Beyond the gate, the rig's own checks:
no valid command for ``command_timeout_s`` trips the watchdog (duty 0, the
drive disabled until a valid command comes); while a port is down
(``fault``) the drive is disabled whatever comes.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Callable

from torsion.gate import CommandGate
from torsion.model import MODE_OF_INPUT
from torsion.rig.driver.config import DriverConfig
from torsion.rig.driver.samples import DriverCounters

MODE_DUTY = MODE_OF_INPUT["duty"]  # torsion_msgs/Command.MODE_DUTY


class RigGate:
    """What the drive should be doing: the command gate with fault epochs, and the watchdog (no I/O)."""

    def __init__(self, cfg: DriverConfig, counters: DriverCounters, clock: Callable[[], float]) -> None:
        self.cfg, self.c, self.clock = cfg, counters, clock
        self.gate = CommandGate("duty", cfg.duty_limit)
        self.duty = 0.0
        self.last_valid_s: float | None = None
        self.epoch_index = 0          # commands answering samples < this are stale
        self.latest_index = -1        # last sample index published
        self.faulted = ""             # reason while a port is down
        self.watchdog_tripped = False

    def command(self, mode: int, value: float, state_index: int) -> str:
        """Gate one command; returns '' when applied (saturated or not), else why not."""
        v = self.gate.check(mode, value, state_index, (self.epoch_index, self.latest_index))
        if not v.accepted:
            return v.reason
        self.duty = v.value
        self.last_valid_s = self.clock()
        self.watchdog_tripped = False
        return ""

    def command_counts(self) -> dict[str, int]:
        """The gate's counters as the diagnostics name them: commands, accepted_commands, rejected_commands, ..."""
        c = self.gate.counters
        return {"commands": c.commands, **{f"{k}_commands": v for k, v in dataclasses.asdict(c).items()}}

    def fault(self, reason: str) -> None:
        if not self.faulted:
            self.c.faults += 1
        self.faulted = reason
        self._new_epoch()

    def recovered(self) -> None:
        self.faulted = ""
        self._new_epoch()

    def _new_epoch(self) -> None:
        self.epoch_index = self.latest_index + 1
        self.duty = 0.0
        self.last_valid_s = None

    def want(self) -> tuple[bool, float]:
        """(enabled, duty) the drive should have now; trips the watchdog."""
        if self.faulted:
            return False, 0.0
        if self.last_valid_s is None:
            return False, 0.0
        if self.clock() - self.last_valid_s > self.cfg.command_timeout_s:
            if not self.watchdog_tripped:
                self.watchdog_tripped = True
                self.c.watchdog_trips += 1
            self.duty = 0.0
            return False, 0.0
        return True, self.duty

    def next_deadline_s(self) -> float | None:
        if self.last_valid_s is None or self.faulted:
            return None
        return self.last_valid_s + self.cfg.command_timeout_s


__all__ = ["RigGate", "MODE_DUTY"]
