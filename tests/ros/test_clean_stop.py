"""A clean stop is quiet: SIGINT or SIGTERM to any node exits 0 with no traceback and no [FATAL].

Every node kind of the bench is started as its own process (installed executables, real DDS),
each in its own namespace so they do not talk to each other except where a pair is meant to:
an idle lockstep plant (waiting for a controller), a running lockstep plant + trivial controller
(the signal lands mid-loop, where rclpy's own handler used to shut the context down under a
publishing callback), a free-running plant, a law's controller, the reference, the analyzer,
the recorder, the player (looping a bag, i.e. inside its playback callback) and the rig driver
on serial ports that do not exist, and a container running a lockstep plant + controller. The
SIGINT round starts them as a non-interactive shell's
background job would (SIGINT ignored at exec, e.g. `scripts/closed_loop.sh`'s `&`).
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from torsion_testing import executable, wait_for

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests" / "core" / "bag"))

pytestmark = pytest.mark.ros

CONFIG = ROOT / "install" / "torsion_control" / "share" / "torsion_control" / "config"


def _bag(path: Path) -> Path:
    from bagmsgs import make_types, state_cdr

    from torsion.bag import BagWriter
    types = make_types()
    with BagWriter(path, types=types) as w:
        w.add_topic("/play/state", "torsion_msgs/msg/State")
        for k in range(200):
            w.write("/play/state", 1_700_000_000_000_000_000 + k * 10_000_000, state_cdr(types, k))
    return path


def _kinds(tmp: Path, tag: str) -> dict[str, tuple[str, str, list[str], str]]:
    """name -> (package, executable, [positional args...] ros args, a log line that says it is up)."""
    ns = lambda n: ["-r", f"__ns:=/{tag}_{n}"]  # noqa: E731
    return {
        "plant_idle": ("torsion_plant", "plant", ns("idle"), "plant lofaro2008"),
        "plant_running": ("torsion_plant", "plant", ns("run") + ["-p", "joint_states_every:=1"], "plant lofaro2008"),
        "trivial_controller": ("torsion_plant", "trivial_controller", ns("run") + ["-p", "kp:=1.0"], ""),
        "plant_realtime": ("torsion_plant", "plant", ns("rt") + ["-p", "mode:=realtime", "-p", "wait_for_subscribers:=0"],
                           "plant lofaro2008"),   # ticking with no reader
        "p_controller": ("torsion_control", "p_controller", ns("ctl") + ["--params-file", str(CONFIG / "p.yaml")],
                         "p law"),
        "reference": ("torsion_control", "reference", ns("ctl") + ["-p", "lockstep:=false"], "free-running"),
        "analyzer": ("torsion_control", "analyzer", ns("an"), "sweep plant_input"),
        "recorder": ("torsion_control", "recorder", ns("rec") + ["-p", f"bag:={tmp / f'{tag}_bag'}"], "recording"),
        "player": ("torsion_control", "player", ["-p", f"bag:={_bag(tmp / f'{tag}_play')}", "-p", "loop:=true",
                                                 "-p", "publish_clock:=false"], "playing"),
        "rig_driver": ("torsion_rig_driver", "driver", ns("rig") + [
            "-p", f"motor_port:={tmp / 'no_such_tty0'}", "-p", f"load_port:={tmp / 'no_such_tty1'}",
            "-p", f"drive_port:={tmp / 'no_such_tty2'}"], "rig driver"),
        # a composed lockstep run (plant + controller on one loop), signalled mid-loop
        "container": ("torsion_ros", "container", ["trivial_controller", "plant", "--ros-args"] + ns("comp"),
                      "plant lofaro2008"),
    }


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_every_node_stops_quietly_with_exit_0(sig, tmp_path):
    kinds = _kinds(tmp_path, sig.name.lower())
    ignore_int = sig == signal.SIGINT

    def pre() -> None:
        if ignore_int:                               # what `cmd &` in a non-interactive shell does
            signal.signal(signal.SIGINT, signal.SIG_IGN)

    procs: dict[str, tuple[subprocess.Popen, Path]] = {}
    try:
        for name, (pkg, exe, ros, _) in kinds.items():
            log = tmp_path / f"{sig.name}-{name}.log"
            fh = open(log, "w")
            args = ros if "--ros-args" in ros else ["--ros-args", *ros]
            procs[name] = (subprocess.Popen([str(executable(pkg, exe)), *args], stdout=fh,
                                            stderr=subprocess.STDOUT, start_new_session=True, preexec_fn=pre), log)
        up = lambda n: kinds[n][3] in procs[n][1].read_text(errors="replace") or procs[n][0].poll() is not None  # noqa: E731
        assert wait_for(lambda: all(up(n) for n in kinds if kinds[n][3]), 90, interval=0.2), \
            {n: procs[n][1].read_text()[-500:] for n in kinds if not up(n)}
        time.sleep(3.0)                  # the lockstep pair matches and runs; the player is mid-playback
        early = {n: p.returncode for n, (p, _) in procs.items() if p.poll() is not None}
        assert not early, f"exited before the signal: {early}"
        for p, _ in procs.values():
            os.killpg(p.pid, sig)
        codes = {}
        for name, (p, _) in procs.items():
            try:
                codes[name] = p.wait(30)
            except subprocess.TimeoutExpired:
                codes[name] = "hung"
        logs = {n: log.read_text(errors="replace") for n, (_, log) in procs.items()}
        bad = {n: (codes[n], logs[n][-1500:]) for n in kinds
               if codes[n] != 0 or "Traceback" in logs[n] or "FATAL" in logs[n] or "RCLError" in logs[n]}
        assert not bad, bad
        # the stop kept what a stop must keep: the recorder closed its bag
        assert (tmp_path / f"{sig.name.lower()}_bag" / "metadata.yaml").exists()
    finally:
        for p, _ in procs.values():
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(5)


def _catches(pid: int, sig: int) -> bool:
    """Whether process ``pid`` has a handler installed for ``sig`` (SigCgt of /proc/<pid>/status)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("SigCgt:"):
            return bool(int(line.split()[1], 16) >> (sig - 1) & 1)
    return False


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
@pytest.mark.parametrize("exe", [("torsion_plant", "plant"), ("torsion_ros", "container")], ids=["plant", "container"])
def test_a_stop_while_the_node_is_still_importing_exits_0(sig, exe, tmp_path):
    """Signalled during its imports (3-4 s idle, ~10 s loaded: rclpy, numpy, python-control, the core),
    as a shell's background job (SIGINT ignored at exec): the executable's handler is installed first
    (torsion_ros.stop.launch), so the stop is kept and the process exits 0 once the imports are done,
    building no node. Before, SIGINT was lost (still running 20 s later), SIGTERM killed it (exit -15),
    and a terminal's Ctrl-C was a KeyboardInterrupt traceback."""
    def pre() -> None:
        if sig == signal.SIGINT:
            signal.signal(signal.SIGINT, signal.SIG_IGN)
    log = tmp_path / "node.log"
    args = ["trivial_controller", "plant"] if exe[1] == "container" else []
    p = subprocess.Popen([str(executable(*exe)), *args, "--ros-args", "-r", "__ns:=/early"], stdout=open(log, "w"),
                         stderr=subprocess.STDOUT, start_new_session=True, preexec_fn=pre)
    try:
        assert wait_for(lambda: p.poll() is not None or _catches(p.pid, sig), 30, interval=0.002), log.read_text()
        # installed before the bulk of the imports: scipy (via the core) is not loaded yet
        mapped = Path(f"/proc/{p.pid}/maps").read_text()
        assert "/scipy/" not in mapped, "the stop handler came only after the node's imports"
        assert p.poll() is None and "plant lofaro2008" not in log.read_text(), log.read_text()   # still importing
        os.killpg(p.pid, sig)
        code = p.wait(60)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(5)
    text = log.read_text()
    assert code == 0 and "Traceback" not in text and "FATAL" not in text, (code, text)
    assert "plant lofaro2008" not in text, text            # stopped before any node was built
