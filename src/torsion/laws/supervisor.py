"""What a controller node does around its law, ROS-free: enable switch, output
limit, fault state, divergence detection and the lockstep reference hold.
The node only converts messages to these calls and publishes what they return.

Fault policy: a non-finite state or reference, a law error (bad dt, a law
that cannot run at this period) or divergence (|position| or |command|
beyond its bound) latches FAULT: every later command is exactly 0 and the
reason is kept. ``enable(True)`` after ``enable(False)`` resets the law and
clears the fault.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

from torsion.errors import TorsionError
from torsion.laws.base import Measurement, Reference
from torsion.laws.config import build_law

DISABLED, RUNNING, FAULT = 0, 1, 2     # torsion_msgs/ControllerStatus.STATE_*
STATE_NAMES = {DISABLED: "disabled", RUNNING: "running", FAULT: "fault"}
#: reference_lockstep: references held by sample index (the newest this many), so State k is answered
#: with Reference k even when later ones came first (a host stall: the analyzer answered States k and
#: k+1 before the controller took State k; holding only the newest answered k with r[k+1], and on the
#: emulated rig 30-60 samples of a 5500-sample sweep were answered with r 1-5 samples ahead)
REFERENCES_HELD = 64


@dataclasses.dataclass(frozen=True)
class Decision:
    """The command answering one state sample."""

    sample_index: int
    value: float            # always finite; 0 when disabled or faulted
    saturated: bool
    changed: bool           # the controller state or reason changed with this sample
    log: str = ""           # error text to log (fault entry)


class Supervisor:
    def __init__(self, law_name: str, config: Mapping[str, Any]) -> None:
        self.law = build_law(config, law_name)
        self.mode = self.law.mode
        self.limit = float(config.get("command_limit", 0.0))
        self.pos_bound = float(config.get("divergence_position_rad", 1000.0))
        self.cmd_bound = float(config.get("divergence_command", 0.0))
        for name, v in (("command_limit", self.limit), ("divergence_position_rad", self.pos_bound),
                        ("divergence_command", self.cmd_bound)):
            if not (math.isfinite(v) and v >= 0):
                raise TorsionError(f"parameter '{name}' must be >= 0 and finite, got {v!r}")
        self.reference_lockstep = bool(config.get("reference_lockstep", False))
        self.state = RUNNING if config.get("enabled", True) else DISABLED
        self.reason = ""
        self.ref = Reference()
        self.ref_index = -1
        self._refs: dict[int, Reference] = {}      # reference_lockstep: by sample index (REFERENCES_HELD)
        self.pending: tuple[Any, ...] | None = None
        self.steps = self.saturated = 0
        self.last_command = 0.0
        self.error = 0.0
        self.current_measured: bool | None = None
        self.last: Decision | None = None

    # --- inputs -------------------------------------------------------------
    def enable(self, on: bool) -> bool:
        """Switch; returns whether the state changed. Re-enabling resets the law and clears a fault."""
        new = RUNNING if on else DISABLED
        if new == self.state:
            return False
        if on:
            self.law.reset()
            self.reason = ""
        self.state = new
        return True

    def fault(self, reason: str) -> bool:
        """Go to FAULT (zero command from now on) for ``reason``; False when already faulted (the first
        reason stands)."""
        if self.state == FAULT:
            return False
        self.state, self.reason = FAULT, reason
        return True

    def on_reference(self, sample_index: int, position: float, velocity: float, acceleration: float) -> Decision | None:
        """Store the reference; returns the decision for a state that was waiting for it."""
        ref = Reference(float(position), float(velocity), float(acceleration))
        k = int(sample_index)
        if k >= self.ref_index:
            self.ref, self.ref_index = ref, k
        if self.reference_lockstep:
            self._refs[k] = ref
            while len(self._refs) > REFERENCES_HELD:
                del self._refs[next(iter(self._refs))]
        if self.pending is not None and self.ref_index >= self.pending[0]:
            args, self.pending = self.pending, None
            return self._decide(*args)
        return None

    def on_state(self, sample_index: int, dt_s: float, position: Sequence[float], velocity: Sequence[float],
                 acceleration: Sequence[float], current: float = math.nan, voltage: float = math.nan,
                 current_measured: bool = True) -> Decision | None:
        """The command for state sample_index, or None while waiting for its reference (reference_lockstep).

        ``current_measured`` false (State.current_measured: no sensor, or a torque-driven plant) makes the
        current NaN, so a law that needs it faults instead of running on a fake value."""
        cur = float(current) if current_measured else math.nan
        # the message's sequences as they are (laws index them; no copy on the hot path)
        meas = Measurement(position, velocity, acceleration, cur, float(voltage))
        return self.on_measurement(sample_index, dt_s, meas, current_measured)

    def on_measurement(self, sample_index: int, dt_s: float, meas: Measurement,
                       current_measured: bool | None = None) -> Decision | None:
        """``on_state`` for a sample already converted (a node's torsion_ros.measurement of a State);
        ``current_measured``: the State's flag (None: not known), told to a law that can estimate
        what is not measured (re_digital's observer)."""
        if current_measured is not None and current_measured != self.current_measured:
            self.current_measured = bool(current_measured)
            sensors = getattr(self.law, "sensors", None)
            if sensors is not None:
                sensors(self.current_measured)
        last = self.last
        if last is not None and int(sample_index) == last.sample_index:
            # The sample just answered, again: a lockstep plant re-sends the State it waits on when the
            # answer did not reach it (a command written before this writer had matched the plant's
            # reader, a stall longer than its command_timeout_s). The same answer again; the law is not
            # stepped twice for one sample (its filter or observer state would run one sample ahead).
            return dataclasses.replace(last, changed=False, log="")
        args = (int(sample_index), float(dt_s), meas)
        if self.reference_lockstep and self.state == RUNNING and self.ref_index < sample_index:
            self.pending = args
            return None
        return self._decide(*args)

    # --- the decision -----------------------------------------------------------
    def _decide(self, k: int, dt_s: float, meas: Measurement) -> Decision:
        self.steps += 1
        if self.state != RUNNING:
            return self._out(k, 0.0, False, False)
        position = meas.position
        # lockstep: this sample's own reference when held (else the newest, as without lockstep)
        ref = self._refs.get(k, self.ref) if self.reference_lockstep else self.ref
        if not (math.isfinite(ref.position) and math.isfinite(ref.velocity) and math.isfinite(ref.acceleration)):
            bad_ref = [n for n in ("position", "velocity", "acceleration") if not math.isfinite(getattr(ref, n))]
            return self._out(k, 0.0, False, self.fault(f"non-finite reference {bad_ref} at sample {k}"), True)
        if self.pos_bound > 0:
            big = [i for i, x in enumerate(position) if math.isfinite(x) and abs(x) > self.pos_bound]
            if big:
                i = big[0]
                return self._out(k, 0.0, False, self.fault(
                    f"divergence: |position[{i}]| = {abs(position[i]):.6g} rad > {self.pos_bound:g} rad at sample {k}"),
                    True)
        try:
            u = self.law.step(meas, ref, dt_s)
        except TorsionError as err:
            return self._out(k, 0.0, False, self.fault(f"law error at sample {k}: {err}"), True)
        if not math.isfinite(u):
            bad = [n for n in self.law.needs if not n.startswith("reference.") and not _finite(meas, n)]
            return self._out(k, 0.0, False, self.fault(f"non-finite measurement {bad} at sample {k}"), True)
        self.error = self.law.error(meas, ref)
        if self.cmd_bound > 0 and abs(u) > self.cmd_bound:
            return self._out(k, 0.0, False, self.fault(
                f"divergence: |command| = {abs(u):.6g} > {self.cmd_bound:g} at sample {k}"), True)
        sat = self.limit > 0 and abs(u) > self.limit
        if sat:
            u = math.copysign(self.limit, u)
            self.saturated += 1
            applied = getattr(self.law, "applied", None)
            if applied is not None:     # an estimator in the law predicts with what is applied
                applied(u)
        return self._out(k, u, sat, False)

    def _out(self, k: int, u: float, sat: bool, changed: bool, log: bool = False) -> Decision:
        self.last_command = u
        self.last = Decision(k, u, sat, changed, self.reason if (log and changed) else "")
        return self.last

    @property
    def state_name(self) -> str:
        return STATE_NAMES[self.state]


def _finite(meas: Measurement, name: str) -> bool:
    from torsion.laws.base import signal
    return math.isfinite(signal(meas, Reference(), name))
