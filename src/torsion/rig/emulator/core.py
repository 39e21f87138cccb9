"""RigEmulator: plant + three devices + their ptys + one event loop (absolute schedule on ``time.monotonic``).

The plant is :class:`torsion.rig.devices.RigPlant` (the chain model with duty
input); the devices are :class:`~torsion.rig.devices.Ad4Device` (x2) and
:class:`~torsion.rig.devices.MvpDevice`, each on a :class:`~torsion.rig.emulator.pty_port.PtyPort`.

Faults, per port: random rates (``drop_rate`` per reply byte, ``garbage_rate``
per reply, ``stall_rate`` per request with ``stall_s``) and commands on the
control socket (``<dir>/control``, one JSON datagram each)::

    {"fault": "vanish", "port": "drive", "for_s": 1.0}   # pty closed, link removed, back after for_s
    {"fault": "garbage", "port": "motor_encoder", "count": 3}
    {"fault": "drop", "port": "load_encoder", "count": 2}
    {"fault": "stall", "port": "drive", "for_s": 0.2}
    {"fault": "power_cycle", "port": "drive"}              # drive resets: banner, disabled, W 0

A vanished port is a lost cable or USB adapter: the device keeps its state
(the drive keeps its duty and enable, the counter keeps counting). A trace
file gets one JSON line per drive request executed (and per fault), for tests
that check what reached the drive.
"""
from __future__ import annotations

import heapq
import itertools
import json
import os
import random
import selectors
import socket
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, cast

from torsion.rig import ad4, mvp
from torsion.rig.devices import Ad4Device, MvpDevice, RigPlant
from torsion.rig.emulator.config import EmulatorConfig
from torsion.rig.emulator.pty_port import PtyPort


class RigEmulator:
    """Plant + devices + ptys + event loop. ``run()`` until ``stop()`` or a signal."""

    def __init__(self, cfg: EmulatorConfig, folder: Path | None = None, trace: Path | None = None) -> None:
        cfg.validate()
        self.cfg = cfg
        self.folder = Path(folder) if folder else Path(tempfile.mkdtemp(prefix="torsion-rig-"))
        self.folder.mkdir(parents=True, exist_ok=True)
        self.t0 = time.monotonic()
        self.plant = RigPlant(cfg.drive_params(), cfg.step_s, 0.0)
        motor_geo, load_geo = cfg.geometry()
        self.encoders = {
            "motor_encoder": Ad4Device(self.plant, 0, motor_geo, initial_count=cfg.initial_motor_count,
                                       byte3=cfg.byte3),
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

    def log(self, rec: dict[str, Any]) -> None:
        if self._trace:
            line = json.dumps(rec) + "\n"
            with self._trace_lock:
                self._trace_q.append(line)

    def _trace_writer(self) -> None:
        trace = self._trace
        if trace is None:  # the writer thread runs only with a trace file
            return
        while True:
            stopping = self._trace_stop.wait(0.1)
            with self._trace_lock:
                lines, self._trace_q = self._trace_q, []
            if lines:
                trace.write("".join(lines))
                trace.flush()
            if stopping:
                return

    def schedule(self, t_s: float, fn: Callable[[float], None]) -> None:
        heapq.heappush(self._events, (t_s, next(self._seq), fn))

    def _encoder_handler(self, dev: Ad4Device) -> Callable[[ad4.Ad4Request, bytes, float], bytes]:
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
    def fault(self, spec: dict[str, Any]) -> None:
        kind, name = spec.get("fault"), spec.get("port")
        port = self.ports.get(cast(str, name))
        if port is None:
            self.log({"t_s": round(self.now_s(), 6), "error": f"unknown port {name!r}", "spec": spec})
            return
        now = self.now_s()
        self.log({"t_s": round(now, 6), "port": name, "fault": kind,
                  **{k: v for k, v in spec.items() if k not in ("fault", "port")}})
        if kind == "vanish":
            if port.is_open:
                self.sel.unregister(port.master)
                port.close()
                port.stats["vanished"] += 1
            def reappear(t: float, p: PtyPort = port) -> None:
                self._reappear(p)
            self.schedule(now + float(spec.get("for_s", 1.0)), reappear)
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
        if self._trace and self._trace_thread:
            self._trace_stop.set()
            self._trace_thread.join(5)
            self._trace.close()


__all__ = ["RigEmulator"]
