"""What every protocol decoder returns, and a stream wrapper that counts junk.

A decoder is a pure function ``decode(buffer) -> (bytes_used, frame or None)``:
``None`` with ``bytes_used == 0`` means "need more bytes"; a :class:`Junk`
frame means ``bytes_used`` bytes were skipped (garbage, a bad checksum, a
malformed frame) and says why, so a caller can count it.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

GARBAGE = "garbage"
BAD_CHECKSUM = "bad_checksum"
BAD_FRAME = "bad_frame"


@dataclasses.dataclass(frozen=True)
class Junk:
    """Bytes a decoder skipped, and why (``GARBAGE``, ``BAD_CHECKSUM``, ``BAD_FRAME``)."""

    reason: str
    raw: bytes


Decoder = Callable[[bytes], "tuple[int, Any]"]


@dataclasses.dataclass
class JunkCounters:
    garbage_bytes: int = 0
    bad_checksums: int = 0
    bad_frames: int = 0

    def add(self, junk: Junk) -> None:
        if junk.reason == GARBAGE:
            self.garbage_bytes += len(junk.raw)
        elif junk.reason == BAD_CHECKSUM:
            self.bad_checksums += 1
        else:
            self.bad_frames += 1


class StreamDecoder:
    """Buffers bytes, runs a pure decoder over them, returns good frames, counts junk."""

    def __init__(self, decode: Decoder) -> None:
        self._decode = decode
        self.buffer = bytearray()
        self.counters = JunkCounters()

    def feed(self, data: bytes) -> list[Any]:
        self.buffer += data
        out: list[Any] = []
        while self.buffer:
            used, frame = self._decode(bytes(self.buffer))
            if used == 0:
                break
            del self.buffer[:used]
            if isinstance(frame, Junk):
                self.counters.add(frame)
            elif frame is not None:
                out.append(frame)
        return out

    def clear(self) -> int:
        """Drop what is buffered (e.g. after a timeout); returns how many bytes."""
        n = len(self.buffer)
        self.buffer.clear()
        return n


__all__ = ["Junk", "JunkCounters", "StreamDecoder", "GARBAGE", "BAD_CHECKSUM", "BAD_FRAME"]
