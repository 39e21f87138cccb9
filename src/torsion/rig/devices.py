"""Device-side models of the rig: the plant under the drive, two AD4-B readers, the MVP 2001.

Pure logic with explicit time arguments (seconds on the emulator's clock);
:mod:`torsion.rig.emulator` wires them to pseudo-terminals.

The plant is a :class:`torsion.sim.PlantSim` of the core
:class:`~torsion.model.ChainModel` with ``input="duty"`` (motor electrics,
V = duty * supply) stepped by exact ZOH at ``step_s`` with the drive's duty
held; the optional drive pole is the parameter set's
``motor.drive_pole_rad_s``, the optional delay its ``delay_s``: what the drive
executes (W, EN, DI) reaches the bridge that much later (a queue of held
inputs, on the ``step_s`` grid: the delay is rounded down to it; a power cycle
acts at once). While the drive is disabled the PlantSim is disabled: the bridge
is open, the motor current is held at zero (no torque, the chain coasts).
"""
from __future__ import annotations

import collections
import dataclasses
import math

from torsion.checks import number
from torsion.model import ChainModel
from torsion.params import DriveParams
from torsion.rig import ad4, mvp
from torsion.rig.encoder import MOTOR_GEOMETRY, EncoderGeometry
from torsion.rig.errors import RigConfigError
from torsion.sim import PlantSim


class RigPlant(PlantSim):
    """The chain under the drive: a :class:`torsion.sim.PlantSim` (duty input, period ``step_s``,
    disabled while the bridge is open), advanced lazily to the time it is asked about."""

    def __init__(self, params: DriveParams, step_s: float = 1e-4, t0_s: float = 0.0) -> None:
        if params.motor is None:
            raise RigConfigError("the rig emulator needs a parameter set with motor electrics ('motor' key)")
        step_s = number(step_s, "step_s", kind="emulator option", error=RigConfigError, positive=True)
        # the delay as a queue of the drive's inputs, not as the sampled model's delay states (40 states
        # of 4 ms at 0.1 ms: an interpreted step would be O(states^2) and fall behind real time)
        self.delay_s = float(params.delay_s)
        super().__init__(ChainModel(dataclasses.replace(params, delay_s=0.0), input="duty"), step_s, t0_s=t0_s)
        self.step_s = self.T
        self._queue: collections.deque[tuple[float, float, bool]] = collections.deque()
        self.hold(0.0, enabled=False)

    @property
    def duty(self) -> float:
        """Duty applied to the bridge (0 while disabled)."""
        return self.u

    @property
    def steps(self) -> int:
        return self.k

    def advance_to(self, t_s: float) -> None:
        while self._queue and self._queue[0][0] <= t_s:     # delayed inputs reaching the bridge by t_s
            t_act, duty, enabled = self._queue.popleft()
            self._advance_to(t_act)
            self.hold(duty, enabled)
        self._advance_to(t_s)

    def _advance_to(self, t_s: float) -> None:
        n = int((t_s - self.t_s) / self.T + 1e-6)    # a time on the grid is that step (not one before, by rounding)
        if n > 0:
            self.advance(n)

    def set_duty(self, t_s: float, duty: float, enabled: bool, *, at_once: bool = False) -> None:
        """The drive executes (duty, enabled) at t_s; it acts on the plant ``delay_s`` later
        (``at_once``: now, the queue dropped: a power cycle)."""
        self.advance_to(t_s)
        if self.delay_s and not at_once:
            self._queue.append((t_s + self.delay_s, duty, enabled))
            return
        self._queue.clear()
        self.hold(duty, enabled)

    def angle_rad(self, t_s: float, index: int) -> float:
        self.advance_to(t_s)
        return float(self.measurement().position[index])

    def velocity_rad_s(self, t_s: float, index: int) -> float:
        self.advance_to(t_s)
        return float(self.measurement().velocity[index])


class Ad4Device:
    """One AD4-B with its encoder on inertia ``index`` of the plant."""

    def __init__(self, plant: RigPlant, index: int, geometry: EncoderGeometry, *,
                 initial_count: int = 0, byte3: str = "ignore") -> None:
        self.plant, self.index, self.geometry, self.byte3 = plant, index, geometry, byte3
        self.offset = int(initial_count)
        self.mode = ad4.MODE_X4
        self._last_count: int | None = None
        self._flags = 0

    def count(self, t_s: float) -> int:
        """24-bit counter value at t_s (quantized angle, wrapped)."""
        c = self.offset + self.geometry.counts(self.plant.angle_rad(t_s, self.index))
        if self._last_count is not None:
            if c >= ad4.COUNTER_MODULUS * (self._last_count // ad4.COUNTER_MODULUS + 1):
                self._flags |= ad4.STATUS_CARRY
            if c < ad4.COUNTER_MODULUS * (self._last_count // ad4.COUNTER_MODULUS):
                self._flags |= ad4.STATUS_BORROW
        self._last_count = c
        return c % ad4.COUNTER_MODULUS

    def handle(self, req: ad4.Ad4Request, raw: bytes, t_s: float) -> bytes:
        if req.command == "ping":
            return ad4.encode_ping_reply()
        if req.command == "read_position":
            return ad4.encode_position_reply(self.count(t_s), byte3=self.byte3)
        if req.command == "read_status":
            c = self.count(t_s)
            st = self._flags
            st |= ad4.STATUS_SIGN if c & 0x800000 else 0
            st |= ad4.STATUS_UP if self.plant.velocity_rad_s(t_s, self.index) >= 0 else 0
            self._flags = 0
            return ad4.encode_status_reply(st)
        # init_counter: preset the count at the present angle
        self.mode = req.mode if req.mode is not None else self.mode
        self.offset = int(req.preset or 0) - self.geometry.counts(self.plant.angle_rad(t_s, self.index))
        self._last_count = None
        return ad4.encode_init_reply(raw)


@dataclasses.dataclass
class DriveEvent:
    """What the drive did with one request (for the emulator's trace)."""

    command: str
    arg: int | None
    applied_duty: float | None = None
    note: str = ""


class MvpDevice:
    """The MVP 2001 at node ``node`` driving the plant open-loop in duty (W)."""

    def __init__(self, plant: RigPlant, node: int = 1, *, encoder: EncoderGeometry | None = None) -> None:
        if not 1 <= int(node) <= 63:
            raise RigConfigError(f"MVP node address must be 1..63, got {node!r}")
        self.plant, self.node = plant, int(node)
        self.encoder = encoder or MOTOR_GEOMETRY
        self.power_up()

    def power_up(self) -> None:
        self.enabled = False
        self.ok_mode = False
        self.checksum_mode = False
        self.err = mvp.ERR_NONE
        self.values: dict[str, int] = {name: 0 for name, s in mvp.COMMANDS.items() if s.kind == "parameter"}
        self.values["SM"] = mvp.DUTY_FULL_SCALE
        self.pos_offset = 0
        self.plant.set_duty(self.plant.t_s, 0.0, False, at_once=True)

    def _duty(self) -> float:
        cap = max(0, min(self.values["SM"], mvp.DUTY_FULL_SCALE)) / mvp.DUTY_FULL_SCALE
        d = mvp.word_to_duty(self.values["W"] & 0xFFF)
        return max(-cap, min(cap, d))

    def _apply(self, t_s: float) -> float:
        duty = self._duty() if self.enabled else 0.0
        self.plant.set_duty(t_s, duty, self.enabled)
        return duty

    def status_word(self, t_s: float) -> int:
        st = 0 if self.enabled else mvp.ST_DISABLED
        if abs(self.plant.velocity_rad_s(t_s, 0)) > 1e-3:
            st |= mvp.ST_MOVING
        return st

    def handle(self, req: mvp.MvpRequest, t_s: float) -> tuple[bytes, DriveEvent | None]:
        """Execute a request; returns (reply bytes, event). Other nodes are ignored."""
        if req.node not in (self.node, mvp.BROADCAST):
            return b"", None
        answer = req.node == self.node
        ev = DriveEvent(req.command, req.arg)
        spec = mvp.COMMANDS.get(req.command)
        ck = self.checksum_mode
        if spec is None:
            self.err = mvp.ERR_UNKNOWN_COMMAND
            ev.note = "unknown command"
            return b"", ev
        if spec.kind == "action":
            if req.command == "EN":
                self.enabled = True
            elif req.command == "DI":
                self.enabled = False
            elif req.command == "AB":
                self.values["W"] = 0
            elif req.command == "HO":
                self.pos_offset = -self.encoder.counts(self.plant.angle_rad(t_s, 0))
            ev.applied_duty = self._apply(t_s)
            return (mvp.encode_ok(checksum_mode=ck) if (self.ok_mode and answer) else b""), ev
        if spec.kind == "query" or req.arg is None:
            if req.arg is not None:
                self.err = mvp.ERR_READ_ONLY
                ev.note = "read-only"
                return b"", ev
            value = self._query(req.command, t_s)
            bits = 4 * spec.width
            value = max(-(1 << (bits - 1)), min((1 << (bits - 1)) - 1, value)) if spec.kind == "query" else value
            return (mvp.encode_value_reply(self.node, value, spec.width, checksum_mode=ck) if answer else b""), ev
        # parameter set: silent
        bits = 4 * spec.width
        if not -(1 << (bits - 1)) <= req.arg < (1 << bits) or (req.command == "W" and not 0 <= req.arg <= 4095):
            self.err = mvp.ERR_BAD_ARGUMENT
            ev.note = "bad argument"
            return b"", ev
        self.values[req.command] = req.arg
        if req.command == "OK":
            self.ok_mode = bool(req.arg)
        elif req.command == "CK":
            self.checksum_mode = bool(req.arg)
        ev.applied_duty = self._apply(t_s)
        return b"", ev

    def _query(self, cmd: str, t_s: float) -> int:
        if cmd in ("POS", "EP"):
            return self.pos_offset + self.encoder.counts(self.plant.angle_rad(t_s, 0))
        if cmd == "AS":  # armature speed, rpm
            return int(round(self.plant.velocity_rad_s(t_s, 0) * self.encoder.gear_ratio * 60 / (2 * math.pi)))
        if cmd == "ST":
            return self.status_word(t_s)
        if cmd == "ERR":
            e, self.err = self.err, mvp.ERR_NONE
            return e
        return self.values[cmd]


__all__ = ["RigPlant", "Ad4Device", "MvpDevice", "DriveEvent"]
