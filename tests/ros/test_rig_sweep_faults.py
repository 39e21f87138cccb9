"""Issue 21 item 6: rig faults during a closed-loop sweep on the emulator, through ``torsion sweep``.

A P loop on the emulated unknown rig (runs/rig/p_unknown_rig.yaml) swept at its reference over six
points (12-50 rad/s), with 1 % of every port's replies corrupted (the run file's ``plant.faults.garbage_rate``),
the motor encoder's port gone for 1 s while point 2 runs and the drive not answering for 1.5 s
while point 4 runs (faults sent to the emulator's control socket when the analyzer's result file
shows the points before them measured). Floors:

- the driver is safe within one watchdog period of each fault: W 0 and DI executed by the drive
  within 0.1 s of the port going (the driver sees it at once) and within ``command_timeout_s`` (1 s)
  of the drive going quiet (5 status replies timed out), and not enabled again until the fault is over;
- the sweep completes and its result marks the points the faults fell in, with the driver's words
  (rig/motor_encoder, rig/drive) or the gap in the samples, and no other point; those points are
  measured again once the fault is over (remeasured >= 1);
- the corrupted replies are resynchronised: every point, the re-measured ones too, is measured
  (coherence >= 0.95; 0.998-0.9999 on a quiet machine, 0.98 at load 3, where the clean points go as low),
  but for a point whose measuring window holds a corrupted count the speed bound cannot see. The AD4-B
  reply has no redundancy: a garbage-prefixed reply decodes as a random count, which passes the bound
  (max_speed_rad_s over 2 x 4 ms + 2 ms: +-44,000 of 2**24 motor counts, +-16,000 load) with
  probability ~0.5 % (motor) and ~0.2 % (load) each, more where the garbage and the count's own bytes
  mix: 0-3 such counts in a run of this test, one-sample spikes of up to 10 rad that the P loop answers
  (a known gap of the rig's protocol, README). They are counted from the bag (a sample more than 0.5 rad
  off the line through its neighbours at their times; the sweep's motion bends it by at most 0.06 rad,
  the drive's re-enable after a fault by about 0.1 rad): at most MAX_SPIKES, and a point whose
  measuring window holds one (or had one LEAD_S before it) is excused from the coherence floor;
- the bag closes: it reads without repair, and the offline recompute (torsion bode's path) gives the
  analyzer's own points (a re-measured point from its last window).

Bauds are raised (encoders 38400, drive 115200) and the loop capped at 4 ms, as in test_rig_e2e.py.
Serial: a real serial link timed against the wall clock.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

pytestmark = [pytest.mark.ros, pytest.mark.serial, pytest.mark.timeout(400)]

from torsion_testing import ROOT, wait_for  # noqa: E402

FREQS = "12,16,22,30,40,50"   # rad/s: where the weak P loop's th_a/r is within 17 dB of r
WATCHDOG_S = 1.0


def run_file(tmp_path: Path) -> Path:
    run = {"title": "P on the emulated rig, with link faults", "out": str(tmp_path / "cl"), "max_wall_s": 300,
           "plant": {"kind": "emulator", "params": str(ROOT / "torsion_rig_driver/config/unknown_rig.yaml"),
                     "period_s": 0.004, "encoder_baud": 38400, "drive_baud": 115200,
                     "driver": {"command_timeout_s": WATCHDOG_S},
                     "faults": {"garbage_rate": 0.01, "seed": 3}},
           "controller": {"config": str(ROOT / "runs/rig/p_unknown_rig.yaml")},
           "sweep": {"injection": "reference", "frequencies_rad_s": FREQS, "amplitude": 3.0, "settle_s": 0.5,
                     "settle_periods": 2.0, "measure_periods": 6,
                     "params": str(ROOT / "torsion_rig_driver/config/unknown_rig.yaml")}}
    f = tmp_path / "faults.yaml"
    f.write_text(yaml.safe_dump(run, sort_keys=False))
    return f


def measured(result_file: Path) -> int:
    try:
        return len(json.loads(result_file.read_text())["points"])
    except (OSError, ValueError, KeyError):
        return 0


SPIKE_RAD = 0.5     # a sample this far off the line through its neighbours is a corrupted count, not motion
MAX_SPIKES = 8      # 0-3 seen in a run (3, 2, 0, 1, 0 in five; Poisson of mean 1.2: P(> 8) < 1e-5)
LEAD_S = 0.25       # a spike this long before a measuring window still disturbs it (the P loop's answer)


def spikes_in_windows(bag: Path) -> dict[int, list[tuple[int, int, float]]]:
    """The one-sample spikes of the recorded State positions (see the module docstring), by the point
    whose measuring window (any of its windows: a re-measured point has several; from LEAD_S before it)
    holds them, -1 for none: point index -> [(sample index, inertia, rad off)]. A spike moves its
    neighbours' lines too: a run of flagged samples is one spike, at its largest."""
    import numpy as np

    from torsion.bag import field_arrays
    st = field_arrays(bag, "/state", ["sample_index", "header.stamp", "position[0]", "position[1]"])
    ex = field_arrays(bag, "/excitation", ["sample_index", "point_index", "measuring"])
    k = st["sample_index"].astype(np.int64)
    t = st["header.stamp"].astype(np.int64) * 1e-9      # the samples' times: the rig's periods vary
    w = np.divide(t[1:-1] - t[:-2], t[2:] - t[:-2], out=np.full(t.size - 2, 0.5), where=t[2:] > t[:-2])
    lead = int(LEAD_S / 0.004)
    windows: list[tuple[int, int, int]] = []            # (first sample - lead, last sample, point)
    mk, mp = ex["sample_index"][ex["measuring"]].astype(np.int64), ex["point_index"][ex["measuring"]].astype(int)
    starts = np.flatnonzero(np.r_[True, (np.diff(mk) != 1) | (np.diff(mp) != 0)])
    for a, b in zip(starts, np.r_[starts[1:], mk.size]):
        windows.append((int(mk[a]) - lead, int(mk[b - 1]), int(mp[a])))
    out: dict[int, list[tuple[int, int, float]]] = {}
    for j in range(2):
        x = st[f"position[{j}]"]
        contiguous = (k[2:] - k[:-2]) == 2
        off = np.abs(x[1:-1] - (x[:-2] + w * (x[2:] - x[:-2])))     # off the line through its neighbours
        flagged = np.flatnonzero(contiguous & (off > SPIKE_RAD))
        for run in np.split(flagged, np.flatnonzero(np.diff(flagged) > 1) + 1) if flagged.size else []:
            n = int(run[np.argmax(off[run])])
            kk = int(k[n + 1])
            points = [p for lo, hi, p in windows if lo <= kk <= hi] or [-1]
            for p in points:
                out.setdefault(p, []).append((kk, j, round(float(off[n]), 3)))
    return out


def test_rig_faults_in_a_closed_loop_sweep_leave_the_drive_safe_and_mark_the_points(tmp_path):
    from torsion.rig.emulator import send_fault
    f = run_file(tmp_path)
    proc = subprocess.Popen([sys.executable, "-c", "import sys; from torsion.cli import main; sys.exit(main())",
                             "sweep", str(f)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env={**os.environ}, start_new_session=True)
    sent: dict[str, float] = {}
    try:
        logs = wait_for(lambda: next(iter(tmp_path.glob(".cl.run-*")), None), 60)
        assert logs, "no run folder"
        control, result = logs / "ports" / "control", logs / "analyzer.json"

        def until(n: int) -> None:     # n points measured, or the sweep ended (then say how)
            wait_for(lambda: measured(result) >= n or proc.poll() is not None, 120)
            if proc.poll() is not None:
                pytest.fail(f"the sweep ended (exit {proc.returncode}) before point {n}:\n"
                            + proc.communicate()[0][-4000:])
            assert measured(result) >= n, (logs / "container.log").read_text()[-3000:]

        until(2)
        send_fault(control, fault="vanish", port="motor_encoder", for_s=1.0)    # while point 2 runs
        sent["vanish"] = time.monotonic()
        until(4)
        send_fault(control, fault="stall", port="drive", for_s=1.5)             # while point 4 runs
        sent["stall"] = time.monotonic()
        out, _ = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, 15)
            proc.wait(10)
    assert proc.returncode == 0, out[-4000:]
    cl = tmp_path / "cl"
    res = json.loads((cl / "analyzer.json").read_text())
    pts = {p["point_index"]: p for p in res["points"]}
    for i, p in sorted(pts.items()):
        print(f"point {i}: {p['w_rad_s']:6.1f} rad/s {p['gain_db']:+7.2f} dB coherence {p['coherence']:.5f} "
              f"faults {p['faults']}")
    assert res["status"] == "complete" and len(pts) == 6, res["reason"]

    # the points the faults fell in are marked, with the driver's words or the gap; no other point
    port_marks = [i for i, p in pts.items() if any("motor_encoder" in x or "no sample for" in x for x in p["faults"])]
    drive_marks = [i for i, p in pts.items() if any(x.startswith("rig/drive") for x in p["faults"])]
    assert port_marks and min(port_marks) == 2, port_marks
    assert drive_marks and min(drive_marks) == 4, drive_marks
    assert set(res["affected_points"]) == set(port_marks) | set(drive_marks) <= {2, 3, 4, 5}, res["affected_points"]
    # measured again after the fault, the disturbed points are measured as the clean ones
    assert all(pts[i]["remeasured"] >= 1 for i in res["affected_points"])
    # 1 % of the replies corrupted: resynchronised, every point measured (the emulator's own count of
    # the junk it sent: its last log line), but for a point whose window holds an undetectable corrupt count
    spiked = spikes_in_windows(cl)
    print("corrupted counts the speed bound let through, by point (sample, inertia, rad):", spiked)
    assert len({s[:2] for v in spiked.values() for s in v}) <= MAX_SPIKES, spiked
    low = [(i, p["coherence"], spiked.get(i, [])) for i, p in pts.items() if p["coherence"] < 0.95]
    assert all(s for _, _, s in low), ("points below coherence 0.95 with no corrupted count in their window "
                                       "(point, coherence, spikes)", low)
    stats = json.loads((cl / "emulator.log").read_text().strip().splitlines()[-1].split(": ", 1)[1])
    assert all(stats[n]["garbage_sent"] > 0 for n in ("motor_encoder", "load_encoder")), stats

    # the driver made the drive safe within one watchdog period of each fault
    trace = [json.loads(ln) for ln in (cl / "drive_trace.jsonl").read_text().splitlines() if ln.strip()]
    for kind, bound_s in (("vanish", 0.1), ("stall", WATCHDOG_S)):
        t_f = next(r["t_s"] for r in trace if r.get("fault") == kind)
        drive = [r for r in trace if r.get("port") == "drive" and r.get("cmd") in ("W", "EN", "DI")
                 and r["t_s"] > t_f]
        i_di = next(i for i, r in enumerate(drive) if r["cmd"] == "DI")
        assert drive[i_di]["t_s"] - t_f <= bound_s, (kind, drive[:i_di + 1])
        assert any(r["cmd"] == "W" and r["arg"] == 0 for r in drive[:i_di]) or drive[i_di]["duty"] == 0.0
        t_over = t_f + (1.0 if kind == "vanish" else 1.5)
        again = [r for r in drive[i_di:] if r["cmd"] == "EN"]
        assert again and again[0]["t_s"] >= t_over - 0.01, (kind, again[:1], t_over)
        print(f"{kind}: DI {1e3 * (drive[i_di]['t_s'] - t_f):.0f} ms after the fault (bound {1e3 * bound_s:.0f} ms), "
              f"EN again {again[0]['t_s'] - t_over:+.2f} s after it was over")

    # the bag closed: read without repair; the offline recompute is the analyzer's and marks the gap
    from torsion.fr.offline import recompute_bag
    off = recompute_bag(cl)
    by = {p["point_index"]: p for p in off["points"]}
    for i, p in pts.items():
        assert abs(by[i]["gain_db"] - p["gain_db"]) < 1e-6 and abs(
            math.remainder(by[i]["phase_deg"] - p["phase_deg"], 360.0)) < 1e-5, (i, by[i], p)
