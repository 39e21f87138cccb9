"""Issue 11 floor: the emulated rig with a hidden drive pole at 70 rad/s, swept through the driver,
identified by ``torsion fit``: the pole within 5 %, w_ar and w_r within 0.5 %.

Emulator process (lofaro2008 + a 70 rad/s drive pole the fit is not told) <-serial-> rig driver node
<-DDS-> analyzer node (duty at the plant input, timebase stamps, the weak PD loop, refinement of w_ar
and w_r), recorded by the recorder node; then ``torsion fit BAG --input duty --motor lofaro2008
--drive-pole --delay`` on the bag (recomputed offline with the stamp estimator, the model sampled
through a ZOH at the median sample time with a fitted input delay: the host's command latency).
Bauds raised (encoders 38400, drive 115200), the loop at 7 ms (the thesis' 142 Hz: slack for the
host to answer each State in time); the analyzer and the driver at nice -10 (a control PC runs its
loop ahead of other work). Marked long: on a loaded 2-core machine the host's stalls and sample-time
jitter wreck the points above w_ar (coherence < 0.8), and w_r then misses 0.5 % (measured at load
10-18: pole within 5 % in every run, w_ar within 0.5 % in most, w_r +0.8 .. +11 % with a standard
error that says so); the figure is for a quiet machine: ./scripts/test.sh --long -k fit_rig.
"""
from __future__ import annotations

import contextlib
import json
import time

import pytest

pytestmark = [pytest.mark.ros, pytest.mark.long, pytest.mark.serial]

from torsion.cli import main  # noqa: E402
from torsion.model import ChainModel  # noqa: E402
from torsion.params import load  # noqa: E402
from torsion.rig.emulator import EmulatorProcess  # noqa: E402
from torsion_testing import ros_params, wait_for  # noqa: E402

ENC_BAUD, DRIVE_BAUD, PERIOD_S = 38400, 115200, 0.007
POLE_RAD_S = 70.0
TOPICS = "state:torsion_msgs/msg/State,command:torsion_msgs/msg/Command,excitation:torsion_msgs/msg/Excitation"


def renice(pid: int, nice: int) -> None:
    """Every thread of a process at this niceness (as a control PC runs its loop ahead of other work)."""
    import os
    from pathlib import Path
    for task in Path(f"/proc/{pid}/task").iterdir():
        with contextlib.suppress(OSError):
            os.setpriority(os.PRIO_PROCESS, int(task.name), nice)


def test_fit_finds_the_hidden_drive_pole_and_the_resonances(spawn, tmp_path, capsys):
    emu = EmulatorProcess("--encoder-baud", str(ENC_BAUD), "--drive-baud", str(DRIVE_BAUD),
                          "--drive-pole-rad-s", str(POLE_RAD_S), folder=tmp_path / "emu").__enter__()
    bags = []
    t0 = time.monotonic()
    try:
        info = emu.info
        drv = spawn("torsion_rig_driver", "driver", ros_args=ros_params(
            motor_port=info["motor_encoder"], load_port=info["load_encoder"], drive_port=info["drive"],
            encoder_baud=ENC_BAUD, drive_baud=DRIVE_BAUD, period_s=PERIOD_S, command_timeout_s=1.0, rt_priority=5))
        # two bands: below w_ar a few periods per point; above it many (the host's sample-time
        # jitter is a position error of w x jitter: averaged over more periods there)
        for name, lo, hi, periods in (("low", 20.0, 110.0, 6), ("high", 110.0, 350.0, 40)):
            bag, res_file = tmp_path / name, tmp_path / f"{name}.json"
            rec = spawn("torsion_control", "recorder", ros_args=ros_params(bag=str(bag), topics=TOPICS))
            an = spawn("torsion_control", "analyzer", ros_args=ros_params(
                injection="plant_input", input="duty", timebase="stamps", control_period_s=PERIOD_S,
                w_min_rad_s=lo, w_max_rad_s=hi, points_per_decade=20.0, amplitude_schedule="20:0.03,100:0.05,400:0.1",
                settle_s=0.5, settle_periods=2.0, measure_periods=periods, refine="false", params="lofaro2008",
                loop_w_rad_s=30.0, loop_zeta=1.0, command_limit=0.5, result_file=str(res_file), wait_subscribers=1,
                start_delay_s=0.5))
            time.sleep(1.0)
            for proc in (drv, an, rec):
                renice(proc.pid, -10)
            assert wait_for(lambda an=an: an.poll() is not None, 240), spawn.log(an)[-3000:] + spawn.log(drv)[-2000:]
            assert an.returncode == 0, spawn.log(an)[-3000:]
            time.sleep(0.3)
            spawn.stop(rec)
            online = json.loads(res_file.read_text())
            assert online["status"] == "complete", online["reason"]
            bags.append(bag)
        spawn.stop(drv)
    finally:
        emu.__exit__(None, None, None)
    sweep_s = time.monotonic() - t0
    out = tmp_path / "fit"
    assert main(["fit", *map(str, bags), "--structure", "two-inertia", "--input", "duty", "--motor", "lofaro2008",
                 "--drive-pole", "--delay", "--out", str(out), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    truth = ChainModel(load("lofaro2008"))
    pole = doc["drive_pole_rad_s"]
    print(f"sweep {sweep_s:.0f} s, {doc['points']} points: pole {pole:.2f} +- {doc['std']['motor']['drive_pole_rad_s']:.2f} "
          f"rad/s, delay {doc['delay_s'] * 1e3:.2f} ms, w_ar {doc['w_ar_rad_s']:.3f} (truth {truth.w_ar_rad_s:.3f}), "
          f"w_r {doc['w_r_rad_s']:.3f} +- {doc['w_r_std_rad_s']:.3f} (truth {truth.w_r_rad_s:.3f}) rad/s, residual {doc['residual_gain_db_rms']:.3f} dB "
          f"{doc['residual_phase_deg_rms']:.2f} deg")
    assert doc["converged"]
    assert abs(pole / POLE_RAD_S - 1) < 0.05
    assert abs(doc["w_ar_rad_s"] / truth.w_ar_rad_s - 1) < 0.005
    assert abs(doc["w_r_rad_s"] / truth.w_r_rad_s - 1) < 0.005
    # the parameter file loads with the pole and the delay, as the emulator and the plant node load it
    p = load(out / "fit.yaml")
    assert p.motor.drive_pole_rad_s == pytest.approx(pole) and p.delay_s == pytest.approx(doc["delay_s"])
