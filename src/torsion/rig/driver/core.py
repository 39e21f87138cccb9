"""RigDriver: the rig's host side on three serial ports, two threads, none of them the ROS executor's.

- :mod:`~torsion.rig.driver.config`: the options and the link budget (what the lines allow);
- :mod:`~torsion.rig.driver.gate`: the command gate and watchdog (which duty the drive should have);
- :mod:`~torsion.rig.driver.encoders`: the encoder cycle thread (both AD4-B at once, pipelined,
  one sample a cycle);
- :mod:`~torsion.rig.driver.drive`: the drive thread (MVP 2001: commands at once, status polled);
- here: the ports and their faults, the threads, diagnostics (``health``).

A lost port (I/O error, or ``lost_after_timeouts`` consecutive timeouts) is a
fault: duty 0 and DI at once (as soon as the drive link allows), the port is
reopened with exponential backoff, and every command answering a sample from
before the reconnect is rejected as stale. A crash of either thread is
reported as fatal, the drive gets W 0 and DI, and the loop stops. The rig
has no current sensor: samples carry no current.
"""
from __future__ import annotations

import contextlib
import dataclasses
import threading
import time
from collections.abc import Callable
from typing import Any

from torsion.rig.driver.config import DriverConfig
from torsion.rig.driver.drive import DriveWorker
from torsion.rig.driver.encoders import EncoderCycle
from torsion.rig.driver.gate import RigGate
from torsion.rig.driver.samples import DriverCounters, RigSample
from torsion.rig.link import SerialPort
from torsion.sched import ask_fifo

#: diagnostics: the loop rate is counted over the samples of the last this many seconds
RATE_WINDOW_S = 2.0


class RigDriver:
    """Runs the rig: ``start()``, ``command(mode, value, state_index)``, ``stop()``."""

    def __init__(self, cfg: DriverConfig, on_sample: Callable[[RigSample], None],
                 on_event: Callable[[str, str], None] | None = None) -> None:
        cfg.validate()
        self.cfg = cfg
        self.on_sample = on_sample
        self.on_event = on_event or (lambda level, msg: None)
        self.clock = time.monotonic
        self.counters = DriverCounters()
        self.lock = threading.Condition()
        self.gate = RigGate(cfg, self.counters, self.clock)
        kw: dict[str, Any] = dict(backoff_initial_s=cfg.backoff_initial_s, backoff_max_s=cfg.backoff_max_s)
        self.ports = {
            "motor_encoder": SerialPort("motor_encoder", cfg.motor_port, cfg.encoder_baud, **kw),
            "load_encoder": SerialPort("load_encoder", cfg.load_port, cfg.encoder_baud, **kw),
            "drive": SerialPort("drive", cfg.drive_port, cfg.drive_baud, **kw),
        }
        self.running = False
        self.fatal = ""
        self._threads: list[threading.Thread] = []
        self.timeouts_in_row = dict.fromkeys(self.ports, 0)
        self._port_up = dict.fromkeys(self.ports, False)    # open and the device answered
        self._reported: dict[str, str] = {}                # port -> the open/answer failure last logged
        self.drive_state = {"enabled_sent": None, "word_sent": None, "status_word": None, "configured": False}
        self.wall_offset_ns = time.time_ns() - int(time.monotonic() * 1e9)
        self.cycle = EncoderCycle(self)
        self.drive = DriveWorker(self)

    # --- public -------------------------------------------------------------------
    def start(self) -> None:
        self.running = True
        self._threads.append(threading.Thread(target=self._guard, args=("drive worker", self.drive.run),
                                              daemon=True, name="rig-drive"))
        self._threads.append(threading.Thread(target=self._guard, args=("encoder cycle", self.cycle.run),
                                              daemon=True, name="rig-cycle"))
        for t in self._threads:
            t.start()

    def stop(self, timeout_s: float = 2.0) -> None:
        """Stop the loop; the drive gets W 0 and DI first when it is reachable."""
        with self.lock:
            self.gate.fault("driver stopping")
            self.lock.notify_all()
        deadline = self.clock() + 0.5
        while self.clock() < deadline and self.ports["drive"].is_open and self.drive_state["enabled_sent"] is not False:
            time.sleep(0.01)
        self.running = False
        with self.lock:
            self.lock.notify_all()
        for t in self._threads:
            t.join(timeout_s)
        for p in self.ports.values():
            p.close()

    def _guard(self, what: str, body: Callable[[], None]) -> None:
        """A driver thread never dies silently: a bug stops the loop and says why ("fatal")."""
        got, how = ask_fifo(self.cfg.rt_priority)     # torsion.sched: for this (the calling) thread
        if self.cfg.rt_priority > 0 and not got:
            self.on_event("warn", f"rt_priority {self.cfg.rt_priority}: {how}")
        try:
            body()
        except Exception as err:  # noqa: BLE001 - reported, then the driver stops
            import traceback
            self.fatal = f"{what} crashed: {type(err).__name__}: {err}"
            with self.lock:
                self.gate.fault(self.fatal)
                self.lock.notify_all()
            self.on_event("fatal", self.fatal + "\n" + traceback.format_exc())
            self.running = False
            with contextlib.suppress(Exception):  # best effort: leave the drive safe
                self.drive.safe_stop()

    def command(self, mode: int, value: float, state_index: int) -> str:
        """Apply a duty command (thread-safe, never blocks on I/O); returns '' or why it was refused."""
        with self.lock:
            why = self.gate.command(int(mode), float(value), int(state_index))
            if not why:
                self.lock.notify_all()
            return why

    def health(self) -> list[dict[str, Any]]:
        """One status per port plus the loop: name, level (0 OK, 1 WARN, 2 ERROR), message, values."""
        out = []
        with self.lock:
            faulted = self.gate.faulted
            tripped = self.gate.watchdog_tripped
        for name, p in self.ports.items():
            level = 0 if p.is_open else 2
            msg = "ok" if p.is_open else (p.last_error or "not open yet")
            if p.is_open and (p.counters.timeouts or p.counters.bad_frames):
                level, msg = 1, "ok (with timeouts or bad frames, counted)"
            out.append({"name": f"rig/{name}", "level": level, "message": msg,
                        "values": {"path": p.path, "baud": p.baud, **dataclasses.asdict(p.counters)}})
        now = self.clock()
        recent = [t for t in self.cycle.sample_times_s[-2000:] if t > now - RATE_WINDOW_S]
        rate = (len(recent) - 1) / (recent[-1] - recent[0]) if len(recent) > 2 and recent[-1] > recent[0] else 0.0
        faulted = self.fatal or faulted
        down = [n for n in self.ports if not self._port_up[n]]
        last = self.cycle.last_sample_s
        if faulted:
            loop_level, loop_msg = 2, f"fault: {faulted}; duty 0, drive disabled"
        elif down:  # no data can flow: say so, and why (a port never opened is no fault, but not ok either)
            loop_level = 2
            loop_msg = f"no data: waiting for {', '.join(down)} (cannot open or no answer: see rig/<port>)"
        elif last is None or now - last > self.stale_after_s():
            loop_level = 2
            loop_msg = ("no data: no sample yet" if last is None else
                        f"no data: no sample for {now - last:.2f} s (missed cycles counted)")
        elif tripped:
            loop_level, loop_msg = 1, "watchdog: no valid command; duty 0, drive disabled"
        else:
            loop_level, loop_msg = 0, "ok"
        out.append({"name": "rig/loop", "level": loop_level, "message": loop_msg,
                    "values": {"rate_hz": round(rate, 2), "link_limit_hz": round(self.cfg.link_limit_hz(), 2),
                               "current_sensor": "none (motor_current is NaN)",
                               "drive_status_word": self.drive_state["status_word"],
                               "drive_enabled": self.drive_state["enabled_sent"],
                               **dataclasses.asdict(self.counters), **self.gate.command_counts()}})
        return out

    def stale_after_s(self) -> float:
        """How long without a sample before the loop reports no data: several reply timeouts, >= 0.5 s."""
        return max(0.5, 5.0 * self.cfg.encoder_timeout_s(), 5.0 * self.cfg.nominal_period_s())

    # --- ports (called from the cycle and drive threads) ------------------------------------
    def open_port(self, name: str) -> bool:
        """Open a port if closed and its backoff allows; a failure is reported once per outage and reason."""
        port = self.ports[name]
        failures = port.counters.open_failures
        if port.try_open():
            return True
        if port.counters.open_failures != failures:
            self.port_failed(name)
        return False

    def port_failed(self, name: str) -> None:
        """A port could not be opened, or its device did not answer: say why on the console (once per
        outage and reason; diagnostics carry it all the time), keep retrying with backoff."""
        reason = self.ports[name].last_error
        if reason and reason != self._reported.get(name):
            self._reported[name] = reason
            what = reason if reason.startswith(name) else f"{name}: {reason}"
            self.on_event("error", f"{what}; no data from the rig until it answers (retrying, backoff up "
                                   f"to {self.cfg.backoff_max_s:g} s)")

    def link_up(self, name: str) -> None:
        """A port is open and its device answered."""
        self.timeouts_in_row[name] = 0
        self._reported.pop(name, None)
        with self.lock:
            self._port_up[name] = True
            if name != "drive":
                self.cycle.port_reopened(name)
            if all(self._port_up.values()) and self.gate.faulted:
                self.gate.recovered()
                self.on_event("info", f"{name} reconnected: all ports up; waiting for a fresh command "
                                      f"(answering sample >= {self.gate.epoch_index})")
            else:
                self.on_event("info", f"{name} open ({self.ports[name].path})")
            self.lock.notify_all()

    def link_down(self, name: str, reason: str) -> None:
        """A port was lost: fault (duty 0, drive disabled), reconnect with backoff."""
        with self.lock:
            self._port_up[name] = False
            if name == "drive":
                self.drive_state.update(enabled_sent=None, word_sent=None, configured=False)
            self.gate.fault(reason)
            self.lock.notify_all()
        self.on_event("error", f"fault: {reason}; duty 0 and drive disabled, reconnecting with backoff")


__all__ = ["RigDriver"]
