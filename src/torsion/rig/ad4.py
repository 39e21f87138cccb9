"""US Digital AD4-B quadrature encoder reader: binary protocol (docs/rig-protocols.md), no I/O.

One AD4-B reads one encoder on its own serial port (8N1, 9600 baud after
power-up). Frames have no terminators; a reply is known only from the request
that asked for it, so the host-side decoder takes what it expects.

=================  ====================================  ==========================
function           host sends                            device replies
=================  ====================================  ==========================
ping               ``41``                                ``34`` ('4')
read position      ``01`` (latches, then reads)          4 bytes, least significant first
initialize         ``22`` mode preset0..preset3          1 byte ("checksum", ignored)
read status        ``55``                                1 byte LS7166 status
=================  ====================================  ==========================

Uncertain items (docs/rig-protocols.md) are options with the documented default:

- ``byte3``: what the 4th position byte means. ``"ignore"`` (default: the
  device sends 0 and the host ignores it) or ``"sign_extend"`` (EPICS reads
  the 4 bytes as a signed 32-bit value, i.e. byte 3 repeats bit 23; the host
  then also *checks* it, which catches some corrupted frames).
- mode byte of the initialize command: ``MODE_X1/X2/X4`` = 1, 2, 4 as
  documented (0 = count/direction, accepted, not emulated); EPICS sends 1..4,
  which agrees for x1, x2, x4. ``accepted_modes`` sets what a device accepts.
- the initialize reply byte: undocumented algorithm; the emulator sends the
  sum of the 6 request bytes mod 256, the host ignores its value.

The counter is a 24-bit LS7166 and wraps; see :func:`torsion.rig.encoder.Unwrapper`.
"""
from __future__ import annotations

import dataclasses

from torsion.rig.errors import ProtocolError
from torsion.rig.frames import BAD_FRAME, GARBAGE, Junk

PING = 0x41
PING_REPLY = 0x34
READ_POSITION = 0x01
INIT_COUNTER = 0x22
READ_STATUS = 0x55
COMMAND_BYTES = {PING: "ping", READ_POSITION: "read_position", INIT_COUNTER: "init_counter", READ_STATUS: "read_status"}
REQUEST_LEN = {PING: 1, READ_POSITION: 1, INIT_COUNTER: 6, READ_STATUS: 1}
REPLY_LEN = {"ping": 1, "read_position": 4, "init_counter": 1, "read_status": 1}

COUNTER_BITS = 24
COUNTER_MODULUS = 1 << COUNTER_BITS
MODE_COUNT_DIR, MODE_X1, MODE_X2, MODE_X4 = 0, 1, 2, 4
DOCUMENTED_MODES = frozenset({MODE_COUNT_DIR, MODE_X1, MODE_X2, MODE_X4})
BYTE3_MODES = ("ignore", "sign_extend")

# LS7166 output status register bits
STATUS_BORROW = 1 << 0
STATUS_CARRY = 1 << 1
STATUS_SIGN = 1 << 3
STATUS_UP = 1 << 4


@dataclasses.dataclass(frozen=True)
class Ad4Request:
    """A host request as the device decodes it."""

    command: str                   # ping, read_position, init_counter, read_status
    mode: int | None = None        # init_counter only
    preset: int | None = None      # init_counter only, 24-bit count


@dataclasses.dataclass(frozen=True)
class Ad4Reply:
    """A device reply as the host decodes it."""

    command: str                   # the request it answers
    count: int | None = None       # read_position: 24-bit count, 0 .. 2**24-1
    status: int | None = None      # read_status: LS7166 status byte
    raw: bytes = b""


def _check_byte3(byte3: str) -> None:
    if byte3 not in BYTE3_MODES:
        raise ProtocolError(f"AD4 option 'byte3' must be one of {BYTE3_MODES}, got {byte3!r}")


# --- host side: encode requests, decode replies ------------------------------
def encode_ping() -> bytes:
    return bytes([PING])


def encode_read_position() -> bytes:
    return bytes([READ_POSITION])


def encode_read_status() -> bytes:
    return bytes([READ_STATUS])


def encode_init_counter(mode: int = MODE_X4, preset: int = 0) -> bytes:
    """Initialize: mode byte then the 24-bit preset as 4 bytes, least significant first."""
    if not 0 <= int(mode) <= 255:
        raise ProtocolError(f"AD4 init mode must be a byte, got {mode!r}")
    if not 0 <= int(preset) < COUNTER_MODULUS:
        raise ProtocolError(f"AD4 preset must be a 24-bit count 0..{COUNTER_MODULUS - 1}, got {preset!r}")
    return bytes([INIT_COUNTER, int(mode)]) + int(preset).to_bytes(4, "little")


def encode_request(command: str, **kw: int) -> bytes:
    """Host request bytes by command name (see ``COMMAND_BYTES``)."""
    if command == "ping":
        return encode_ping()
    if command == "read_position":
        return encode_read_position()
    if command == "read_status":
        return encode_read_status()
    if command == "init_counter":
        return encode_init_counter(**kw)
    raise ProtocolError(f"unknown AD4 command {command!r}; known: {sorted(REPLY_LEN)}")


def decode_reply(buffer: bytes, expect: str, *, byte3: str = "ignore") -> tuple[int, Ad4Reply | Junk | None]:
    """Decode the reply to request ``expect`` from the start of ``buffer``.

    A ping reply is the single byte ``34``: anything before it is garbage.
    Other replies have no redundancy (except byte 3 with ``byte3="sign_extend"``),
    so the caller must flush stale input before each request.
    """
    _check_byte3(byte3)
    if expect not in REPLY_LEN:
        raise ProtocolError(f"unknown AD4 command {expect!r}; known: {sorted(REPLY_LEN)}")
    if expect == "ping":
        if not buffer:
            return 0, None
        i = buffer.find(bytes([PING_REPLY]))
        if i < 0:
            return len(buffer), Junk(GARBAGE, bytes(buffer))
        if i > 0:
            return i, Junk(GARBAGE, bytes(buffer[:i]))
        return 1, Ad4Reply("ping", raw=bytes(buffer[:1]))
    n = REPLY_LEN[expect]
    if len(buffer) < n:
        return 0, None
    raw = bytes(buffer[:n])
    if expect == "read_position":
        count = raw[0] | (raw[1] << 8) | (raw[2] << 16)
        if byte3 == "sign_extend" and raw[3] != (0xFF if count & 0x800000 else 0x00):
            return n, Junk(BAD_FRAME, raw)
        return n, Ad4Reply("read_position", count=count, raw=raw)
    if expect == "read_status":
        return n, Ad4Reply("read_status", status=raw[0], raw=raw)
    return n, Ad4Reply("init_counter", raw=raw)


# --- device side: decode requests, encode replies -----------------------------
def decode_request(buffer: bytes, *, accepted_modes: frozenset[int] = DOCUMENTED_MODES
                   ) -> tuple[int, Ad4Request | Junk | None]:
    """Decode one host request; a run of unknown bytes is one garbage Junk."""
    if not buffer:
        return 0, None
    i = 0
    while i < len(buffer) and buffer[i] not in COMMAND_BYTES:
        i += 1
    if i > 0:
        return i, Junk(GARBAGE, bytes(buffer[:i]))
    cmd = buffer[0]
    n = REQUEST_LEN[cmd]
    if len(buffer) < n:
        return 0, None
    if cmd != INIT_COUNTER:
        return 1, Ad4Request(COMMAND_BYTES[cmd])
    mode = buffer[1]
    preset = int.from_bytes(buffer[2:6], "little") & (COUNTER_MODULUS - 1)
    if mode not in accepted_modes:
        return n, Junk(BAD_FRAME, bytes(buffer[:n]))
    return n, Ad4Request("init_counter", mode=mode, preset=preset)


def encode_ping_reply() -> bytes:
    return bytes([PING_REPLY])


def encode_position_reply(count: int, *, byte3: str = "ignore") -> bytes:
    """4 bytes, least significant first; the count is taken modulo 2**24."""
    _check_byte3(byte3)
    c = int(count) % COUNTER_MODULUS
    top = (0xFF if c & 0x800000 else 0x00) if byte3 == "sign_extend" else 0x00
    return bytes([c & 0xFF, (c >> 8) & 0xFF, (c >> 16) & 0xFF, top])


def encode_status_reply(status: int) -> bytes:
    if not 0 <= int(status) <= 255:
        raise ProtocolError(f"AD4 status must be a byte, got {status!r}")
    return bytes([int(status)])


def encode_init_reply(request: bytes) -> bytes:
    """The emulator's choice for the undocumented init reply: sum of the request bytes mod 256."""
    return bytes([sum(request) & 0xFF])


__all__ = [
    "PING", "PING_REPLY", "READ_POSITION", "INIT_COUNTER", "READ_STATUS", "COUNTER_BITS", "COUNTER_MODULUS",
    "MODE_X1", "MODE_X2", "MODE_X4", "MODE_COUNT_DIR", "DOCUMENTED_MODES", "REQUEST_LEN", "REPLY_LEN",
    "Ad4Request", "Ad4Reply", "encode_ping", "encode_read_position", "encode_read_status", "encode_init_counter",
    "encode_request", "decode_reply", "decode_request", "encode_ping_reply", "encode_position_reply",
    "encode_status_reply", "encode_init_reply",
]
