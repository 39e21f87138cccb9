"""The drive worker: the MVP 2001's own thread (commands out at once, status polled, safety sequence).

Each accepted command's ``W`` goes out as soon as the gate has it (``W`` is
silent: no reply to wait for); ``ST`` is polled every ``status_every_s``; the
drive never waits for an encoder and no encoder waits for it. What the drive
should have comes from :class:`~torsion.rig.driver.gate.RigGate`: when
not enabled (no command yet, watchdog, fault) ``W 0`` then ``DI``; when
enabled ``W`` then ``EN``. After a (re)connect the drive gets the safe state
first (``W 0``, ``DI``), its options (``CK``, ``SM`` = the duty limit), then
``ST`` must answer. A status that disagrees with what was sent (the drive was
power-cycled) is counted and everything is sent again.
"""
from __future__ import annotations

import time
from typing import cast

from torsion.rig import mvp
from torsion.rig.driver.shared import Shared
from torsion.rig.errors import LinkError, ReplyTimeout
from torsion.rig.link import SerialPort


class DriveWorker:
    """The drive thread's body (``run``); ``d`` is the driver that owns ports, lock, gate and drive_state."""

    def __init__(self, d: Shared) -> None:
        self.d = d

    def send(self, port: SerialPort, cmd: str, arg: int | None = None, *, plain: bool = False) -> None:
        cfg = self.d.cfg
        port.write(mvp.encode_request(cfg.node, cmd, arg, checksum_mode=cfg.checksum and not plain))

    def query(self, port: SerialPort, cmd: str, timeout_s: float | None = None) -> int:
        cfg = self.d.cfg
        port.discard_input()
        self.send(port, cmd)
        ck = cfg.checksum
        while True:
            reply = port.read_frame(lambda b: mvp.decode_reply(b, checksum_mode=ck),
                                    timeout_s or cfg.drive_timeout_s())
            if reply.kind == "value":
                if reply.node != cfg.node:
                    port.counters.bad_frames += 1
                    continue
                return int(cast(int, reply.signed))  # a "value" reply has one
            # banner (drive power-cycled) or OK: keep reading for the value

    def configure(self, port: SerialPort) -> None:
        """After (re)connect: safe state first (W 0, DI), then options, then prove the drive answers."""
        cfg = self.d.cfg
        if cfg.checksum:
            self.send(port, "CK", 1, plain=True)
            self.send(port, "CK", 1)
        else:
            self.send(port, "CK", 0, plain=True)
        self.send(port, "W", 0)
        self.send(port, "DI")
        self.send(port, "SM", mvp.duty_to_word(cfg.duty_limit))
        # the configuration burst is still on the wire ahead of ST: allow it time
        st = self.query(port, "ST", max(cfg.drive_timeout_s(), 0.1))
        self.d.drive_state.update(enabled_sent=False, word_sent=0, status_word=st, configured=True)

    def safe_stop(self) -> None:
        """Best effort after a crash: W 0, DI if the port is open."""
        port = self.d.ports["drive"]
        if port.is_open:
            self.send(port, "W", 0)
            self.send(port, "DI")

    def run(self) -> None:
        d, cfg = self.d, self.d.cfg
        port = d.ports["drive"]
        next_status_s = 0.0
        while d.running:
            if not port.is_open or not d.drive_state["configured"]:
                if not d.open_port("drive"):
                    time.sleep(0.01)
                    continue
                try:
                    self.configure(port)
                except LinkError as err:
                    if port.is_open:
                        port.lose(f"drive: no answer at node {cfg.node}, {port.baud} baud ({err})")
                    d.link_down("drive", port.last_error or str(err))
                    continue
                d.link_up("drive")
            with d.lock:
                enabled, duty = d.gate.want()
                word = mvp.duty_to_word(duty)
                st = d.drive_state
                actions: list[tuple[str, int | None]] = []
                if not enabled:
                    if st["word_sent"] != 0:
                        actions.append(("W", 0))
                    if st["enabled_sent"] is not False:
                        actions.append(("DI", None))
                else:
                    if st["word_sent"] != word:
                        actions.append(("W", word))
                    if st["enabled_sent"] is not True:
                        actions.append(("EN", None))
                now = d.clock()
                if not actions and now < next_status_s:
                    deadline = d.gate.next_deadline_s()
                    wait = min(next_status_s - now, 0.05)
                    if deadline is not None and deadline > now:
                        wait = min(wait, deadline - now + 1e-4)
                    d.lock.wait(max(wait, 0.0))
                    continue
            try:
                for cmd, arg in actions:
                    self.send(port, cmd, arg)
                    with d.lock:
                        if cmd == "W":
                            st["word_sent"] = arg
                        elif cmd in ("EN", "DI"):
                            st["enabled_sent"] = cmd == "EN"
                            if cmd == "DI" and d.gate.watchdog_tripped:
                                d.on_event("warn", "watchdog: no valid command within "
                                                   f"{cfg.command_timeout_s:g} s: duty 0, drive disabled")
                queried = False
                if d.clock() >= next_status_s:
                    queried = True
                    next_status_s = d.clock() + cfg.status_every_s
                    status = self.query(port, "ST")
                    st["status_word"] = status
                    drive_enabled = not (status & mvp.ST_DISABLED)
                    if st["enabled_sent"] is not None and drive_enabled != st["enabled_sent"]:
                        # e.g. the drive was power-cycled (disabled, W 0): resend W and EN/DI
                        d.counters.drive_status_mismatch += 1
                        st["enabled_sent"] = None
                        st["word_sent"] = None
                        d.on_event("warn", f"drive status {status:#06x} disagrees with what was sent: resending")
            except ReplyTimeout:
                d.timeouts_in_row["drive"] += 1
                if d.timeouts_in_row["drive"] >= cfg.lost_after_timeouts:
                    port.lose(f"drive: {d.timeouts_in_row['drive']} status replies in a row timed out")
                    d.link_down("drive", port.last_error)
            except LinkError as err:
                d.link_down("drive", str(err))
            else:
                if queried:
                    d.timeouts_in_row["drive"] = 0


__all__ = ["DriveWorker"]
