"""One device's end of a pseudo-terminal: byte-time pacing, turnaround, faults, a stable symlink.

The device end is the master; the host opens the slave through a symlink in
the emulator's folder (as udev's ``/dev/serial/by-id`` links), replaced
atomically when the port vanishes and comes back (a new pty). A request byte
read from the host is taken to finish arriving one byte time (10 bits /
baud, 8N1) after the previous one; a complete request is executed
``turnaround_s`` after its last byte; reply bytes leave one byte time apart
once the line is free. The host's configured baud is read from the pty
(termios); with ``strict_baud`` a mismatch garbles every byte, as a real UART
would.
"""
from __future__ import annotations

import contextlib
import os
import random
import termios
import tty
from collections.abc import Callable
from pathlib import Path
from typing import Any

from torsion.rig.emulator.config import EmulatorConfig
from torsion.rig.frames import Junk, StreamDecoder

_BAUD_CONST = {getattr(termios, f"B{b}"): b for b in
               (1200, 2400, 4800, 9600, 19200, 38400, 57600, 115200, 230400, 460800, 921600)
               if hasattr(termios, f"B{b}")}


class PtyPort:
    """The device end of one pseudo-terminal, with byte-time pacing and faults."""

    def __init__(self, name: str, link: Path, baud: int, turnaround_s: float,
                 decode: Callable[[bytes], tuple[int, Any]],
                 handle: Callable[[Any, bytes, float], bytes], cfg: EmulatorConfig, rng: random.Random,
                 log: Callable[[dict[str, Any]], None]) -> None:
        self.name, self.link, self.baud, self.turnaround_s = name, link, baud, turnaround_s
        self.byte_s = 10.0 / baud
        self.decoder = StreamDecoder(decode)
        self.handle, self.cfg, self.rng, self.log = handle, cfg, rng, log
        self.master = self.slave = -1
        self.rx_free_s = 0.0
        self.tx_free_s = 0.0
        self.tx: list[tuple[float, int]] = []        # (due time, byte), in order
        self.stall_until_s = 0.0
        self.forced = {"garbage": 0, "drop": 0}
        self.stats = {"requests": 0, "replies": 0, "bytes_in": 0, "bytes_out": 0, "dropped": 0,
                      "garbage_sent": 0, "stalls": 0, "vanished": 0, "baud_mismatch_bytes": 0}
        self.open()

    # --- pty lifecycle -------------------------------------------------------
    def open(self) -> None:
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        attrs = termios.tcgetattr(self.slave)
        const = next((c for c, b in _BAUD_CONST.items() if b == self.baud), None)
        if const is not None:
            attrs[4] = attrs[5] = const
            termios.tcsetattr(self.slave, termios.TCSANOW, attrs)
        os.set_blocking(self.master, False)
        tmp = self.link.with_name(self.link.name + ".new")
        if tmp.is_symlink() or tmp.exists():
            tmp.unlink()
        os.symlink(os.ttyname(self.slave), tmp)
        os.replace(tmp, self.link)
        self.tx.clear()
        self.decoder.clear()

    def close(self) -> None:
        for fd in (self.master, self.slave):
            if fd >= 0:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self.master = self.slave = -1
        with contextlib.suppress(FileNotFoundError):
            self.link.unlink()

    @property
    def is_open(self) -> bool:
        return self.master >= 0

    @property
    def device_path(self) -> str:
        return os.readlink(self.link) if self.link.is_symlink() else ""

    def host_baud(self) -> int | None:
        try:
            return _BAUD_CONST.get(termios.tcgetattr(self.master)[4])
        except (termios.error, OSError):
            return None

    # --- traffic -------------------------------------------------------------
    def on_readable(self, now_s: float, schedule: Callable[[float, Callable[[float], None]], None]) -> None:
        try:
            data = os.read(self.master, 4096)
        except BlockingIOError:
            return
        except OSError:  # EIO: no host has the slave open; nothing to read
            return
        if not data:
            return
        self.stats["bytes_in"] += len(data)
        if self.cfg.strict_baud and self.host_baud() not in (None, self.baud):
            self.stats["baud_mismatch_bytes"] += len(data)
            data = bytes(self.rng.randrange(256) for _ in data)
        for b in data:
            self.rx_free_s = max(now_s, self.rx_free_s) + self.byte_s
            for frame in self.decoder.feed(bytes([b])):
                if isinstance(frame, Junk):
                    continue
                t_exec = self.rx_free_s
                if self.cfg.stall_rate and self.rng.random() < self.cfg.stall_rate:
                    self.stall_until_s = max(self.stall_until_s, t_exec + self.cfg.stall_s)
                    self.stats["stalls"] += 1
                self.stats["requests"] += 1
                def execute(t: float, fr: Any = frame) -> None:
                    self._execute(fr, t)
                schedule(t_exec, execute)

    def _execute(self, frame: Any, t_latch_s: float) -> None:
        raw = getattr(frame, "_raw", b"")
        reply = self.handle(frame, raw, t_latch_s)
        if not reply or not self.is_open:
            return
        self.stats["replies"] += 1
        if self.forced["garbage"] or (self.cfg.garbage_rate and self.rng.random() < self.cfg.garbage_rate):
            self.forced["garbage"] = max(0, self.forced["garbage"] - 1)
            junk = bytes(self.rng.randrange(256) for _ in range(self.rng.randint(1, 3)))
            self.stats["garbage_sent"] += len(junk)
            reply = junk + reply
        start = max(t_latch_s + self.turnaround_s, self.tx_free_s, self.stall_until_s)
        for i, b in enumerate(reply):
            if self.forced["drop"] or (self.cfg.drop_rate and self.rng.random() < self.cfg.drop_rate):
                self.forced["drop"] = max(0, self.forced["drop"] - 1)
                self.stats["dropped"] += 1
                continue
            self.tx.append((start + (i + 1) * self.byte_s, b))
        self.tx_free_s = start + len(reply) * self.byte_s

    def send_raw(self, data: bytes, now_s: float) -> None:
        start = max(now_s, self.tx_free_s)
        for i, b in enumerate(data):
            self.tx.append((start + (i + 1) * self.byte_s, b))
        self.tx_free_s = start + len(data) * self.byte_s

    def flush_due(self, now_s: float) -> float | None:
        """Write the bytes due by now; return the next due time."""
        n = 0
        while n < len(self.tx) and self.tx[n][0] <= now_s:
            n += 1
        if n and self.is_open:
            out = bytes(b for _, b in self.tx[:n])
            try:
                os.write(self.master, out)
                self.stats["bytes_out"] += len(out)
            except OSError:
                pass
        del self.tx[:n]
        return self.tx[0][0] if self.tx else None


__all__ = ["PtyPort"]
