"""Start and stop installed node executables: for the benchmarks, and shared by the test suites
(tests/torsion_testing.py and tests/conftest.py use ``executable``, ``stop_group`` and ``claim_domain``)."""
from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import tempfile
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import IO, Any, TypeVar

from torsion.errors import TorsionError

T = TypeVar("T")


def executable(package: str, name: str) -> Path:
    """``<prefix>/lib/<package>/<name>``, found like ``ros2 run`` does."""
    try:
        from ament_index_python.packages import get_package_prefix
        prefix = Path(get_package_prefix(package))
    except Exception as err:  # noqa: BLE001 - PackageNotFoundError or no ament index at all
        raise TorsionError(f"package {package!r} not found: source the workspace (. scripts/env.sh)") from err
    exe = prefix / "lib" / package / name
    if not exe.exists():
        raise TorsionError(f"{exe} does not exist: is the workspace built (bash scripts/setup.sh)?")
    return exe


class Proc:
    """One node process in its own session, output to a log file: ``log_dir/<name>.log`` when
    given (kept), else a temp file removed when the process is stopped (its text stays readable
    with ``log()``), so a benchmark leaves no /tmp/torsion-*.log behind. ``pass_fds``: open
    descriptors the process inherits (e.g. :func:`domain_lock_fd`)."""

    def __init__(self, package: str, name: str, params: dict[str, Any] | None = None, args: list[str] | None = None,
                 env: dict[str, Any] | None = None, remap: dict[str, Any] | None = None, cpu: int | None = None,
                 log_dir: Path | str | None = None, pass_fds: tuple[int, ...] = ()) -> None:
        cmd = [str(executable(package, name)), *(args or [])]
        ros = []
        for k, v in (params or {}).items():
            ros += ["-p", f"{k}:={_ros_value(v)}"]
        for k, v in (remap or {}).items():
            ros += ["-r", f"{k}:={v}"]
        if ros:
            cmd += ["--ros-args", *ros]
        if log_dir is None:
            fd, path = tempfile.mkstemp(prefix=f"torsion-{name}-", suffix=".log")
            os.close(fd)
            self.log_path, self._temp = Path(path), True
        else:
            self.log_path, self._temp = Path(log_dir) / f"{name}.log", False
        self._text: str | None = None
        self._fh = open(self.log_path, "w")
        pin = None if cpu is None or len(os.sched_getaffinity(0)) < 2 else (lambda: os.sched_setaffinity(0, {cpu}))
        self.popen = subprocess.Popen(cmd, stdout=self._fh, stderr=subprocess.STDOUT, start_new_session=True,
                                      env={**os.environ, **(env or {})}, preexec_fn=pin, pass_fds=pass_fds)
        self.name = name

    @property
    def pid(self) -> int:
        return self.popen.pid

    def log(self) -> str:
        if self._text is not None:
            return self._text
        self._fh.flush()
        return self.log_path.read_text(errors="replace")

    def wait(self, timeout: float) -> int:
        try:
            return self.popen.wait(timeout)
        except subprocess.TimeoutExpired:
            self.stop()
            raise TorsionError(f"{self.name} did not finish within {timeout:g} s; log:\n{self.log()[-2000:]}") from None

    def stop(self) -> int | None:
        stop_group(self.popen)
        if self._text is None:
            self._fh.close()
            self._text = self.log_path.read_text(errors="replace")
            if self._temp:
                self.log_path.unlink(missing_ok=True)
        return self.popen.returncode

    def __enter__(self) -> Proc:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def stop_group(popen: subprocess.Popen[bytes], timeout: float = 5.0, kill_timeout: float = 5.0) -> int | None:
    """Stop a process started with ``start_new_session``: SIGINT to its group (a clean stop), SIGKILL
    to the group if it has not exited within ``timeout``; returns its exit code."""
    if popen.poll() is None:
        for sig, wait in ((signal.SIGINT, timeout), (signal.SIGKILL, kill_timeout)):
            try:
                os.killpg(popen.pid, sig)
            except ProcessLookupError:
                break
            try:
                popen.wait(wait)
                break
            except subprocess.TimeoutExpired:
                continue
    return popen.returncode


_DOMAIN_LOCKS: dict[int, IO[str]] = {}
_DOMAIN_LAST: int | None = None


def claim_domain(lo: int = 101, hi: int = 200, *, honour_env: bool = True, seed: int | None = None,
                 set_env: bool = True) -> int:
    """Give this run a ROS_DOMAIN_ID of its own (with ``honour_env``, unless one is set) and set it.

    Claimed with an flock'ed /tmp file held for the life of the process: benchmarks use 101..200,
    test sessions 1..100 (``honour_env=False``: tests always isolate themselves), so a stray node on
    the default domain 0 cannot answer a run's states. ``seed``: try the ids in a shuffled order
    (concurrent sessions then rarely race for the same one). Every claim of a process is kept (a
    second claim never releases the first); ``set_env=False`` claims a domain for children started
    with an explicit environment (campaign members) and leaves this process's ROS_DOMAIN_ID as it is.
    """
    global _DOMAIN_LAST
    if honour_env and os.environ.get("ROS_DOMAIN_ID"):
        return int(os.environ["ROS_DOMAIN_ID"])
    import fcntl
    import random
    ids = list(range(lo, hi + 1))
    if seed is not None:
        random.Random(seed).shuffle(ids)
    for i in ids:
        if i in _DOMAIN_LOCKS:
            continue
        fh = open(f"/tmp/torsion-ros-domain-{i}.lock", "w")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            continue
        _DOMAIN_LOCKS[i] = fh
        _DOMAIN_LAST = i
        if set_env:
            os.environ["ROS_DOMAIN_ID"] = str(i)
        return i
    raise TorsionError(f"no free ROS_DOMAIN_ID in {lo}..{hi}")


def domain_lock_fd(domain: int | None = None) -> int | None:
    """The file descriptor of this process's ``claim_domain`` lock of ``domain`` (default: the last
    claimed; None when not claimed here): a child started with it (``Proc(..., pass_fds=(fd,))``)
    holds the claim for as long as it lives."""
    key = _DOMAIN_LAST if domain is None else domain
    fh = None if key is None else _DOMAIN_LOCKS.get(key)
    return None if fh is None else fh.fileno()


def _ros_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ",".join(_ros_value(x) for x in v) + "]"
    return str(v)


def median_min_max(values: Iterable[float]) -> tuple[float, float, float]:
    """(median, min, max) of repeated measurements."""
    import statistics
    v = [float(x) for x in values]
    return statistics.median(v), min(v), max(v)


def peek_figures(path: Path | str) -> dict[str, Any] | None:
    """What a node's figures file holds now (one it rewrites while it runs), None before it is there."""
    try:
        figs: dict[str, Any] = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None
    return figs


def wait_until(proc: Proc, probe: Callable[[], T | None], what: str, timeout: float, poll_s: float = 0.02) -> T:
    """``probe()``'s first value that is not None (or false), polled while ``proc`` runs; TorsionError
    naming ``what`` with the log's tail when ``proc`` ends or ``timeout`` s pass first."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        got = probe()
        if got:
            return got
        if proc.popen.poll() is not None:
            break
        time.sleep(poll_s)
    raise TorsionError(f"{proc.name}: no {what} within {timeout:g} s:\n{proc.log()[-2000:]}")


def wait_in_log(proc: Proc, pattern: str, timeout: float) -> re.Match[str]:
    """The first match of ``pattern`` in ``proc``'s log (a start-up line, never a figure)."""
    return wait_until(proc, lambda: re.search(pattern, proc.log()), f"{pattern!r} in its log", timeout)


def read_figures(path: Path | str, proc: Proc) -> dict[str, Any]:
    """The figures ``proc`` wrote as JSON at its end (its ``stats_file``: what a benchmark reads, never
    its log text); TorsionError with the log's tail when it wrote none."""
    try:
        figs: dict[str, Any] = json.loads(Path(path).read_text())
    except (OSError, ValueError) as err:
        raise TorsionError(f"{proc.name} wrote no figures to {path} ({err}); log:\n{proc.log()[-2000:]}") from None
    return figs


def wait_all(procs: Iterable[Proc], timeout: float) -> None:
    end = time.monotonic() + timeout
    for p in procs:
        p.wait(max(0.1, end - time.monotonic()))
