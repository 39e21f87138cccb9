"""The command gate and watchdog: which duty the drive should have now (pure logic, no I/O, no threads).

A command is applied only if it is MODE_DUTY, finite, and answers a sample
already published and not older than the last fault or reconnect (an "epoch"
starts at each fault and at each recovery: commands answering earlier samples
are stale). |duty| above ``duty_limit`` is clipped and counted. No valid
command for ``command_timeout_s``: the watchdog trips, duty 0 and the drive
disabled until a valid command comes. While a port is down (``fault``) the
drive is disabled whatever comes.
"""
from __future__ import annotations

import math
from collections.abc import Callable

from torsion.rig.driver.config import DriverConfig
from torsion.rig.driver.samples import DriverCounters

MODE_DUTY = 2  # torsion_msgs/Command.MODE_DUTY


class CommandGate:
    """What the drive should be doing: the command gate, watchdog and fault epochs (no I/O)."""

    def __init__(self, cfg: DriverConfig, counters: DriverCounters, clock: Callable[[], float]) -> None:
        self.cfg, self.c, self.clock = cfg, counters, clock
        self.duty = 0.0
        self.last_valid_s: float | None = None
        self.epoch_index = 0          # commands answering samples < this are stale
        self.latest_index = -1        # last sample index published
        self.faulted = ""             # reason while a port is down
        self.watchdog_tripped = False

    def command(self, mode: int, value: float, state_index: int) -> str:
        """Gate one command; returns '' when applied, else why not."""
        c = self.c
        c.commands += 1
        if mode != MODE_DUTY:
            c.rejected_commands += 1
            return f"mode {mode} is not MODE_DUTY ({MODE_DUTY}): the rig is driven in duty"
        if not math.isfinite(value):
            c.rejected_commands += 1
            return f"non-finite duty {value!r}"
        if state_index < self.epoch_index:
            c.stale_commands += 1
            return f"stale: answers sample {state_index}, before the last fault/reconnect (sample {self.epoch_index})"
        if state_index > self.latest_index:
            c.rejected_commands += 1
            return f"answers sample {state_index}, not published yet (latest {self.latest_index})"
        lim = self.cfg.duty_limit
        if abs(value) > lim:
            c.saturated_commands += 1
            value = math.copysign(lim, value)
        c.accepted_commands += 1
        self.duty = float(value)
        self.last_valid_s = self.clock()
        self.watchdog_tripped = False
        return ""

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


__all__ = ["CommandGate", "MODE_DUTY"]
