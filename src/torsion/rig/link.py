"""One serial port owned by one thread: open with backoff, request/reply, loss detection.

pyserial does the I/O; every failure becomes a counted, typed event
(:class:`~torsion.rig.errors.LinkError` / :class:`~torsion.rig.errors.ReplyTimeout`)
and a lost port is closed and retried with exponential backoff.
"""
from __future__ import annotations

import contextlib
import dataclasses
import select
import time
from collections.abc import Callable
from typing import TypeVar

import serial

from torsion.rig.errors import LinkError, ReplyTimeout
from torsion.rig.frames import Junk

_F = TypeVar("_F")


@dataclasses.dataclass
class LinkCounters:
    opens: int = 0
    open_failures: int = 0
    losses: int = 0            # port vanished / I/O error while open
    timeouts: int = 0          # replies not complete in time
    bad_frames: int = 0        # decoded junk: garbage lines, bad checksums, implausible values
    garbage_bytes: int = 0     # stray bytes found before a request or skipped by the decoder
    requests: int = 0
    replies: int = 0
    late_replies: int = 0      # whole replies that came after their request had timed out (dropped)


class SerialPort:
    """A host-side serial port at ``path`` (8N1, ``baud``)."""

    def __init__(self, name: str, path: str, baud: int, *, backoff_initial_s: float = 0.05,
                 backoff_max_s: float = 2.0, clock: Callable[[], float] = time.monotonic) -> None:
        self.name, self.path, self.baud = name, path, int(baud)
        self.byte_s = 10.0 / self.baud
        self.backoff_initial_s, self.backoff_max_s = backoff_initial_s, backoff_max_s
        self.clock = clock
        self.ser: serial.Serial | None = None
        self.counters = LinkCounters()
        self._backoff_s = backoff_initial_s
        self._next_try_s = 0.0
        self.last_error = ""

    @property
    def is_open(self) -> bool:
        return self.ser is not None

    def try_open(self) -> bool:
        """Open if closed and the backoff allows; True when open."""
        if self.ser is not None:
            return True
        now = self.clock()
        if now < self._next_try_s:
            return False
        try:
            self.ser = serial.Serial(self.path, self.baud, bytesize=8, parity="N", stopbits=1, timeout=0,
                                     write_timeout=1.0, exclusive=True)
            self.ser.reset_input_buffer()
        except (serial.SerialException, OSError, ValueError) as err:
            self.ser = None
            self.counters.open_failures += 1
            self.last_error = f"cannot open {self.path}: {err}"
            self._next_try_s = now + self._backoff_s
            self._backoff_s = min(self._backoff_s * 2.0, self.backoff_max_s)
            return False
        self.counters.opens += 1
        self._backoff_s = self.backoff_initial_s
        self.last_error = ""
        return True

    def lose(self, reason: str) -> None:
        """Close after an I/O failure; the next open waits for the backoff."""
        if self.ser is not None:
            with contextlib.suppress(serial.SerialException, OSError):
                self.ser.close()
        self.ser = None
        self.counters.losses += 1
        self.last_error = reason
        self._next_try_s = self.clock() + self._backoff_s
        self._backoff_s = min(self._backoff_s * 2.0, self.backoff_max_s)

    def close(self) -> None:
        if self.ser is not None:
            with contextlib.suppress(serial.SerialException, OSError):
                self.ser.close()
        self.ser = None

    def _require(self) -> serial.Serial:
        if self.ser is None:
            raise LinkError(f"{self.name}: port {self.path} is not open")
        return self.ser

    def discard_input(self) -> int:
        """Drop stray input (counted as garbage); returns how many bytes."""
        ser = self._require()
        try:
            n = ser.in_waiting
            if n:
                ser.reset_input_buffer()
                self.counters.garbage_bytes += n
            return n
        except (serial.SerialException, OSError) as err:
            self.lose(f"{self.name}: lost ({err})")
            raise LinkError(f"{self.name}: port lost: {err}") from err

    def write(self, data: bytes) -> float:
        """Write a request; returns the clock time just before writing."""
        ser = self._require()
        t = self.clock()
        try:
            ser.write(data)
        except (serial.SerialException, OSError) as err:
            self.lose(f"{self.name}: lost ({err})")
            raise LinkError(f"{self.name}: port lost: {err}") from err
        self.counters.requests += 1
        return t

    def fileno(self) -> int:
        return self._require().fileno()

    def read_available(self) -> bytes:
        """Whatever has arrived (non-blocking); LinkError (port closed) if the port failed."""
        ser = self._require()
        try:
            return ser.read(4096)
        except (serial.SerialException, OSError, ValueError) as err:
            self.lose(f"{self.name}: lost ({err})")
            raise LinkError(f"{self.name}: port lost: {err}") from err

    def count_junk(self, junk: Junk) -> None:
        if junk.reason == "garbage":
            self.counters.garbage_bytes += len(junk.raw)
        else:
            self.counters.bad_frames += 1

    def read_frame(self, decode: Callable[[bytes], tuple[int, _F | Junk | None]], timeout_s: float) -> _F:
        """Read until ``decode`` yields a frame; junk is counted and skipped.

        Raises ReplyTimeout if no frame completes within ``timeout_s``, and
        LinkError if the port fails (it is then closed).
        """
        ser = self._require()
        buf = b""
        deadline = self.clock() + timeout_s
        while True:
            while buf:
                used, frame = decode(buf)
                if used == 0:
                    break
                buf = buf[used:]
                if isinstance(frame, Junk):
                    self.count_junk(frame)
                elif frame is not None:
                    self.counters.replies += 1
                    if buf:
                        self.counters.garbage_bytes += len(buf)
                    return frame
            left = max(deadline - self.clock(), 0.0)
            try:
                # wait on the descriptor (timeout=0 on the port: pyserial's read never
                # blocks, and changing its timeout would re-run tcsetattr every call); past
                # the deadline still take what has arrived (this thread may have been descheduled)
                ready, _, _ = select.select([ser.fileno()], [], [], left)
                chunk = ser.read(4096) if ready else b""
            except (serial.SerialException, OSError, ValueError) as err:
                self.lose(f"{self.name}: lost ({err})")
                raise LinkError(f"{self.name}: port lost: {err}") from err
            if not chunk and left <= 0:
                self.counters.timeouts += 1
                raise ReplyTimeout(f"{self.name}: no complete reply within {timeout_s * 1e3:.1f} ms (got {buf!r})")
            buf += chunk


__all__ = ["SerialPort", "LinkCounters"]
