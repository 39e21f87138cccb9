"""Helpers shared by the suites: import them with ``from torsion_testing import ...``
(a uniquely named module: ``from conftest import`` can resolve to another
folder's conftest). Starting, stopping and finding executables is
:mod:`torsion.bench._proc`'s, shared with the benchmarks."""
from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path

from torsion.bench._proc import executable, stop_group  # one implementation for benchmarks and tests

ROOT = Path(__file__).resolve().parents[1]


class Spawner:
    def __init__(self, tmp_path: Path) -> None:
        self.procs: list[tuple[subprocess.Popen, Path]] = []
        self.tmp = tmp_path

    def __call__(self, package: str, name: str, *args: str, ros_args: list[str] | None = None,
                 env: dict | None = None) -> subprocess.Popen:
        exe = executable(package, name)
        cmd = [str(exe), *args]
        if ros_args:
            cmd += ["--ros-args", *ros_args]
        log = self.tmp / f"{name}-{len(self.procs)}.log"
        fh = open(log, "w")
        p = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, start_new_session=True,
                             env={**os.environ, **(env or {})})
        self.procs.append((p, log))
        return p

    def log(self, proc: subprocess.Popen) -> str:
        for p, log in self.procs:
            if p is proc:
                return log.read_text(errors="replace")
        return ""

    def stop(self, proc: subprocess.Popen, timeout: float = 10.0) -> int | None:
        return stop_group(proc, timeout)

    def close(self) -> None:
        for p, _ in self.procs:
            self.stop(p, timeout=5)


def rig_walkthrough_lines() -> list[str]:
    """The lines of the README's rig walkthrough ``sh`` block: the tests run it as a user types it."""
    import re
    text = (ROOT / "README.md").read_text()
    sec = text[text.index("## Rig walkthrough"):]
    block = re.search(r"```sh\n(.*?)```", sec, re.S)
    assert block, "the README's rig walkthrough has no sh block"
    return block.group(1).split("\n")


def wait_for(pred, timeout: float, interval: float = 0.01, spin=None):
    """Poll pred() (spinning ``spin()`` between polls) until true or timeout."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if spin is not None:
            spin()
        v = pred()
        if v:
            return v
        if spin is None:
            time.sleep(interval)
    return pred()


def ros_params(**params) -> list[str]:
    """``-p name:=value`` arguments for a node's ``--ros-args``, one pair per keyword."""
    out: list[str] = []
    for k, v in params.items():
        out += ["-p", f"{k}:={v}"]
    return out


def params_file(path: Path, sections: dict) -> Path:
    """A ROS 2 params file keyed by node name (``node: {ros__parameters: {...}}``) at ``path``."""
    import yaml
    path.write_text(yaml.safe_dump({k: {"ros__parameters": v} for k, v in sections.items()}))
    return path


def cdr_by_topic(bag: Path) -> dict[str, list[bytes]]:
    """A bag's serialized messages, topic -> CDR bytes in log-time order."""
    from torsion.bag import read_messages
    out: dict[str, list[bytes]] = {}
    for m in read_messages(bag):
        out.setdefault(m.topic, []).append(bytes(m.cdr))
    return out
