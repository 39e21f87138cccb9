"""The command gate: what of a command reaches the plant (simulated or the rig).

Every command the plant node or the rig driver receives is checked here: the
sample it answers (within a window of sample indices, when one is given), the
plant's input mode, finite, within the limit. A rejected command applies 0
(the safe state) and is counted; an out-of-limit one is saturated and counted.
The window is each user's policy: the lockstep plant accepts only the pending
sample (``(k, k)``); the rig accepts any sample published since its last fault
or reconnect (``(epoch, latest)``, see :mod:`torsion.rig.driver.gate`).
"""
from __future__ import annotations

import dataclasses
import math

from torsion.checks import number
from torsion.errors import ParameterError
from torsion.model import MODE_OF_INPUT

UNIT_OF_INPUT = {"torque": "torque units", "voltage": "V", "duty": "duty (-1..1)"}


@dataclasses.dataclass
class GateCounters:
    accepted: int = 0     # applied (saturated ones included)
    rejected: int = 0     # wrong mode, non-finite, a sample not there yet
    saturated: int = 0
    stale: int = 0        # a sample before the window

    @property
    def commands(self) -> int:
        return self.accepted + self.rejected + self.stale


@dataclasses.dataclass(frozen=True)
class Verdict:
    accepted: bool
    value: float          # what to apply (0.0 when rejected: the safe state)
    reason: str = ""      # empty when applied unchanged
    advance: bool = True  # whether this command answers the pending sample
    kind: str = ""        # why, as a word: stale, future, mode, non-finite, saturated ("" when applied unchanged)


class CommandGate:
    """Checks every command: right sample index, right mode, finite, within limits.

    ``limit`` <= 0 means no limit (duty is always limited to 1).
    """

    def __init__(self, input: str, limit: float = 0.0) -> None:
        if input not in MODE_OF_INPUT:
            raise ParameterError(f"parameter 'input' must be one of {sorted(MODE_OF_INPUT)}, got {input!r}")
        limit = number(limit, "command_limit", nonneg=True)
        self.input, self.mode = input, MODE_OF_INPUT[input]
        self.limit = min(limit, 1.0) if (input == "duty" and limit > 0) else (1.0 if input == "duty" else limit)
        self.counters = GateCounters()

    def with_limit(self, limit: float) -> CommandGate:
        """The same gate with a new saturation limit (a live change); the counters go on."""
        gate = CommandGate(self.input, limit)
        gate.counters = self.counters
        return gate

    def check(self, mode: int, value: float, index: int, window: tuple[int, int] | None = None) -> Verdict:
        """``window``: the first and last sample index a command may answer (None: any)."""
        c = self.counters
        if window is not None and not window[0] <= index <= window[1]:
            lo, hi = window
            expected = f"sample {lo}" if lo == hi else f"samples {lo}..{hi}"
            if index < lo:
                c.stale += 1
                return Verdict(False, 0.0, f"stale command for sample {index} (expected {expected})",
                               advance=False, kind="stale")
            c.rejected += 1
            return Verdict(False, 0.0, f"command for future sample {index} (expected {expected})",
                           advance=False, kind="future")
        if mode != self.mode:
            c.rejected += 1
            return Verdict(False, 0.0, f"command mode {mode} but the plant input is {self.input} (mode {self.mode})",
                           advance=False, kind="mode")
        if not math.isfinite(value):
            c.rejected += 1
            return Verdict(False, 0.0,
                           f"non-finite command {value!r} for sample {index}: applying 0 (safe state)",
                           kind="non-finite")
        c.accepted += 1
        if self.limit > 0 and abs(value) > self.limit:
            c.saturated += 1
            v = math.copysign(self.limit, value)
            return Verdict(True, v, f"command {value:.6g} saturated to {v:.6g} {UNIT_OF_INPUT[self.input]}",
                           kind="saturated")
        return Verdict(True, float(value))


__all__ = ["MODE_OF_INPUT", "UNIT_OF_INPUT", "GateCounters", "Verdict", "CommandGate"]
