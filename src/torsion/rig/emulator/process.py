"""The emulator from outside: in a child process (for the bench, scripts and tests), faults over its socket."""
from __future__ import annotations

import json
import signal
import socket
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from torsion.rig.errors import RigConfigError

if TYPE_CHECKING:
    import subprocess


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
        self.proc: subprocess.Popen[bytes] | None = None
        self.info: dict[str, Any] = {}

    def __enter__(self) -> EmulatorProcess:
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

    def trace(self) -> list[dict[str, Any]]:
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


__all__ = ["EmulatorProcess", "send_fault"]
