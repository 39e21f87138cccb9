"""Issue 22 item 3: identification with the controller in place, on the emulated rig, held to the open-loop floor.

``torsion sweep runs/rig/clid_low.yaml runs/rig/clid_high.yaml`` sweeps the emulated "unknown" rig
(torsion_rig_driver/config/unknown_rig.yaml: not lofaro2008's mechanics, damping to ground, a 70 rad/s
drive lag, the driver's own link latency) under the P of runs/rig/p_unknown_rig.yaml (duty), excited
at the controller's reference, in the open-loop walkthrough's two bands; the recorder writes y, u and
r; ``torsion fit`` on both bags with ``--controller`` identifies the plant as (Y/R)/(U/R), checks the
controller against the recorded command, and fits the walkthrough's model (two inertias behind the
data sheet's electrics, the drive pole, the delay). Floor (the open-loop one, issue 18): J_a, J_L and
K_c within 3 % of the emulator's truth.

The sweep's processes run at nice -10 (as tests/ros/test_fit_rig.py runs its nodes). Marked serial
(it times a real link against the wall clock) and long, as the open-loop rig fits: the
emulated rig's timing depends on the machine's load. Above w_ar the sampled duty is held over the
host's jittered periods (7-16 ms at load 7-10, median 8.7-11.6 ms), the random impulses walk the
actuator by 0.1-0.4 rad against a 0.01-0.03 rad response there, and the points' coherence falls to
0.002-0.6 (measured in this session): the fit then leaves them out and refuses for want of a
resonance, or misses the floor, as the open-loop walkthrough does at load > 8. The test prints the
estimates, the load, the bands' median periods and the points left out, so a miss says why.
Run alone: ./scripts/test.sh --long -k fit_closed_loop_rig.
"""
from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest

pytestmark = [pytest.mark.ros, pytest.mark.long, pytest.mark.serial, pytest.mark.timeout(600)]

from torsion.params import load  # noqa: E402
from torsion_testing import ROOT  # noqa: E402

TRUTH = "torsion_rig_driver/config/unknown_rig.yaml"
FLOOR = 0.03


def _renice_descendants(root: int, nice: int, stop: threading.Event) -> None:
    """Every thread of every process below ``root`` at this niceness, as they start (torsion sweep, the
    emulator, the container of the driver, controller, analyzer and recorder; each part runs in a session
    of its own): a control PC runs its loop ahead of other work, as tests/ros/test_fit_rig.py runs its nodes."""
    done: set[int] = set()
    while not stop.wait(0.3):
        parent: dict[int, int] = {}
        for proc in Path("/proc").iterdir():
            if proc.name.isdigit():
                with contextlib.suppress(OSError, ValueError, IndexError):
                    parent[int(proc.name)] = int((proc / "stat").read_text().rsplit(")", 1)[1].split()[1])
        for pid in parent:
            q = pid
            while q in parent and q != root and q > 1:
                q = parent[q]
            if q != root:
                continue
            try:
                for task in Path(f"/proc/{pid}/task").iterdir():
                    if int(task.name) not in done:
                        os.setpriority(os.PRIO_PROCESS, int(task.name), nice)
                        done.add(int(task.name))
            except (OSError, ValueError):
                pass


def test_closed_loop_identification_on_the_emulated_rig(tmp_path):
    load_before = os.getloadavg()[0]
    t0 = time.monotonic()
    proc = subprocess.Popen(
        ["bash", "-c", ". scripts/env.sh >/dev/null\ntorsion sweep runs/rig/clid_low.yaml runs/rig/clid_high.yaml "
                       f"--jobs 1 --out {tmp_path}"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    stop = threading.Event()
    nicer = threading.Thread(target=_renice_descendants, args=(proc.pid, -10, stop), daemon=True)
    nicer.start()
    try:
        stdout, stderr = proc.communicate(timeout=480)
    finally:
        stop.set()
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
            proc.wait(30)
    sweep_s = time.monotonic() - t0
    bags = [tmp_path / "clid_low", tmp_path / "clid_high"]
    assert all((b / "metadata.yaml").is_file() for b in bags), stdout[-4000:] + stderr[-3000:]
    out = tmp_path / "fit"
    fit = subprocess.run(
        ["bash", "-c", ". scripts/env.sh >/dev/null\ntorsion fit " + " ".join(map(str, bags))
         + " --controller runs/rig/p_unknown_rig.yaml --structure two-inertia --input duty --motor lofaro2008 "
           f"--drive-pole --delay --out {out} --json"],
        cwd=ROOT, capture_output=True, text=True, timeout=120)
    wall_s = time.monotonic() - t0
    load1 = os.getloadavg()[0]
    print(f"sweeps {sweep_s:.0f} s, all {wall_s:.0f} s wall, load {load_before:.1f} -> {load1:.1f}")
    print(fit.stderr[-3000:])
    assert fit.returncode == 0, f"torsion fit refused at load {load1:.1f}: {fit.stderr[-2000:]}"
    doc = json.loads(fit.stdout)
    tp = load(ROOT / TRUTH)
    p = doc["params"]
    got = {"J_a": p["inertias"][0], "J_L": p["inertias"][1], "K_c": p["couplers"][0]["stiffness"]}
    want = {"J_a": tp.inertias[0], "J_L": tp.inertias[1], "K_c": tp.stiffness[0]}
    print(f"{doc['points']} points fitted, {len(doc['left_out'])} left out, dt {[s['dt_s'] for s in doc['sources']]} "
          f"s, pole {doc['drive_pole_rad_s']:.2f} rad/s, delay {doc['delay_s'] * 1e3:.2f} ms, residual "
          f"{doc['residual_gain_db_rms']:.2f} dB {doc['residual_phase_deg_rms']:.1f} deg")
    for k in got:
        print(f"  {k:4s} fitted {got[k]:.6g} truth {want[k]:.6g} ({100 * (got[k] / want[k] - 1):+.2f} %, floor "
              f"{100 * FLOOR:g} %)")
    for c in doc["closed_loop"]:
        print(f"  controller check {c['source']}: {c['check']['max_gain_db']:+.4f} dB, "
              f"{c['check']['max_phase_deg']:+.3f} deg over {c['check']['points']} points")
        assert c["check"]["passed"] and c["controller"]["law"] == "p"
    assert doc["converged"]
    bad = {k: f"{100 * (got[k] / want[k] - 1):+.2f} %" for k in got if not abs(got[k] / want[k] - 1) < FLOOR}
    assert not bad, f"outside the {100 * FLOOR:g} % floor at load {load1:.1f}: {bad}"
