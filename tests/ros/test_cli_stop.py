"""A clean stop of the command line: SIGTERM (or Ctrl-C) to ``torsion sweep`` while its runs go stops
every process it started (the parallel runs' processes, each run's container), says so in one line
and exits 0, no traceback. Before, a SIGTERM killed ``torsion sweep`` alone and left its containers
(and an emulator) running, and Ctrl-C of ``torsion bench soak`` printed a KeyboardInterrupt traceback."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest
import yaml

from torsion_testing import wait_for

pytestmark = pytest.mark.ros


def _ours(tag: str) -> list[str]:
    """Command lines of the live processes that name ``tag`` (this test's folder), this one excluded."""
    out = []
    for pid in os.listdir("/proc"):
        if not pid.isdigit() or int(pid) == os.getpid():
            continue
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as fh:
                cmd = fh.read().replace(b"\0", b" ").decode(errors="replace")
            with open(f"/proc/{pid}/stat") as fh:
                if fh.read().split(") ", 1)[1].startswith("Z"):
                    continue        # a zombie is gone, only not reaped yet
        except OSError:
            continue
        if tag in cmd:
            out.append(cmd)
    return out


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_a_stopped_sweep_stops_every_process_it_started(tmp_path, sig):
    run = {"plant": {"params": "lofaro2008", "period_s": 1e-3},
           "sweep": {"w_min_rad_s": 5.0, "w_max_rad_s": 300.0, "points_per_decade": 40, "amplitude": 0.05,
                     "measure_periods": 20}}
    files = []
    for name in ("a", "b"):
        f = tmp_path / f"{name}.yaml"
        f.write_text(yaml.safe_dump(run))
        files.append(str(f))
    p = subprocess.Popen([sys.executable, "-c", "import sys; from torsion.cli import main; sys.exit(main())",
                          "sweep", *files, "--out", str(tmp_path / "out"), "--jobs", "2"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        # both runs' containers up: processes naming this folder's run logs
        assert wait_for(lambda: sum("torsion_ros" in c and "container" in c for c in _ours(str(tmp_path))) >= 2
                        or p.poll() is not None, 60, interval=0.2), _ours(str(tmp_path))
        assert p.poll() is None, p.communicate()
        time.sleep(1.0)
        p.send_signal(sig)             # to torsion sweep alone (a terminal's Ctrl-C would reach its group)
        out, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert p.returncode == 0, err[-3000:]
    assert "Traceback" not in out + err, (out + err)[-3000:]
    assert "torsion sweep: interrupted" in err, err[-2000:]
    assert wait_for(lambda: not _ours(str(tmp_path)), 10, interval=0.2), _ours(str(tmp_path))
