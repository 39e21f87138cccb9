"""The whole rig on pseudo-terminals: two AD4-B readers and one MVP 2001 (docs/rig-protocols.md).

One pty per device; the device end is the master, the host opens the slave
through a stable symlink in the emulator's folder (``motor_encoder``,
``load_encoder``, ``drive``), as udev's ``/dev/serial/by-id`` links do, so a
port that vanishes and comes back (a new pty) is found again by the same path.
A JSON file (``--ports-json``) lists the paths for scripts and tests.

Timing (a single event loop, absolute schedule on ``time.monotonic``):

- a request byte read from the host is taken to finish arriving one byte
  time (10 bits / baud, 8N1) after the previous one;
- a complete request is executed ``turnaround_s`` after its last byte (the
  AD4-B latches its counter when the command byte has arrived);
- reply bytes leave one byte time apart, after the line is free.

The host's configured baud is read from the pty (termios); with
``strict_baud`` a mismatch garbles every byte, as a real UART would.

Faults, per port: random rates (``drop_rate`` per reply byte, ``garbage_rate``
per reply, ``stall_rate`` per request with ``stall_s``) and commands on the
control socket (``<dir>/control``, one JSON datagram each)::

    {"fault": "vanish", "port": "drive", "for_s": 1.0}   # pty closed, link removed, back after for_s
    {"fault": "garbage", "port": "motor_encoder", "count": 3}
    {"fault": "drop", "port": "load_encoder", "count": 2}
    {"fault": "stall", "port": "drive", "for_s": 0.2}
    {"fault": "power_cycle", "port": "drive"}              # drive resets: banner, disabled, W 0

A vanished port is a lost cable or USB adapter: the device keeps its state
(the drive keeps its duty and enable, the counter keeps counting).
``--trace FILE`` writes one JSON line per drive request executed (and per
fault), for tests that check what reached the drive.
"""
from __future__ import annotations

import argparse
import dataclasses
import heapq
import itertools
import json
import os
import random
import selectors
import signal
import socket
import sys
import tempfile
import termios
import threading
import time
import tty
from pathlib import Path
from typing import Any, Callable

from torsion import params as params_mod
from torsion.rig import ad4, mvp
from torsion.rig.devices import Ad4Device, MvpDevice, RigPlant
from torsion.rig.encoder import EncoderGeometry
from torsion.rig.errors import RigConfigError
from torsion.rig.frames import Junk, StreamDecoder

PORT_NAMES = ("motor_encoder", "load_encoder", "drive")
_BAUD_CONST = {getattr(termios, f"B{b}"): b for b in
               (1200, 2400, 4800, 9600, 19200, 38400, 57600, 115200, 230400, 460800, 921600)
               if hasattr(termios, f"B{b}")}


@dataclasses.dataclass
class EmulatorConfig:
    params: str = "lofaro2008"
    drive_pole_rad_s: float | None = None     # None: the parameter set's; 0: none
    supply_voltage: float | None = None       # None: the parameter set's
    encoder_baud: int = 9600
    drive_baud: int = 38400
    encoder_turnaround_s: float = 100e-6
    drive_turnaround_s: float = 200e-6
    node: int = 1
    motor_cpr: int = 1024
    load_cpr: int = 2500
    gear_ratio: float = 6.75
    initial_motor_count: int = 0
    initial_load_count: int = 0
    byte3: str = "ignore"
    step_s: float = 1e-4
    banner: bool = True
    strict_baud: bool = True
    drop_rate: float = 0.0
    garbage_rate: float = 0.0
    stall_rate: float = 0.0
    stall_s: float = 0.05
    seed: int = 0

    def validate(self) -> None:
        for key in ("encoder_baud", "drive_baud"):
            if getattr(self, key) <= 0:
                raise RigConfigError(f"emulator option '{key}' must be > 0, got {getattr(self, key)!r}")
        for key in ("encoder_turnaround_s", "drive_turnaround_s", "stall_s"):
            if not getattr(self, key) >= 0:
                raise RigConfigError(f"emulator option '{key}' must be >= 0 s, got {getattr(self, key)!r}")
        for key in ("drop_rate", "garbage_rate", "stall_rate"):
            if not 0 <= getattr(self, key) <= 1:
                raise RigConfigError(f"emulator option '{key}' must be within 0..1, got {getattr(self, key)!r}")
        if self.byte3 not in ad4.BYTE3_MODES:
            raise RigConfigError(f"emulator option 'byte3' must be one of {ad4.BYTE3_MODES}, got {self.byte3!r}")

    def drive_params(self):
        p = params_mod.load(self.params)
        if p.motor is None:
            raise RigConfigError(f"parameter set {self.params!r} has no motor electrics; the rig needs them")
        motor = p.motor
        if self.drive_pole_rad_s is not None:
            motor = dataclasses.replace(motor, drive_pole_rad_s=self.drive_pole_rad_s or None)
        if self.supply_voltage is not None:
            motor = dataclasses.replace(motor, supply_voltage=float(self.supply_voltage))
        return p.with_motor(motor)


class PtyPort:
    """The device end of one pseudo-terminal, with byte-time pacing and faults."""

    def __init__(self, name: str, link: Path, baud: int, turnaround_s: float, decode: Callable,
                 handle: Callable[[Any, bytes, float], bytes], cfg: EmulatorConfig, rng: random.Random,
                 log: Callable[[dict], None]) -> None:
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
                try:
                    os.close(fd)
                except OSError:
                    pass
        self.master = self.slave = -1
        try:
            self.link.unlink()
        except FileNotFoundError:
            pass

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
                schedule(t_exec, lambda t, fr=frame: self._execute(fr, t))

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


class RigEmulator:
    """Plant + devices + ptys + event loop. ``run()`` until ``stop()`` or a signal."""

    def __init__(self, cfg: EmulatorConfig, folder: Path | None = None, trace: Path | None = None) -> None:
        cfg.validate()
        self.cfg = cfg
        self.folder = Path(folder) if folder else Path(tempfile.mkdtemp(prefix="torsion-rig-"))
        self.folder.mkdir(parents=True, exist_ok=True)
        self.t0 = time.monotonic()
        self.plant = RigPlant(cfg.drive_params(), cfg.step_s, 0.0)
        motor_geo = EncoderGeometry(cfg.motor_cpr, 4, cfg.gear_ratio)
        load_geo = EncoderGeometry(cfg.load_cpr, 4, 1.0)
        self.encoders = {
            "motor_encoder": Ad4Device(self.plant, 0, motor_geo, initial_count=cfg.initial_motor_count, byte3=cfg.byte3),
            "load_encoder": Ad4Device(self.plant, self.plant.m - 1, load_geo, initial_count=cfg.initial_load_count,
                                      byte3=cfg.byte3),
        }
        self.drive = MvpDevice(self.plant, cfg.node, encoder=motor_geo)
        self.rng = random.Random(cfg.seed)
        # the trace is written by a background thread: a file write may block for a long
        # time on a busy disk, and the device loop must never wait for it
        self._trace = open(trace, "w") if trace else None
        self._trace_q: list[str] = []
        self._trace_lock = threading.Lock()
        self._trace_stop = threading.Event()
        self._trace_thread = threading.Thread(target=self._trace_writer, daemon=True) if trace else None
        if self._trace_thread:
            self._trace_thread.start()
        self._events: list[tuple[float, int, Callable[[float], None]]] = []
        self._seq = itertools.count()
        self._stop = False
        self.ports: dict[str, PtyPort] = {}
        for name in ("motor_encoder", "load_encoder"):
            dev = self.encoders[name]
            self.ports[name] = PtyPort(
                name, self.folder / name, cfg.encoder_baud, cfg.encoder_turnaround_s, ad4.decode_request,
                self._encoder_handler(dev), cfg, self.rng, self.log)
        self.ports["drive"] = PtyPort(
            "drive", self.folder / "drive", cfg.drive_baud, cfg.drive_turnaround_s,
            mvp.decode_request,  # checksum presence is checked when executed (CK may change in between)
            self._drive_handler, cfg, self.rng, self.log)
        if cfg.banner:
            self.ports["drive"].send_raw(mvp.BANNER, 0.0)
        self.control_path = self.folder / "control"
        if self.control_path.exists():
            self.control_path.unlink()
        self.control = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.control.bind(str(self.control_path))
        self.control.setblocking(False)
        self.sel = selectors.SelectSelector()  # select(): microsecond timeouts (epoll rounds to ms)
        self.sel.register(self.control, selectors.EVENT_READ, "control")
        for p in self.ports.values():
            self.sel.register(p.master, selectors.EVENT_READ, p)

    # --- helpers --------------------------------------------------------------
    def now_s(self) -> float:
        return time.monotonic() - self.t0

    def log(self, rec: dict) -> None:
        if self._trace:
            line = json.dumps(rec) + "\n"
            with self._trace_lock:
                self._trace_q.append(line)

    def _trace_writer(self) -> None:
        while True:
            stopping = self._trace_stop.wait(0.1)
            with self._trace_lock:
                lines, self._trace_q = self._trace_q, []
            if lines:
                self._trace.write("".join(lines))
                self._trace.flush()
            if stopping:
                return

    def schedule(self, t_s: float, fn: Callable[[float], None]) -> None:
        heapq.heappush(self._events, (t_s, next(self._seq), fn))

    def _encoder_handler(self, dev: Ad4Device):
        def handle(req: ad4.Ad4Request, raw: bytes, t_s: float) -> bytes:
            if req.command == "init_counter":
                raw = ad4.encode_init_counter(req.mode or 0, req.preset or 0)
            return dev.handle(req, raw, t_s)
        return handle

    def _drive_handler(self, req: mvp.MvpRequest, raw: bytes, t_s: float) -> bytes:
        if self.drive.checksum_mode and not req.checksummed:
            self.log({"t_s": round(t_s, 6), "port": "drive", "cmd": req.command, "arg": req.arg,
                      "note": "rejected: no checksum in CK 1 mode"})
            return b""
        reply, ev = self.drive.handle(req, t_s)
        if ev is not None:
            self.log({"t_s": round(t_s, 6), "port": "drive", "cmd": ev.command, "arg": ev.arg,
                      "duty": ev.applied_duty, "enabled": self.drive.enabled, "note": ev.note})
        return reply

    def paths(self) -> dict[str, Any]:
        return {
            "folder": str(self.folder), "control": str(self.control_path),
            **{name: str(p.link) for name, p in self.ports.items()},
            "devices": {name: p.device_path for name, p in self.ports.items()},
            "baud": {name: p.baud for name, p in self.ports.items()},
            "node": self.cfg.node, "pid": os.getpid(),
            "t0_monotonic_s": self.t0,   # trace times t_s are time.monotonic() - t0_monotonic_s
        }

    # --- faults -----------------------------------------------------------------
    def fault(self, spec: dict) -> None:
        kind, name = spec.get("fault"), spec.get("port")
        port = self.ports.get(name)
        if port is None:
            self.log({"t_s": round(self.now_s(), 6), "error": f"unknown port {name!r}", "spec": spec})
            return
        now = self.now_s()
        self.log({"t_s": round(now, 6), "port": name, "fault": kind, **{k: v for k, v in spec.items() if k not in ("fault", "port")}})
        if kind == "vanish":
            if port.is_open:
                self.sel.unregister(port.master)
                port.close()
                port.stats["vanished"] += 1
            self.schedule(now + float(spec.get("for_s", 1.0)), lambda t, p=port: self._reappear(p))
        elif kind == "power_cycle" and name == "drive":
            self.drive.power_up()          # disabled, W 0, OK/CK off
            if self.cfg.banner:
                port.send_raw(mvp.BANNER, now)
        elif kind in ("garbage", "drop"):
            port.forced[kind] += int(spec.get("count", 1))
        elif kind == "stall":
            port.stall_until_s = max(port.stall_until_s, now + float(spec.get("for_s", self.cfg.stall_s)))
            port.stats["stalls"] += 1
        else:
            self.log({"t_s": round(now, 6), "error": f"unknown fault {kind!r}"})

    def _reappear(self, port: PtyPort) -> None:
        if port.is_open:
            return
        port.open()
        port.rx_free_s = port.tx_free_s = self.now_s()
        self.sel.register(port.master, selectors.EVENT_READ, port)
        self.log({"t_s": round(self.now_s(), 6), "port": port.name, "event": "reappeared", "device": port.device_path})

    def _on_control(self) -> None:
        try:
            data = self.control.recv(65536)
        except BlockingIOError:
            return
        try:
            spec = json.loads(data.decode())
        except (ValueError, UnicodeDecodeError):
            self.log({"t_s": round(self.now_s(), 6), "error": "control message is not JSON"})
            return
        self.fault(spec)

    # --- loop ---------------------------------------------------------------
    def stop(self, *_: Any) -> None:
        self._stop = True

    def run(self, duration_s: float = 0.0) -> None:
        while not self._stop:
            now = self.now_s()
            if duration_s and now >= duration_s:
                break
            while self._events and self._events[0][0] <= now:
                t, _, fn = heapq.heappop(self._events)
                fn(t)
            wake = [p.flush_due(now) for p in self.ports.values()]
            if self._events:
                wake.append(self._events[0][0])
            nxt = min((w for w in wake if w is not None), default=now + 0.05)
            timeout = max(0.0, min(nxt - self.now_s(), 0.05))
            for key, _ in self.sel.select(timeout):
                if key.data == "control":
                    self._on_control()
                else:
                    key.data.on_readable(self.now_s(), self.schedule)

    def close(self) -> None:
        for p in self.ports.values():
            p.close()
        try:
            self.control.close()
            self.control_path.unlink()
        except OSError:
            pass
        if self._trace:
            self._trace_stop.set()
            self._trace_thread.join(5)
            self._trace.close()


def send_fault(control_path: str | Path, **spec: Any) -> None:
    """Send one fault command to a running emulator's control socket."""
    with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as s:
        s.sendto(json.dumps(spec).encode(), str(control_path))


class EmulatorProcess:
    """Run the emulator in a child process (for the bench, scripts and tests).

    ``with EmulatorProcess("--encoder-baud", "115200") as emu:`` waits until the
    ports are up; ``emu.info`` holds the paths (see ``RigEmulator.paths``),
    ``emu.fault(...)`` sends a control command, ``emu.trace()`` reads the trace.
    """

    def __init__(self, *args: str, folder: str | Path | None = None, ready_timeout_s: float = 30.0) -> None:
        import subprocess

        self._subprocess = subprocess
        self.folder = Path(folder) if folder else Path(tempfile.mkdtemp(prefix="torsion-emu-"))
        self.folder.mkdir(parents=True, exist_ok=True)
        self.ports_json = self.folder / "ports.json"
        self.trace_path = self.folder / "trace.jsonl"
        self.log_path = self.folder / "emulator.log"
        self.args = [sys.executable, "-m", "torsion.rig.emulator", "--dir", str(self.folder / "ports"),
                     "--ports-json", str(self.ports_json), "--trace", str(self.trace_path), *args]
        self.ready_timeout_s = ready_timeout_s
        self.proc = None
        self.info: dict[str, Any] = {}

    def __enter__(self) -> "EmulatorProcess":
        if self.ports_json.exists():
            self.ports_json.unlink()
        self._log = open(self.log_path, "w")
        self.proc = self._subprocess.Popen(self.args, stdout=self._log, stderr=self._subprocess.STDOUT,
                                           start_new_session=True)
        deadline = time.monotonic() + self.ready_timeout_s
        while not self.ports_json.exists():
            if self.proc.poll() is not None or time.monotonic() > deadline:
                self.__exit__(None, None, None)
                raise RigConfigError(f"emulator did not start: {self.log_path.read_text()[-2000:]}")
            time.sleep(0.02)
        self.info = json.loads(self.ports_json.read_text())
        return self

    def fault(self, **spec: Any) -> None:
        send_fault(self.info["control"], **spec)

    def trace(self) -> list[dict]:
        if not self.trace_path.exists():
            return []
        return [json.loads(line) for line in self.trace_path.read_text().splitlines() if line.strip()]

    def log(self) -> str:
        return self.log_path.read_text(errors="replace") if self.log_path.exists() else ""

    def __exit__(self, *exc: Any) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(5)
            except self._subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        if getattr(self, "_log", None):
            self._log.close()


def build_parser() -> argparse.ArgumentParser:
    d = EmulatorConfig()
    p = argparse.ArgumentParser(prog="emulator", description=__doc__.split("\n\n")[0])
    p.add_argument("--params", default=d.params, help="parameter set name or YAML path (needs motor electrics)")
    p.add_argument("--drive-pole-rad-s", type=float, default=None,
                   help="drive lag pole in rad/s (the thesis found ~70); 0 = none; default: the parameter set's")
    p.add_argument("--supply-voltage", type=float, default=None, help="V at 100 %% duty; default: the parameter set's")
    p.add_argument("--encoder-baud", type=int, default=d.encoder_baud)
    p.add_argument("--drive-baud", type=int, default=d.drive_baud)
    p.add_argument("--encoder-turnaround-s", type=float, default=d.encoder_turnaround_s)
    p.add_argument("--drive-turnaround-s", type=float, default=d.drive_turnaround_s)
    p.add_argument("--node", type=int, default=d.node, help="MVP node address 1..63")
    p.add_argument("--motor-cpr", type=int, default=d.motor_cpr)
    p.add_argument("--load-cpr", type=int, default=d.load_cpr)
    p.add_argument("--gear-ratio", type=float, default=d.gear_ratio, help="motor encoder turns per actuator turn")
    p.add_argument("--initial-motor-count", type=int, default=d.initial_motor_count)
    p.add_argument("--initial-load-count", type=int, default=d.initial_load_count)
    p.add_argument("--byte3", choices=ad4.BYTE3_MODES, default=d.byte3)
    p.add_argument("--step-s", type=float, default=d.step_s, help="plant integration step, s")
    p.add_argument("--no-banner", action="store_true")
    p.add_argument("--no-strict-baud", action="store_true", help="accept any host baud")
    p.add_argument("--drop-rate", type=float, default=0.0)
    p.add_argument("--garbage-rate", type=float, default=0.0)
    p.add_argument("--stall-rate", type=float, default=0.0)
    p.add_argument("--stall-s", type=float, default=d.stall_s)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--dir", default="", help="folder for the port links and the control socket (default: a new temp dir)")
    p.add_argument("--ports-json", default="", help="write the port paths to this JSON file when ready")
    p.add_argument("--trace", default="", help="write a JSON line per drive request / fault to this file")
    p.add_argument("--duration-s", type=float, default=0.0, help="exit after this long (0 = until SIGINT/SIGTERM)")
    p.add_argument("--rt-priority", type=int, default=10,
                   help="SCHED_FIFO priority for the emulator (hardware does not wait for a CPU); 0 = normal "
                        "scheduling; falls back to normal scheduling when not permitted")
    return p


def _set_realtime(priority: int) -> str:
    """Real devices answer on time whatever the host's load: run the emulator at a real-time priority."""
    if priority <= 0:
        return "normal scheduling (--rt-priority 0)"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        return f"SCHED_FIFO priority {priority}"
    except (OSError, AttributeError) as err:
        try:
            os.nice(-10)
            return f"normal scheduling, nice -10 (SCHED_FIFO refused: {err})"
        except OSError:
            return f"normal scheduling (SCHED_FIFO refused: {err})"


def config_from_args(a: argparse.Namespace) -> EmulatorConfig:
    return EmulatorConfig(
        params=a.params, drive_pole_rad_s=a.drive_pole_rad_s, supply_voltage=a.supply_voltage,
        encoder_baud=a.encoder_baud, drive_baud=a.drive_baud, encoder_turnaround_s=a.encoder_turnaround_s,
        drive_turnaround_s=a.drive_turnaround_s, node=a.node, motor_cpr=a.motor_cpr, load_cpr=a.load_cpr,
        gear_ratio=a.gear_ratio, initial_motor_count=a.initial_motor_count, initial_load_count=a.initial_load_count,
        byte3=a.byte3, step_s=a.step_s, banner=not a.no_banner, strict_baud=not a.no_strict_baud,
        drop_rate=a.drop_rate, garbage_rate=a.garbage_rate, stall_rate=a.stall_rate, stall_s=a.stall_s, seed=a.seed)


def main(argv: list[str] | None = None) -> int:
    a = build_parser().parse_args(argv)
    try:
        emu = RigEmulator(config_from_args(a), Path(a.dir) if a.dir else None, Path(a.trace) if a.trace else None)
    except (RigConfigError, params_mod.ParameterError) as err:
        print(f"[FATAL] emulator: {err}", file=sys.stderr, flush=True)
        return 2
    signal.signal(signal.SIGINT, emu.stop)
    signal.signal(signal.SIGTERM, emu.stop)
    sched = _set_realtime(a.rt_priority)
    info = emu.paths()
    pole = emu.plant.model.params.motor.drive_pole_rad_s
    print(f"rig emulator ready: params {a.params}, drive pole {pole if pole else 'none'} rad/s, "
          f"encoders {a.encoder_baud} baud, drive {a.drive_baud} baud node {a.node}; {sched}", flush=True)
    for name in PORT_NAMES:
        print(f"  {name:14s} {info[name]} -> {info['devices'][name]}", flush=True)
    print(f"  {'control':14s} {info['control']}", flush=True)
    if a.ports_json:
        tmp = Path(a.ports_json + ".tmp")
        tmp.write_text(json.dumps(info, indent=1))
        os.replace(tmp, a.ports_json)
    try:
        emu.run(a.duration_s)
    finally:
        stats = {n: p.stats for n, p in emu.ports.items()}
        emu.close()
        print(f"rig emulator stopped after {emu.now_s():.3f} s: {json.dumps(stats)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
