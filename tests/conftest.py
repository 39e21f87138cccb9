"""Session isolation for every suite.

- A ROS_DOMAIN_ID unique on this machine for this pytest session, claimed with
  an flock'ed file under /tmp so that concurrent sessions never share one, and
  set before anything imports rclpy (subprocess nodes inherit it).
- Discovery limited to localhost.
- ``ros_context``: an rclpy Context per test, shut down afterwards.
- ``spawn``: start an installed executable (``<prefix>/lib/<pkg>/<exe>``, what
  ``ros2 run`` runs) in its own process group; every one is killed at teardown.
"""
from __future__ import annotations

import fcntl
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _claim_domain() -> tuple[int, object]:
    ids = list(range(1, 101))
    random.Random(os.getpid()).shuffle(ids)
    for i in ids:
        fh = open(f"/tmp/torsion-ros-domain-{i}.lock", "w")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return i, fh
        except OSError:
            fh.close()
    raise RuntimeError("no free ROS_DOMAIN_ID in 1..100")


_DOMAIN, _DOMAIN_LOCK = _claim_domain()
os.environ["ROS_DOMAIN_ID"] = str(_DOMAIN)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_LOCALHOST_ONLY", None)
os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
os.environ.setdefault("MPLBACKEND", "Agg")


def pytest_report_header(config):
    return f"torsion bench: ROS_DOMAIN_ID={_DOMAIN}, discovery LOCALHOST"


@pytest.fixture(scope="session")
def ros_domain_id() -> int:
    return _DOMAIN


@pytest.fixture
def ros_context():
    rclpy = pytest.importorskip("rclpy")
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def executable(package: str, name: str) -> Path:
    """Where ``ros2 run package name`` finds the executable."""
    from ament_index_python.packages import get_package_prefix

    return Path(get_package_prefix(package)) / "lib" / package / name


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
        if proc.poll() is None:
            try:
                os.killpg(proc.pid, signal.SIGINT)
            except ProcessLookupError:
                pass
            try:
                proc.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(5)
        return proc.returncode

    def close(self) -> None:
        for p, _ in self.procs:
            self.stop(p, timeout=5)


@pytest.fixture
def spawn(tmp_path):
    s = Spawner(tmp_path)
    yield s
    s.close()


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


sys.path.insert(0, str(ROOT / "tests"))
