"""MicroMo MVP 2001 drive: ASCII protocol (docs/rig-protocols.md), no I/O.

Request ``<node> <CMD> [<arg>]\\r`` (spaces, case-insensitive, decimal
argument). A reply is framed by CR LF on both sides and carries the node and
the value in fixed-width upper-case hex, two's complement for negative values::

    host:   b"4 AC\\r"            device: b"\\r\\n0004 0064\\r\\n"

A parameter command with an argument sets and stays silent; without one it
queries. Actions (EN, DI, M, AB, HO) are silent unless ``OK 1`` was set.
The drive powers up disabled and prints the banner ``MVP2001 Ready``.
Node 0 is broadcast: every drive executes it and none answers.

Checksum mode (``CK 1``): a frame's text is followed by ``#`` and two
characters, ``0x30 + high nibble`` and ``0x30 + low nibble`` of the sum of the
text's bytes mod 256. Uncertain items, documented choices (docs/rig-protocols.md):

- the checksum covers the text between the framing (request: before ``#``;
  reply: after the leading CR LF, before ``#``) and applies in both directions;
- the ``OK 1`` acknowledgement of an action is the frame ``OK``;
- ``W`` (open-loop duty, 0..2047 = 0..+100 %, 4095..2048 = 0..-100 %) is
  accepted in remote mode.
"""
from __future__ import annotations

import dataclasses
import re

from torsion.rig.errors import ProtocolError
from torsion.rig.frames import BAD_CHECKSUM, GARBAGE, Junk

BANNER_TEXT = b"MVP2001 Ready"
BANNER = b"\r\n" + BANNER_TEXT + b"\r\n"
MAX_LINE = 64
BROADCAST = 0
DUTY_FULL_SCALE = 2047


@dataclasses.dataclass(frozen=True)
class CommandSpec:
    name: str
    kind: str        # "action" (silent unless OK 1), "parameter" (set / query), "query" (read only)
    width: int       # hex digits of the reply value (4 or 8)
    doc: str


def _specs(*rows: tuple[str, str, int, str]) -> dict[str, CommandSpec]:
    return {r[0]: CommandSpec(*r) for r in rows}


#: Every command the protocol layer (and the emulator) knows.
COMMANDS = _specs(
    ("EN", "action", 4, "enable the drive"),
    ("DI", "action", 4, "disable the drive"),
    ("M", "action", 4, "start a move to LA (closed-loop mode; emulator: stored, not executed)"),
    ("AB", "action", 4, "abort motion: duty 0"),
    ("HO", "action", 4, "home: position counter 0"),
    ("W", "parameter", 4, "open-loop PWM duty word: 0..2047 = 0..+100 %, 4095..2048 = 0..-100 %"),
    ("SM", "parameter", 4, "PWM cap, 0..2047 = 0..100 %"),
    ("ANO", "parameter", 4, "current limit (drive units)"),
    ("SP", "parameter", 4, "maximum speed"),
    ("AC", "parameter", 4, "acceleration"),
    ("DC", "parameter", 4, "deceleration"),
    ("V", "parameter", 4, "velocity mode set point"),
    ("LA", "parameter", 8, "load absolute target"),
    ("LR", "parameter", 8, "load relative target"),
    ("LL", "parameter", 8, "position limit"),
    ("OK", "parameter", 4, "1: acknowledge silent actions with OK"),
    ("CK", "parameter", 4, "1: checksum mode"),
    ("POS", "query", 8, "actual position, motor encoder counts"),
    ("AS", "query", 4, "actual speed"),
    ("ST", "query", 4, "status word"),
    ("ERR", "query", 4, "last error code"),
    ("EP", "query", 8, "encoder position"),
)

# ST status word bits
ST_MOVING = 1 << 0
ST_IN_POSITION = 1 << 1
ST_VELOCITY_MODE = 1 << 2
ST_FOLLOWING_ERROR = 1 << 7
ST_DISABLED = 1 << 8
ST_RANGE_LIMIT = 1 << 9
ST_ESTOP = 1 << 11
ST_LIMIT_1 = 1 << 13
ST_LIMIT_2 = 1 << 15

# ERR codes of the emulator (the real code table is not public)
ERR_NONE, ERR_UNKNOWN_COMMAND, ERR_BAD_ARGUMENT, ERR_READ_ONLY = 0, 1, 2, 3


@dataclasses.dataclass(frozen=True)
class MvpRequest:
    node: int
    command: str            # upper case
    arg: int | None = None
    checksummed: bool = dataclasses.field(default=False, compare=False)  # carried a (valid) checksum


@dataclasses.dataclass(frozen=True)
class MvpReply:
    kind: str               # "value", "ok", "banner"
    node: int | None = None
    value: int | None = None   # raw unsigned value as sent
    width: int | None = None   # hex digits
    raw: bytes = b""

    @property
    def signed(self) -> int | None:
        """The value as two's complement of its width (4 hex digits = 16 bit, 8 = 32 bit)."""
        if self.value is None or self.width is None:
            return None
        bits = 4 * self.width
        return self.value - (1 << bits) if self.value >= 1 << (bits - 1) else self.value


def checksum(text: bytes) -> bytes:
    """Two characters: 0x30 + high nibble, 0x30 + low nibble of sum(text) mod 256."""
    s = sum(text) & 0xFF
    return bytes([0x30 + (s >> 4), 0x30 + (s & 0x0F)])


def duty_to_word(duty: float) -> int:
    """Duty -1..+1 to the W word (0..2047 forward, 4095..2048 reverse); rounds to 1/2047."""
    if not -1.0 <= duty <= 1.0:
        raise ProtocolError(f"duty must be within -1..+1, got {duty!r}")
    mag = int(round(abs(duty) * DUTY_FULL_SCALE))
    if duty >= 0 or mag == 0:
        return mag
    return 4095 - mag


def word_to_duty(word: int) -> float:
    """Inverse of :func:`duty_to_word`: 0..2047 -> 0..+1, 4095..2048 -> 0..-(2048/2047)."""
    if not 0 <= word <= 4095:
        raise ProtocolError(f"W word must be 0..4095, got {word!r}")
    if word <= DUTY_FULL_SCALE:
        return word / DUTY_FULL_SCALE
    return -min((4095 - word) / DUTY_FULL_SCALE, 1.0)


def _with_checksum(text: bytes, on: bool) -> bytes:
    return text + b"#" + checksum(text) if on else text


# --- host side ---------------------------------------------------------------
def encode_request(node: int, command: str, arg: int | None = None, *, checksum_mode: bool = False) -> bytes:
    """``<node> <CMD> [<arg>]`` + optional checksum + CR."""
    cmd = command.upper()
    if cmd not in COMMANDS:
        raise ProtocolError(f"unknown MVP command {command!r}; known: {sorted(COMMANDS)}")
    if not 0 <= int(node) <= 63:
        raise ProtocolError(f"MVP node must be 0..63 (0 = broadcast), got {node!r}")
    spec = COMMANDS[cmd]
    if arg is not None and spec.kind == "query":
        raise ProtocolError(f"MVP command {cmd} is read-only and takes no argument")
    text = f"{int(node)} {cmd}" + ("" if arg is None else f" {int(arg)}")
    return _with_checksum(text.encode("ascii"), checksum_mode) + b"\r"


_VALUE = re.compile(rb"([0-9A-F]{4}) ([0-9A-F]{8}|[0-9A-F]{4})(?:#([\x30-\x3f]{2}))?\Z")
_OK = re.compile(rb"OK(?:#([\x30-\x3f]{2}))?\Z")


def _next_line(buffer: bytes, sep: bytes, skip: bytes) -> tuple[int, int, bytes | None]:
    """(start, used, line): line between separators, or None when incomplete."""
    start = 0
    while start < len(buffer) and buffer[start] in skip:
        start += 1
    end = buffer.find(sep, start)
    if end < 0:
        return start, start, None
    return start, end + len(sep), bytes(buffer[start:end])


def decode_reply(buffer: bytes, *, checksum_mode: bool = False) -> tuple[int, MvpReply | Junk | None]:
    """Decode one reply line (value, ``OK`` or the banner).

    Framing CR/LF bytes are consumed silently; text before a valid frame on
    the same line is garbage; a line with no valid frame is garbage; a frame
    whose checksum is missing (in checksum mode) or wrong is ``bad_checksum``.
    """
    start, used, line = _next_line(buffer, b"\r\n", b"\r\n")
    if line is None:
        if len(buffer) - start > MAX_LINE:
            return len(buffer), Junk(GARBAGE, bytes(buffer[start:]))
        return start, None
    if line.endswith(BANNER_TEXT):
        if len(line) > len(BANNER_TEXT):
            return start + len(line) - len(BANNER_TEXT), Junk(GARBAGE, line[:-len(BANNER_TEXT)])
        return used, MvpReply("banner", raw=line)
    m = _VALUE.search(line) or _OK.search(line)
    if m is None:
        return used, Junk(GARBAGE, line)
    if m.start() > 0:  # garbage glued to the front of a frame: skip it, decode the frame next
        return start + m.start(), Junk(GARBAGE, line[:m.start()])
    text = line.split(b"#")[0]
    ck = m.groups()[-1]
    if (checksum_mode and ck is None) or (ck is not None and ck != checksum(text)):
        return used, Junk(BAD_CHECKSUM, line)
    if m.re is _OK:
        return used, MvpReply("ok", raw=line)
    return used, MvpReply("value", node=int(m.group(1), 16), value=int(m.group(2), 16),
                          width=len(m.group(2)), raw=line)


# --- device side -------------------------------------------------------------
_REQUEST = re.compile(rb"(\d{1,2}) +([A-Za-z]+)(?: +(-?\d+))? *(?:#([\x30-\x3f]{2}))?\Z")


def decode_request(buffer: bytes, *, checksum_mode: bool = False) -> tuple[int, MvpRequest | Junk | None]:
    """Decode one request line (terminated by CR; a following LF is ignored)."""
    start, used, line = _next_line(buffer, b"\r", b"\r\n")
    if line is None:
        if len(buffer) - start > MAX_LINE:
            return len(buffer), Junk(GARBAGE, bytes(buffer[start:]))
        return start, None
    m = _REQUEST.search(line)
    if m is None:
        return used, Junk(GARBAGE, line)
    if m.start() > 0:
        return start + m.start(), Junk(GARBAGE, line[:m.start()])
    text = line.split(b"#")[0]
    ck = m.group(4)
    if (checksum_mode and ck is None) or (ck is not None and ck != checksum(text.rstrip(b" "))):
        return used, Junk(BAD_CHECKSUM, line)
    arg = None if m.group(3) is None else int(m.group(3))
    return used, MvpRequest(int(m.group(1)), m.group(2).decode("ascii").upper(), arg, checksummed=ck is not None)


def encode_value_reply(node: int, value: int, width: int, *, checksum_mode: bool = False) -> bytes:
    """``CR LF NNNN VVVV CR LF`` with the value in two's complement of ``width`` hex digits."""
    if width not in (4, 8):
        raise ProtocolError(f"MVP reply width must be 4 or 8 hex digits, got {width!r}")
    bits = 4 * width
    if not -(1 << (bits - 1)) <= int(value) < (1 << bits):
        raise ProtocolError(f"MVP value {value!r} does not fit {width} hex digits")
    v = int(value) & ((1 << bits) - 1)
    text = f"{int(node) & 0xFFFF:04X} {v:0{width}X}".encode("ascii")
    return b"\r\n" + _with_checksum(text, checksum_mode) + b"\r\n"


def encode_ok(*, checksum_mode: bool = False) -> bytes:
    return b"\r\n" + _with_checksum(b"OK", checksum_mode) + b"\r\n"


__all__ = [
    "BANNER", "BANNER_TEXT", "BROADCAST", "COMMANDS", "CommandSpec", "MvpRequest", "MvpReply", "checksum",
    "duty_to_word", "word_to_duty", "encode_request", "decode_reply", "decode_request", "encode_value_reply",
    "encode_ok", "ST_DISABLED", "ST_MOVING", "ST_IN_POSITION", "ST_VELOCITY_MODE", "ST_FOLLOWING_ERROR",
    "ST_RANGE_LIMIT", "ST_ESTOP", "ST_LIMIT_1", "ST_LIMIT_2",
]
