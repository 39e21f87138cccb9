"""Stamp-based open-loop sweep of the rig over DDS and pseudo-terminals: emulator process <-serial->
rig driver node <-DDS-> analyzer node (timebase stamps, duty injection at the plant input, weak PD
loop in duty units), recorded by the recorder node; the points against the emulator's model, and
the offline recompute (torsion bode's path) of the bag against the online points.

Bauds are raised (encoders 38400, drive 115200) as in test_rig_e2e.py, the loop capped at 4 ms.
"""
from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest

pytestmark = [pytest.mark.ros, pytest.mark.serial]   # a real serial link timed against the wall clock

from test_rig_e2e import simulate_position  # noqa: E402  (the same reference simulation)

from torsion import params as params_mod  # noqa: E402
from torsion.fr.compare import model_response  # noqa: E402
from torsion.fr.lockin import estimate_point_t  # noqa: E402
from torsion.model import ChainModel  # noqa: E402
from torsion.rig.emulator import EmulatorProcess  # noqa: E402
from torsion_testing import ros_params, wait_for  # noqa: E402

ENC_BAUD, DRIVE_BAUD, PERIOD_S = 38400, 115200, 0.004
FREQS_RAD_S = (10.0, 20.0, 40.0, 60.0)
TOPICS = ("state:torsion_msgs/msg/State,command:torsion_msgs/msg/Command,"
          "excitation:torsion_msgs/msg/Excitation")






def command_latency_s(changes, t, u, ta, tb):
    """Median time from a sample's stamp to the drive applying its command: each duty the drive
    applied in [ta, tb] is matched to the latest command (of the samples at times t, values u) at
    or before it whose value rounds to the same 1/2047 word; unmatched changes are left out."""
    words = np.round(u * 2047)
    lat = []
    for tw, duty in changes[(changes[:, 0] >= ta) & (changes[:, 0] <= tb)]:
        i = np.searchsorted(t, tw, side="right") - 1
        for j in range(i, max(i - 8, -1), -1):
            if words[j] == round(duty * 2047):
                lat.append(tw - t[j])
                break
    assert len(lat) > 10, len(lat)
    return float(np.median(lat))


def spawn_driver(spawn, info):
    """The driver on the emulator's ports at PERIOD_S, SCHED_FIFO asked. The watchdog relaxed to 1 s: on a
    loaded 2-core machine a process may stall for > 0.1 s."""
    return spawn("torsion_rig_driver", "driver", ros_args=ros_params(
        motor_port=info["motor_encoder"], load_port=info["load_encoder"], drive_port=info["drive"],
        encoder_baud=ENC_BAUD, drive_baud=DRIVE_BAUD, period_s=PERIOD_S, command_timeout_s=1.0, rt_priority=5))


def test_stamp_sweep_of_the_rig_matches_the_emulator_model(spawn, tmp_path):
    from torsion.bag import field_arrays
    from torsion.fr.offline import recompute_bag

    emu = EmulatorProcess("--encoder-baud", str(ENC_BAUD), "--drive-baud", str(DRIVE_BAUD),
                          folder=tmp_path / "emu").__enter__()
    bag, res_file = tmp_path / "sweep", tmp_path / "online.json"
    offset_ns = time.time_ns() - time.monotonic_ns()      # header stamps are system time
    try:
        drv = spawn_driver(spawn, emu.info)
        rec = spawn("torsion_control", "recorder", ros_args=ros_params(bag=str(bag), topics=TOPICS))
        an = spawn("torsion_control", "analyzer", ros_args=ros_params(
            injection="plant_input", input="duty", timebase="stamps", control_period_s=PERIOD_S,
            frequencies_rad_s=",".join(str(w) for w in FREQS_RAD_S), amplitude=0.05, settle_s=1.0,
            settle_periods=2.0, measure_periods=4, refine="false", params="lofaro2008", loop_w_rad_s=30.0,
            loop_zeta=1.0, command_limit=0.5, result_file=str(res_file), wait_subscribers=1, start_delay_s=0.5))
        assert wait_for(lambda: an.poll() is not None, 60), spawn.log(an)[-3000:] + spawn.log(drv)[-2000:]
        assert an.returncode == 0, spawn.log(an)[-3000:]
        time.sleep(0.3)
        spawn.stop(rec)
        spawn.stop(drv)
    finally:
        emu.__exit__(None, None, None)
    online = json.loads(res_file.read_text())
    assert online["status"] == "complete", online["reason"]
    pts = online["points"]
    assert [round(p["w_rad_s"]) for p in pts] == [round(w) for w in FREQS_RAD_S]

    st = field_arrays(bag, "state", ["sample_index", "dt_s", "position[0]", "header.stamp"])
    cm = field_arrays(bag, "command", ["state_index", "value"])
    ex = field_arrays(bag, "excitation", ["sample_index", "point_index", "measuring", "header.stamp"])
    t_state = (st["header.stamp"] - offset_ns) * 1e-9           # this machine's monotonic clock, s
    y_of = dict(zip(st["sample_index"].tolist(), st["position[0]"].tolist()))
    u_of = dict(zip(cm["state_index"].tolist(), cm["value"].tolist()))
    trace = emu.trace()
    t0m = emu.info["t0_monotonic_s"]
    changes = np.array([(r["t_s"] + t0m, r["duty"]) for r in trace
                        if r.get("port") == "drive" and r.get("duty") is not None])
    offs = [r["t_s"] + t0m for r in trace if r.get("cmd") == "DI"]
    base = params_mod.load("lofaro2008")
    model = ChainModel(base, input="duty")
    y_sim_all = simulate_position(model, changes, t_state.max() + 0.01, t_state)
    ysim_of = dict(zip(st["sample_index"].tolist(), y_sim_all.tolist()))

    rows = []
    for p in pts:
        sel = (ex["point_index"] == p["point_index"]) & ex["measuring"].astype(bool)
        ks = ex["sample_index"][sel]
        ks = np.array([k for k in ks if k in y_of and k in u_of])
        assert ks.size > 0.95 * sel.sum() and ks.size > 40, (ks.size, sel.sum())
        t = (ex["header.stamp"][sel][np.isin(ex["sample_index"][sel], ks)] - offset_ns) * 1e-9
        ta, tb = t[0], t[-1]
        assert not any(ta - 0.5 < x < tb for x in offs), "drive disabled mid-sweep"
        w = p["w_rad_s"]
        u = np.array([u_of[k] for k in ks])
        G_meas = 10 ** (p["gain_db"] / 20) * np.exp(1j * math.radians(p["phase_deg"]))
        # (1) the emulator's model driven by the duty the drive actually applied, sampled at the
        # State stamps, through the same estimator: what is left is the host's latch-time estimate
        # (write time + 1 byte, off by up to ~2 ms on a loaded machine), position quantization
        # (227 urad against >= 0.3 rad amplitude) and the 1/2047 duty resolution.
        est_sim = estimate_point_t(t - t[0], u, np.array([ysim_of[k] for k in ks]), w, p["periods"])
        r1 = G_meas / est_sim.response
        # (2) the analytic model: ZOH at the window's mean sample interval (the command is held from
        # one sample to the next) and the measured command latency L (State stamp -> W applied).
        dts = np.diff(t)
        L = command_latency_s(changes, t, u, ta, tb)
        G_mod = model_response(model, [w], dt_s=float(dts.mean()))[0] * np.exp(-1j * w * L)
        r2 = G_meas / G_mod
        g1, p1 = 20 * math.log10(abs(r1)), math.degrees(np.angle(r1))
        g2, p2 = 20 * math.log10(abs(r2)), math.degrees(np.angle(r2))
        bound1 = math.degrees(w * 0.002) + 2.0
        # (2) also carries the spread of the hold interval and of the latency (jitter p99 ~1.4 ms):
        # bound 0.5 dB and w x 3 ms + 2 deg
        bound2 = math.degrees(w * 0.003) + 2.0
        print(f"w {w:g} rad/s: online {p['gain_db']:.3f} dB {p['phase_deg']:.2f} deg (quality {p['quality_db']:.1f} dB, "
              f"coherence {p['coherence']:.5f}); vs model driven by the applied duty {g1:+.3f} dB {p1:+.2f} deg "
              f"(bound 0.5 dB, {bound1:.1f} deg); vs ZOH model dt {dts.mean() * 1e3:.2f} ms (median "
              f"{np.median(dts) * 1e3:.2f}, max {dts.max() * 1e3:.2f}) + latency {L * 1e3:.2f} ms: "
              f"{g2:+.3f} dB {p2:+.2f} deg (bound 0.5 dB, {bound2:.1f} deg)")
        rows.append((w, g1, p1, bound1, g2, p2, bound2, p, L))
    good = 0
    for w, g1, p1, bound1, g2, p2, bound2, p, L in rows:
        # every point: the rig's response to what the drive applied is the emulator's model
        assert abs(g1) < 0.5 and abs(p1) < bound1, (w, g1, p1)
        assert 0 < L < 0.02, L
        # the analytic model assumes the command sequence was applied as a regular ZOH; when this
        # machine stalls (the test's own load, a 2-core host shared with other suites: dt up to
        # ~90 ms, commands late or superseded) that is not true, and the analyzer's own quality
        # figures say so. Compare the points it rates clean (quality >= 20 dB, coherence >= 0.99),
        # at least half of them.
        if p["quality_db"] >= 20 and p["coherence"] >= 0.99:
            good += 1
            assert abs(g2) < 0.5 and abs(p2) < bound2, (w, g2, p2)
        else:
            print(f"w {w:g} rad/s rated low quality by the analyzer: not compared with the analytic model")
    assert good >= len(rows) / 2, f"only {good} of {len(rows)} points with quality >= 20 dB and coherence >= 0.99"
    # offline (torsion bode's path): the bag is recognised as a stamp run and gives the same points
    off = recompute_bag(bag)
    assert off["timebase"] == "stamps" and len(off["points"]) == len(pts)
    for a, b in zip(off["points"], pts):
        assert a["w_rad_s"] == pytest.approx(b["w_rad_s"], rel=1e-12)
        # identical when the recorder got every sample the analyzer used
        assert abs(a["gain_db"] - b["gain_db"]) < 0.05 and abs(a["phase_deg"] - b["phase_deg"]) < 0.5, (a, b)
