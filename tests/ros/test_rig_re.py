"""RE on the emulated rig: the digital RE controller node (duty, observer on the encoder angles: the
rig has no current sensor) closes the loop through the rig driver and the emulator (drive pole at
70 rad/s), the analyzer sweeps its reference with timebase stamps over the TR band (w_ar/2 .. 2 w_r,
denser around w_ar and w_r) and below it. Asserted: the loop is stable (sweep complete, no fault)
and, at every point where the coherence is good (>= COHERENCE_MIN: the per-period estimates agree),
the measured closed loop is within 1 dB / 10 deg of the predicted sampled closed loop (drive pole,
the point's measured mean period and command latency); at least half the points qualify.

Recorded (printed): what the rig's rate allows, i.e. the TR magnitude change (docs/thesis-tables.md)
of the predicted closed loop at the achieved period and latency (exact), beside the open loop's,
and the same figure from the measured points on this grid next to the prediction on the same grid.

Bauds raised as in test_rig_sweep.py (encoders 38400, drive 115200), the driver's cycle 4 ms. At
that rate the design is the robust variant (min_damping 0.2: the torsional pair cannot cancel the
anti-resonance robustly with a delay of about a period; see docs/re-smc.md), with a small outer
position loop (kp 2) so the rate loop does not drift.

Marked long (about 1.5 min, and timing-sensitive): on a loaded 2-core machine the driver's cycle and
the command latency jitter by several ms (3.5-8 ms measured at load 10-14), which keeps the load
ringing at w_ar and lowers the coherence. The figures come from a quiet machine:

    ./scripts/test.sh --long tests/ros/test_rig_re.py -s
"""
from __future__ import annotations

import dataclasses
import json
import math
import time

import numpy as np
import pytest

pytestmark = [pytest.mark.ros, pytest.mark.long, pytest.mark.serial]   # timing-sensitive: needs a quiet machine (see the docstring)

from test_rig_sweep import command_latency_s, spawn_driver  # noqa: E402

from torsion import params as params_mod  # noqa: E402
from torsion.figures import detrended, exact_tr_figures  # noqa: E402
from torsion.fr.compare import model_response  # noqa: E402
from torsion.laws.closed_loop import sampled_loop  # noqa: E402
from torsion.laws.config import build_law  # noqa: E402
from torsion.model import ChainModel  # noqa: E402
from torsion.rig.emulator import EmulatorProcess  # noqa: E402
from torsion_testing import ros_params, wait_for  # noqa: E402

ENC_BAUD, DRIVE_BAUD, PERIOD_S, POLE = 38400, 115200, 0.004, 70.0
DESIGN_DELAY_S = 8e-3     # design for the slow end of the latency seen (3.5-8 ms): robust for 3-11 ms at 4-5 ms periods
W_AR, W_R = 129.1, 201.44                 # lofaro2008, undamped: the band's definition
BAND = (0.5 * W_AR, 2.0 * W_R)
FREQS_RAD_S = (20.0, 40.0, BAND[0], 90.0, 112.0, 122.0, 129.1, 137.0, 155.0, 180.0, 201.4, 240.0, 300.0, BAND[1])
COHERENCE_MIN = 0.99
LAW = {"law": "re_digital", "params": "lofaro2008", "mode": "duty", "period_s": PERIOD_S,
       "delay_s": DESIGN_DELAY_S, "drive_pole_rad_s": POLE, "min_damping": 0.2, "kp": 2.0, "observer": "auto",
       "observer_input_noise": 0.05}
TOPICS = ("state:torsion_msgs/msg/State,command:torsion_msgs/msg/Command,reference:torsion_msgs/msg/Reference,"
          "excitation:torsion_msgs/msg/Excitation,controller_status:torsion_msgs/msg/ControllerStatus")


def test_digital_re_on_the_emulated_rig_matches_its_predicted_closed_loop(spawn, tmp_path):
    from torsion.bag import field_arrays
    emu = EmulatorProcess("--encoder-baud", str(ENC_BAUD), "--drive-baud", str(DRIVE_BAUD),
                          "--drive-pole-rad-s", str(POLE), folder=tmp_path / "emu").__enter__()
    bag, res_file = tmp_path / "sweep", tmp_path / "online.json"
    offset_ns = time.time_ns() - time.monotonic_ns()      # header stamps are system time
    try:
        drv = spawn_driver(spawn, emu.info)
        ctl = spawn("torsion_control", "re_digital_controller", ros_args=ros_params(
            **{k: v for k, v in LAW.items() if k != "law"}, law="re_digital", command_limit=0.9,
            reference_lockstep="true"))
        rec = spawn("torsion_control", "recorder", ros_args=ros_params(bag=str(bag), topics=TOPICS))
        an = spawn("torsion_control", "analyzer", ros_args=ros_params(
            injection="reference", input="duty", timebase="stamps", control_period_s=PERIOD_S,
            frequencies_rad_s=",".join(str(w) for w in FREQS_RAD_S), amplitude=0.3, settle_s=1.5,
            settle_periods=4.0, measure_periods=6, refine="false", params="lofaro2008", output_limit=5.0,
            result_file=str(res_file), wait_subscribers=1, start_delay_s=1.0))
        assert wait_for(lambda: an.poll() is not None, 300), spawn.log(an)[-3000:] + spawn.log(ctl)[-2000:]
        assert an.returncode == 0, spawn.log(an)[-3000:] + spawn.log(ctl)[-2000:]
        time.sleep(0.3)
        spawn.stop(rec)
        spawn.stop(ctl)
        spawn.stop(drv)
    finally:
        emu.__exit__(None, None, None)
    assert "FAULT" not in spawn.log(ctl), spawn.log(ctl)[-2000:]
    online = json.loads(res_file.read_text())
    assert online["status"] == "complete", online["reason"]
    pts = online["points"]
    assert len(pts) == len(FREQS_RAD_S)

    st = field_arrays(bag, "state", ["sample_index", "header.stamp", "current_measured"])
    cm = field_arrays(bag, "command", ["state_index", "value"])
    ex = field_arrays(bag, "excitation", ["sample_index", "point_index", "measuring"])
    # reference lockstep: the controller answers State k with the analyzer's Reference k (without it, the
    # controller answers State k before Reference k has arrived, with Reference k-1: a phase lag of
    # w x one period against the prediction, -4.7/-9.5/-15.4 deg at 20/40/64.6 rad/s at a 4.1 ms period)
    assert not st["current_measured"].any()                 # the rig: the law ran on its observer
    t_of = dict(zip(st["sample_index"].tolist(), ((st["header.stamp"] - offset_ns) * 1e-9).tolist()))
    u_of = dict(zip(cm["state_index"].tolist(), cm["value"].tolist()))
    t0m = emu.info["t0_monotonic_s"]
    changes = np.array([(r["t_s"] + t0m, r["duty"]) for r in emu.trace()
                        if r.get("port") == "drive" and r.get("duty") is not None])
    base = params_mod.load("lofaro2008")
    plant = base.with_motor(dataclasses.replace(base.motor, drive_pole_rad_s=POLE))
    law = build_law(LAW)
    good, rows = 0, []
    for p in pts:
        sel = (ex["point_index"] == p["point_index"]) & ex["measuring"].astype(bool)
        ks = [k for k in ex["sample_index"][sel].tolist() if k in t_of and k in u_of]
        t = np.array([t_of[k] for k in ks])
        u = np.array([u_of[k] for k in ks])
        dt = float(np.mean(np.diff(t)))
        lat = command_latency_s(changes, t, u, t[0], t[-1])
        pred = sampled_loop(ChainModel(plant.replace(delay_s=lat), "duty"), law, dt).response([p["w_rad_s"]])[0]
        meas = 10 ** (p["gain_db"] / 20) * np.exp(1j * math.radians(p["phase_deg"]))
        r = meas / pred
        g, ph = 20 * math.log10(abs(r)), math.degrees(np.angle(r))
        coherent = p["coherence"] >= COHERENCE_MIN
        rows.append((p["w_rad_s"], meas, dt, lat, coherent))
        print(f"w {p['w_rad_s']:g} rad/s: measured {p['gain_db']:.2f} dB {p['phase_deg']:.1f} deg (coherence "
              f"{p['coherence']:.4f}, quality {p['quality_db']:.1f} dB); vs predicted (dt {dt * 1e3:.2f} ms, "
              f"latency {lat * 1e3:.2f} ms): {g:+.2f} dB {ph:+.1f} deg{'' if coherent else ' (coherence low: not compared)'}")
        if coherent:
            good += 1
            assert abs(g) < 1.0 and abs(ph) < 10.0, (p["w_rad_s"], g, ph)

    # what the rig's rate allows: the TR magnitude change of the predicted loop at the achieved timing
    dt_all = float(np.mean([x[2] for x in rows]))
    lat_all = float(np.median([x[3] for x in rows]))
    rig = ChainModel(plant.replace(delay_s=lat_all), "duty")
    loop = sampled_loop(rig, law, dt_all)
    allows = exact_tr_figures(loop.response, W_AR, W_R)
    ol = exact_tr_figures(lambda w: model_response(rig, w, dt_s=dt_all), W_AR, W_R)
    print(f"the rig's rate allows (predicted, mean period {dt_all * 1e3:.2f} ms, latency {lat_all * 1e3:.2f} ms, "
          f"min_damping {LAW['min_damping']}): TR magnitude change {allows['tr_mag_change_db']:.2f} dB "
          f"(open loop {ol['tr_mag_change_db']:.2f} dB), TR phase change {allows['tr_phase_change_deg']:.1f} deg")
    assert loop.stable
    band = sorted((x for x in rows if BAND[0] - 1e-6 <= x[0] <= BAND[1] + 1e-6), key=lambda x: x[0])
    if band and all(x[4] for x in band) and len(band) > 4:
        w = np.array([x[0] for x in band])
        m = np.array([x[1] for x in band])
        q_m = detrended(w[1:-1], m[1:-1], w[0], w[-1], m[0], m[-1])[0]
        gp = loop.response(w)
        q_p = detrended(w[1:-1], gp[1:-1], w[0], w[-1], gp[0], gp[-1])[0]
        print(f"on this {len(w)}-point band grid: measured TR magnitude change {np.ptp(q_m):.2f} dB, "
              f"predicted {np.ptp(q_p):.2f} dB")
    else:
        print("measured TR magnitude change not given: not every band point is coherent")
    assert good >= len(pts) / 2, f"only {good} of {len(pts)} points coherent (>= {COHERENCE_MIN})"
