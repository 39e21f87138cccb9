"""Host side of the rig: pipelined poll/command cycle over three serial ports.

Threads (none of them the ROS executor's):

- the cycle thread polls both encoder ports (AD4-B) with non-blocking I/O:
  it discards stray input on each, sends ``01`` to both at the same instant
  and reads both 4-byte counts as they arrive (select), so a cycle lasts one
  encoder transaction (5 bytes on the wire, 5.2 ms at 9600 baud, plus the
  adapter's turnaround), not two, and neither encoder waits for the other;
  the next reads go out as soon as both replies are in, and the counts are
  turned into a :class:`RigSample` for ``on_sample`` while those are on the
  wire, so host processing does not lengthen the cycle;
- one worker for the drive port (MVP 2001): it sends each new duty as soon as
  a command arrives (``W`` is silent, no reply to wait for), polls ``ST``
  every ``status_every_s``, and runs the safety sequence; it never waits for
  an encoder and no encoder waits for it.

Sample time: the AD4-B latches when the command byte has arrived, so a
read's latch time is estimated as the write time plus one byte time; the
sample time is the mean over the two encoders and ``dt_s`` is the measured
difference between consecutive samples.

Angles: see :mod:`torsion.rig.encoder` (position[0] is the actuator angle
at the gearbox output: motor counts / (4 * 1024 * 6.75) turns).
Velocity and acceleration: :class:`~torsion.rig.encoder.PolyEstimator`,
a quadratic least-squares fit over the last ``velocity_window`` samples
evaluated at the newest one (exact for constant acceleration; see its doc).

Safety: no valid command (MODE_DUTY, finite, answering a sample published
since the last fault) within ``command_timeout_s`` -> ``W 0`` then ``DI``.
A lost port (I/O error, or ``lost_after_timeouts`` consecutive timeouts) is a
fault: duty 0 and DI at once (as soon as the drive link allows), the port is
reopened with exponential backoff, and every command answering a sample from
before the reconnect is rejected as stale. The rig has no current sensor:
samples carry no current.
"""
from __future__ import annotations

import dataclasses
import math
import os
import select
import threading
import time
from typing import Callable

import numpy as np

from torsion.rig import ad4, mvp
from torsion.rig.encoder import EncoderGeometry, PolyEstimator, Unwrapper
from torsion.rig.errors import LinkError, ReplyTimeout, RigConfigError
from torsion.rig.frames import Junk
from torsion.rig.link import SerialPort

MODE_DUTY = 2  # torsion_msgs/Command.MODE_DUTY
ENCODERS = ("motor_encoder", "load_encoder")


@dataclasses.dataclass
class DriverConfig:
    motor_port: str = "/dev/ttyUSB0"
    load_port: str = "/dev/ttyUSB1"
    drive_port: str = "/dev/ttyUSB2"
    encoder_baud: int = 9600
    drive_baud: int = 38400
    node: int = 1
    motor_cpr: int = 1024
    load_cpr: int = 2500
    gear_ratio: float = 6.75
    byte3: str = "ignore"
    checksum: bool = False
    reply_timeout_s: float = 0.0        # 0: 3 x the transaction's wire time + 20 ms
    command_timeout_s: float = 0.1
    duty_limit: float = 1.0
    supply_voltage: float = 24.0
    velocity_window: int = 5
    max_speed_rad_s: float = 1000.0     # plausibility bound per shaft, rad/s (1.8 x the 24 V no-load 562 rad/s)
    period_s: float = 0.0               # minimum cycle period; 0 = as fast as the links allow
    status_every_s: float = 0.1
    backoff_initial_s: float = 0.05
    backoff_max_s: float = 2.0
    lost_after_timeouts: int = 5
    rt_priority: int = 0                # SCHED_FIFO priority of the cycle and drive threads (0 = normal)

    def validate(self) -> None:
        if not 1 <= self.node <= 63:
            raise RigConfigError(f"parameter 'node' must be 1..63, got {self.node!r}")
        for k in ("encoder_baud", "drive_baud", "motor_cpr", "load_cpr", "lost_after_timeouts"):
            if getattr(self, k) <= 0:
                raise RigConfigError(f"parameter '{k}' must be > 0, got {getattr(self, k)!r}")
        for k in ("command_timeout_s", "supply_voltage", "max_speed_rad_s", "status_every_s", "backoff_initial_s",
                  "backoff_max_s", "gear_ratio"):
            v = getattr(self, k)
            if not (v > 0 and math.isfinite(v)):
                raise RigConfigError(f"parameter '{k}' must be > 0 and finite, got {v!r}")
        if not 0 < self.duty_limit <= 1:
            raise RigConfigError(f"parameter 'duty_limit' must be within (0, 1], got {self.duty_limit!r}")
        if self.byte3 not in ad4.BYTE3_MODES:
            raise RigConfigError(f"parameter 'byte3' must be one of {ad4.BYTE3_MODES}, got {self.byte3!r}")
        if self.velocity_window < 2:
            raise RigConfigError(f"parameter 'velocity_window' must be >= 2, got {self.velocity_window!r}")
        if self.period_s < 0 or self.reply_timeout_s < 0:
            raise RigConfigError("parameters 'period_s' and 'reply_timeout_s' must be >= 0")

    # --- link figures --------------------------------------------------------
    @property
    def encoder_bytes_per_cycle(self) -> int:
        return ad4.REQUEST_LEN[ad4.READ_POSITION] + ad4.REPLY_LEN["read_position"]

    def drive_bytes_per_cycle(self) -> int:
        return len(mvp.encode_request(self.node, "W", 4095, checksum_mode=self.checksum))

    def link_limit_hz(self) -> float:
        """Cycles per second the busiest port allows on the wire alone (10 bits a byte, 8N1)."""
        enc = self.encoder_bytes_per_cycle * 10.0 / self.encoder_baud
        drv = self.drive_bytes_per_cycle() * 10.0 / self.drive_baud
        return 1.0 / max(enc, drv)

    def encoder_timeout_s(self) -> float:
        # +20 ms: a host (or an emulator sharing a throttled container) may stall that long;
        # a device that really stopped answering costs lost_after_timeouts such waits
        return self.reply_timeout_s or (3.0 * self.encoder_bytes_per_cycle * 10.0 / self.encoder_baud + 20e-3)

    def drive_timeout_s(self) -> float:
        return self.reply_timeout_s or (3.0 * 20 * 10.0 / self.drive_baud + 20e-3)


@dataclasses.dataclass(frozen=True)
class RigSample:
    index: int
    t_s: float                 # monotonic clock, s
    stamp_ns: int              # wall clock (system time), ns
    dt_s: float                # since the previous sample, s (the nominal cycle for the first)
    position_rad: tuple[float, float]
    velocity_rad_s: tuple[float, float]
    acceleration_rad_s2: tuple[float, float]
    duty: float                # duty last sent to the drive (0 while disabled)
    motor_voltage: float       # commanded: duty * supply_voltage, V (not measured)
    counts: tuple[int, int]    # unwrapped counts (motor, load)


@dataclasses.dataclass
class DriverCounters:
    cycles: int = 0
    samples: int = 0
    missed_cycles: int = 0          # a cycle without a sample (timeout, bad frame, port down)
    implausible_reads: int = 0      # reads rejected by the speed bound
    commands: int = 0
    accepted_commands: int = 0
    rejected_commands: int = 0      # wrong mode, non-finite, future index
    stale_commands: int = 0         # answering a sample from before the last fault/reconnect
    saturated_commands: int = 0
    watchdog_trips: int = 0
    faults: int = 0
    drive_status_mismatch: int = 0


class _Commander:
    """What the drive should be doing: the command gate, watchdog and fault epochs (no I/O)."""

    def __init__(self, cfg: DriverConfig, counters: DriverCounters, clock: Callable[[], float]) -> None:
        self.cfg, self.c, self.clock = cfg, counters, clock
        self.duty = 0.0
        self.last_valid_s: float | None = None
        self.epoch_index = 0          # commands answering samples < this are stale
        self.latest_index = -1        # last sample index published
        self.faulted = ""             # reason while a port is down
        self.watchdog_tripped = False

    def command(self, mode: int, value: float, state_index: int) -> str:
        """Gate one command; returns '' when applied, else why not."""
        c = self.c
        c.commands += 1
        if mode != MODE_DUTY:
            c.rejected_commands += 1
            return f"mode {mode} is not MODE_DUTY ({MODE_DUTY}): the rig is driven in duty"
        if not math.isfinite(value):
            c.rejected_commands += 1
            return f"non-finite duty {value!r}"
        if state_index < self.epoch_index:
            c.stale_commands += 1
            return f"stale: answers sample {state_index}, before the last fault/reconnect (sample {self.epoch_index})"
        if state_index > self.latest_index:
            c.rejected_commands += 1
            return f"answers sample {state_index}, not published yet (latest {self.latest_index})"
        lim = self.cfg.duty_limit
        if abs(value) > lim:
            c.saturated_commands += 1
            value = math.copysign(lim, value)
        c.accepted_commands += 1
        self.duty = float(value)
        self.last_valid_s = self.clock()
        self.watchdog_tripped = False
        return ""

    def fault(self, reason: str) -> None:
        if not self.faulted:
            self.c.faults += 1
        self.faulted = reason
        self._new_epoch()

    def recovered(self) -> None:
        self.faulted = ""
        self._new_epoch()

    def _new_epoch(self) -> None:
        self.epoch_index = self.latest_index + 1
        self.duty = 0.0
        self.last_valid_s = None

    def want(self) -> tuple[bool, float]:
        """(enabled, duty) the drive should have now; trips the watchdog."""
        if self.faulted:
            return False, 0.0
        if self.last_valid_s is None:
            return False, 0.0
        if self.clock() - self.last_valid_s > self.cfg.command_timeout_s:
            if not self.watchdog_tripped:
                self.watchdog_tripped = True
                self.c.watchdog_trips += 1
            self.duty = 0.0
            return False, 0.0
        return True, self.duty

    def next_deadline_s(self) -> float | None:
        if self.last_valid_s is None or self.faulted:
            return None
        return self.last_valid_s + self.cfg.command_timeout_s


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
        self._lock = threading.Condition()
        self.cmd = _Commander(cfg, self.counters, self.clock)
        kw = dict(backoff_initial_s=cfg.backoff_initial_s, backoff_max_s=cfg.backoff_max_s)
        self.ports = {
            "motor_encoder": SerialPort("motor_encoder", cfg.motor_port, cfg.encoder_baud, **kw),
            "load_encoder": SerialPort("load_encoder", cfg.load_port, cfg.encoder_baud, **kw),
            "drive": SerialPort("drive", cfg.drive_port, cfg.drive_baud, **kw),
        }
        self.geometry = (EncoderGeometry(cfg.motor_cpr, 4, cfg.gear_ratio), EncoderGeometry(cfg.load_cpr, 4, 1.0))
        self.unwrap = tuple(Unwrapper(ad4.COUNTER_MODULUS) for _ in range(2))
        self.estimators = tuple(PolyEstimator(cfg.velocity_window) for _ in range(2))
        self._running = False
        self.fatal = ""
        self._threads: list[threading.Thread] = []
        self._timeouts_in_row = {n: 0 for n in self.ports}
        self._resync: set[str] = set()
        self._port_up = {n: False for n in self.ports}
        self.drive_state = {"enabled_sent": None, "word_sent": None, "status_word": None, "configured": False}
        self.periods_s: list[float] = []
        self._index = 0
        self._last_t: float | None = None
        self._last_t_accept = [None, None]
        self.wall_offset_ns = time.time_ns() - int(time.monotonic() * 1e9)

    # --- public -------------------------------------------------------------------
    def start(self) -> None:
        self._running = True
        self._threads.append(threading.Thread(target=self._guard, args=(self._drive_worker,), daemon=True,
                                              name="rig-drive"))
        self._threads.append(threading.Thread(target=self._guard, args=(self._cycle_loop,), daemon=True,
                                              name="rig-cycle"))
        for t in self._threads:
            t.start()

    def stop(self, timeout_s: float = 2.0) -> None:
        """Stop the loop; the drive gets W 0 and DI first when it is reachable."""
        with self._lock:
            self.cmd.fault("driver stopping")
            self._lock.notify_all()
        deadline = self.clock() + 0.5
        while self.clock() < deadline and self.ports["drive"].is_open and self.drive_state["enabled_sent"] is not False:
            time.sleep(0.01)
        self._running = False
        with self._lock:
            self._lock.notify_all()
        for t in self._threads:
            t.join(timeout_s)
        for p in self.ports.values():
            p.close()

    def nominal_period_s(self) -> float:
        """The cycle the links allow (wire time of the busiest port) or ``period_s`` if longer."""
        return max(self.cfg.period_s, 1.0 / self.cfg.link_limit_hz())

    def _guard(self, body: Callable[[], None]) -> None:
        """A driver thread never dies silently: a bug stops the loop and says why ("fatal")."""
        if self.cfg.rt_priority > 0:
            try:  # Linux: applies to the calling thread
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.cfg.rt_priority))
            except (OSError, AttributeError) as err:
                self.on_event("warn", f"rt_priority {self.cfg.rt_priority} refused ({err}): normal scheduling")
        try:
            body()
        except Exception as err:  # noqa: BLE001 - reported, then the driver stops
            import traceback
            self.fatal = f"{body.__name__} crashed: {type(err).__name__}: {err}"
            with self._lock:
                self.cmd.fault(self.fatal)
                self._lock.notify_all()
            self.on_event("fatal", self.fatal + "\n" + traceback.format_exc())
            self._running = False
            try:  # best effort: leave the drive safe
                port = self.ports["drive"]
                if port.is_open:
                    self._drive_send(port, "W", 0)
                    self._drive_send(port, "DI")
            except Exception:  # noqa: BLE001
                pass

    def command(self, mode: int, value: float, state_index: int) -> str:
        """Apply a duty command (thread-safe, never blocks on I/O); returns '' or why it was refused."""
        with self._lock:
            why = self.cmd.command(int(mode), float(value), int(state_index))
            if not why:
                self._lock.notify_all()
            return why

    def health(self) -> list[dict]:
        """One status per port plus the loop: name, level (0 OK, 1 WARN, 2 ERROR), message, values."""
        out = []
        with self._lock:
            faulted = self.cmd.faulted
            tripped = self.cmd.watchdog_tripped
        for name, p in self.ports.items():
            level = 0 if p.is_open else 2
            msg = "ok" if p.is_open else (p.last_error or "not open")
            if p.is_open and (p.counters.timeouts or p.counters.bad_frames):
                level, msg = 1, "ok (with timeouts or bad frames, counted)"
            out.append({"name": f"rig/{name}", "level": level, "message": msg,
                        "values": {"path": p.path, "baud": p.baud, **dataclasses.asdict(p.counters)}})
        per = np.diff(self.periods_s[-500:]) if len(self.periods_s) > 2 else np.array([])
        rate = 1.0 / float(np.mean(per)) if per.size else 0.0
        faulted = self.fatal or faulted
        loop_level = 2 if faulted else (1 if tripped else 0)
        loop_msg = (f"fault: {faulted}; duty 0, drive disabled" if faulted else
                    "watchdog: no valid command; duty 0, drive disabled" if tripped else "ok")
        out.append({"name": "rig/loop", "level": loop_level, "message": loop_msg,
                    "values": {"rate_hz": round(rate, 2), "link_limit_hz": round(self.cfg.link_limit_hz(), 2),
                               "current_sensor": "none (motor_current is NaN)",
                               "drive_status_word": self.drive_state["status_word"],
                               "drive_enabled": self.drive_state["enabled_sent"],
                               **dataclasses.asdict(self.counters)}})
        return out

    # --- encoders -------------------------------------------------------------------
    def _encoder_connect(self, name: str, port: SerialPort) -> bool:
        """Open (with backoff) and ping; True when the AD4-B answered."""
        if not port.try_open():
            return False
        try:  # an AD4-B answers a ping: proves the device and the baud
            port.discard_input()
            port.write(ad4.encode_ping())
            port.read_frame(lambda b: ad4.decode_reply(b, "ping"), self.cfg.encoder_timeout_s())
        except ReplyTimeout:
            port.lose(f"{name}: no answer to ping at {port.baud} baud")
            return False
        except LinkError:
            return False
        self._link_up(name)
        return True

    def _start_reads(self) -> dict[int, tuple[str, SerialPort, float]]:
        """Ask both AD4-B at once (discard stray input, send ``01``); returns what is pending."""
        pending: dict[int, tuple[str, SerialPort, float]] = {}
        for name in ENCODERS:
            port = self.ports[name]
            if not port.is_open and not self._encoder_connect(name, port):
                continue
            try:
                if name in self._resync:
                    # after a timeout or a corrupt read the rest of a late reply may still be on
                    # its way: let the line go quiet, then drop it, so the next reply is aligned
                    time.sleep(4 * port.byte_s + 1e-3)
                    self._resync.discard(name)
                port.discard_input()
                t_write = port.write(ad4.encode_read_position())
                pending[port.fileno()] = (name, port, t_write)
            except LinkError as err:
                self._link_down(name, str(err))
        return pending

    def _finish_reads(self, pending: dict[int, tuple[str, SerialPort, float]]
                      ) -> dict[str, tuple[int, float] | None]:
        """Read both replies as they come (non-blocking I/O, select); None where none came."""
        cfg = self.cfg
        pending = dict(pending)
        out: dict[str, tuple[int, float] | None] = {n: None for n in ENCODERS}
        bufs: dict[str, bytes] = {name: b"" for name, _, _ in pending.values()}
        deadline = self.clock() + cfg.encoder_timeout_s()
        decode = lambda b: ad4.decode_reply(b, "read_position", byte3=cfg.byte3)  # noqa: E731
        while pending:
            # past the deadline, still take what has arrived (this thread may have been
            # descheduled): only a reply that is really missing is a timeout
            left = max(deadline - self.clock(), 0.0)
            ready = select.select(list(pending), [], [], left)[0]
            if not ready:
                break
            for fd in ready:
                name, port, t_write = pending[fd]
                try:
                    bufs[name] += port.read_available()
                except LinkError as err:
                    del pending[fd]
                    self._link_down(name, str(err))
                    continue
                while bufs[name]:
                    used, frame = decode(bufs[name])
                    if used == 0:
                        break
                    bufs[name] = bufs[name][used:]
                    if isinstance(frame, Junk):
                        port.count_junk(frame)
                    elif frame is not None:
                        port.counters.replies += 1
                        out[name] = (frame.count, t_write + port.byte_s)
                        self._timeouts_in_row[name] = 0
                        del pending[fd]
                        break
        for fd, (name, port, _) in pending.items():
            port.counters.timeouts += 1
            self._resync.add(name)
            self._timeouts_in_row[name] += 1
            if self._timeouts_in_row[name] >= cfg.lost_after_timeouts:
                port.lose(f"{name}: {self._timeouts_in_row[name]} replies in a row timed out")
                self._link_down(name, port.last_error)
        return out

    def _link_up(self, name: str) -> None:
        self._timeouts_in_row[name] = 0
        with self._lock:
            self._port_up[name] = True
            if name != "drive":
                # the counter kept counting while the link was down: the next delta spans
                # the gap (right while the motion stayed under 2**23 counts); the
                # estimator's window restarts so no velocity is fitted across the gap
                j = 0 if name == "motor_encoder" else 1
                self.estimators[j].reset()
                self._last_t_accept[j] = None
            if all(self._port_up.values()) and self.cmd.faulted:
                self.cmd.recovered()
                self.on_event("info", f"{name} reconnected: all ports up; waiting for a fresh command "
                                      f"(answering sample >= {self.cmd.epoch_index})")
            else:
                self.on_event("info", f"{name} open ({self.ports[name].path})")
            self._lock.notify_all()

    def _link_down(self, name: str, reason: str) -> None:
        with self._lock:
            self._port_up[name] = False
            if name == "drive":
                self.drive_state.update(enabled_sent=None, word_sent=None, configured=False)
            self.cmd.fault(reason)
            self._lock.notify_all()
        self.on_event("error", f"fault: {reason}; duty 0 and drive disabled, reconnecting with backoff")

    # --- cycle --------------------------------------------------------------------
    def _cycle_loop(self) -> None:
        """Pipelined: the next reads go out as soon as the last replies are in, and the
        sample is computed and published while they are on the wire (with ``period_s``,
        the next reads wait for the period instead)."""
        cfg = self.cfg
        pending = self._start_reads()
        t_start = self.clock()
        while self._running:
            got = self._finish_reads(pending)
            if not cfg.period_s:
                pending, t_start = self._start_reads(), self.clock()
            self.counters.cycles += 1
            m, l = got["motor_encoder"], got["load_encoder"]
            if m is None or l is None or not self._publish(m, l):
                self.counters.missed_cycles += 1
                if not all(self.ports[n].is_open for n in ENCODERS):
                    time.sleep(0.005)  # reconnecting: do not spin
            if cfg.period_s:
                rest = t_start + cfg.period_s - self.clock()
                if rest > 0:
                    time.sleep(rest)
                pending, t_start = self._start_reads(), self.clock()

    def _publish(self, m: tuple[int, float], l: tuple[int, float]) -> bool:
        cfg = self.cfg
        t = 0.5 * (m[1] + l[1])
        totals = []
        for j, (raw, tl) in enumerate((m, l)):
            u = self.unwrap[j]
            last = self._last_t_accept[j]
            if u.last_raw is not None and last is not None:
                # the latch times are estimates (write time + 1 byte): allow twice the estimated
                # interval + 2 ms; after a rejection the interval to the last accepted read grows,
                # so a true fast move is accepted a cycle later (no lock-out)
                span = 2.0 * (tl - last) + 2e-3
                u.max_delta = int(cfg.max_speed_rad_s * self.geometry[j].counts_per_rad * span) + 8
            else:
                u.max_delta = 0
            total = u.update(raw)
            if total is None:
                self.counters.implausible_reads += 1
                self._resync.add(ENCODERS[j])
                return False
            totals.append(total)
        self._last_t_accept = [m[1], l[1]]
        pos = tuple(self.geometry[j].angle_rad(totals[j]) for j in range(2))
        vel, acc = zip(*(self.estimators[j].update(t, pos[j]) for j in range(2)))
        with self._lock:
            index = self._index
            self._index += 1
            self.cmd.latest_index = index
            duty = self.drive_state["word_sent"]
        duty_f = mvp.word_to_duty(duty) if (duty is not None and self.drive_state["enabled_sent"]) else 0.0
        # the first sample has no predecessor: it carries the nominal cycle (never 0, which
        # consumers would divide by); every later one the measured interval
        dt = self.nominal_period_s() if self._last_t is None else t - self._last_t
        self._last_t = t
        self.periods_s.append(t)
        if len(self.periods_s) > 20000:
            del self.periods_s[:10000]
        self.counters.samples += 1
        self.on_sample(RigSample(index, t, self.wall_offset_ns + int(t * 1e9), dt, pos, tuple(vel), tuple(acc),
                                 duty_f, duty_f * cfg.supply_voltage, tuple(totals)))
        return True

    # --- drive --------------------------------------------------------------------
    def _drive_send(self, port: SerialPort, cmd: str, arg: int | None = None, *, plain: bool = False) -> None:
        port.write(mvp.encode_request(self.cfg.node, cmd, arg, checksum_mode=self.cfg.checksum and not plain))

    def _drive_query(self, port: SerialPort, cmd: str, timeout_s: float | None = None) -> int:
        port.discard_input()
        self._drive_send(port, cmd)
        ck = self.cfg.checksum
        while True:
            reply = port.read_frame(lambda b: mvp.decode_reply(b, checksum_mode=ck),
                                    timeout_s or self.cfg.drive_timeout_s())
            if reply.kind == "value":
                if reply.node != self.cfg.node:
                    port.counters.bad_frames += 1
                    continue
                return int(reply.signed)
            # banner (drive power-cycled) or OK: keep reading for the value

    def _drive_configure(self, port: SerialPort) -> None:
        """After (re)connect: safe state first (W 0, DI), then options, then prove the drive answers."""
        cfg = self.cfg
        if cfg.checksum:
            self._drive_send(port, "CK", 1, plain=True)
            self._drive_send(port, "CK", 1)
        else:
            self._drive_send(port, "CK", 0, plain=True)
        self._drive_send(port, "W", 0)
        self._drive_send(port, "DI")
        self._drive_send(port, "SM", mvp.duty_to_word(cfg.duty_limit))
        # the configuration burst is still on the wire ahead of ST: allow it time
        st = self._drive_query(port, "ST", max(self.cfg.drive_timeout_s(), 0.1))
        self.drive_state.update(enabled_sent=False, word_sent=0, status_word=st, configured=True)

    def _drive_worker(self) -> None:
        port = self.ports["drive"]
        cfg = self.cfg
        next_status_s = 0.0
        while self._running:
            if not port.is_open or not self.drive_state["configured"]:
                if not port.try_open():
                    time.sleep(0.01)
                    continue
                try:
                    self._drive_configure(port)
                except LinkError as err:
                    if port.is_open:
                        port.lose(f"drive: no answer at node {cfg.node}, {port.baud} baud ({err})")
                    self._link_down("drive", port.last_error or str(err))
                    continue
                self._link_up("drive")
            with self._lock:
                enabled, duty = self.cmd.want()
                word = mvp.duty_to_word(duty)
                st = self.drive_state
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
                now = self.clock()
                if not actions and now < next_status_s:
                    deadline = self.cmd.next_deadline_s()
                    wait = min(next_status_s - now, 0.05)
                    if deadline is not None and deadline > now:
                        wait = min(wait, deadline - now + 1e-4)
                    self._lock.wait(max(wait, 0.0))
                    continue
            try:
                for cmd, arg in actions:
                    self._drive_send(port, cmd, arg)
                    with self._lock:
                        if cmd == "W":
                            st["word_sent"] = arg
                        elif cmd in ("EN", "DI"):
                            st["enabled_sent"] = cmd == "EN"
                            if cmd == "DI" and self.cmd.watchdog_tripped:
                                self.on_event("warn", "watchdog: no valid command within "
                                                      f"{cfg.command_timeout_s:g} s: duty 0, drive disabled")
                queried = False
                if self.clock() >= next_status_s:
                    queried = True
                    next_status_s = self.clock() + cfg.status_every_s
                    status = self._drive_query(port, "ST")
                    st["status_word"] = status
                    drive_enabled = not (status & mvp.ST_DISABLED)
                    if st["enabled_sent"] is not None and drive_enabled != st["enabled_sent"]:
                        # e.g. the drive was power-cycled (disabled, W 0): resend W and EN/DI
                        self.counters.drive_status_mismatch += 1
                        st["enabled_sent"] = None
                        st["word_sent"] = None
                        self.on_event("warn", f"drive status {status:#06x} disagrees with what was sent: resending")
            except ReplyTimeout:
                self._timeouts_in_row["drive"] += 1
                if self._timeouts_in_row["drive"] >= cfg.lost_after_timeouts:
                    port.lose(f"drive: {self._timeouts_in_row['drive']} status replies in a row timed out")
                    self._link_down("drive", port.last_error)
            except LinkError as err:
                self._link_down("drive", str(err))
            else:
                if queried:
                    self._timeouts_in_row["drive"] = 0


__all__ = ["DriverConfig", "RigDriver", "RigSample", "DriverCounters", "MODE_DUTY"]
