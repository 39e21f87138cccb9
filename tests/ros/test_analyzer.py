"""The analyzer node over DDS with the plant (and the recorder / a controller) as separate processes:
a short open-loop sweep against the ZOH model, offline recomputation from the recorded bag, a guard
trip on an unstable loop, and bad plans rejected at start-up."""
from __future__ import annotations

import json
import re

import numpy as np
import pytest

from torsion_testing import ros_params, wait_for

pytestmark = pytest.mark.ros

TOPICS = ("state:torsion_msgs/msg/State,command:torsion_msgs/msg/Command,"
          "excitation:torsion_msgs/msg/Excitation,frequency_response:torsion_msgs/msg/FrequencyResponse")


def _finish(spawn, proc, timeout):
    ok = wait_for(lambda: proc.poll() is not None, timeout)
    assert ok, f"analyzer did not finish in {timeout} s:\n{spawn.log(proc)[-3000:]}"
    return proc.returncode


def _open_loop_sweep(spawn, tmp_path, name: str, timeout: float, **analyzer):
    """Recorder + analyzer (plant_input, torque, 1 ms) + lockstep lofaro2008 plant, run to the
    analyzer's end: (online result, w, gain dB, phase deg, analyzer log, bag folder)."""
    bag, res_file = tmp_path / name, tmp_path / "online.json"
    rec = spawn("torsion_control", "recorder", ros_args=ros_params(bag=str(bag), topics=TOPICS))
    an = spawn("torsion_control", "analyzer", ros_args=ros_params(
        injection="plant_input", input="torque", control_period_s=0.001, loop_w_rad_s=20.0,
        result_file=str(res_file), wait_subscribers=1, start_delay_s=0.5, **analyzer))
    # the plant starts once its writer has matched both State readers (analyzer, recorder): a State
    # written before the recorder's reader is matched never reaches it (the analyzer's own wait sees
    # the recorder in its graph, not in the plant's matches: one bag lacked States 0..3744)
    plant = spawn("torsion_plant", "plant", ros_args=ros_params(params="lofaro2008", input="torque",
                                                          control_period_s=0.001, joint_states_every=0,
                                                          wait_for_subscribers=2))
    assert _finish(spawn, an, timeout) == 0, spawn.log(an)[-3000:]
    spawn.stop(plant)
    spawn.stop(rec)
    online = json.loads(res_file.read_text())
    assert online["status"] == "complete"
    w, g, ph = (np.array([p[k] for p in online["points"]]) for k in ("w_rad_s", "gain_db", "phase_deg"))
    return online, w, g, ph, spawn.log(an), bag


def test_open_loop_sweep_matches_zoh_model_and_bag_recomputation(spawn, tmp_path):
    from torsion.fr.compare import compare, model_response
    from torsion.fr.offline import recompute_bag
    from torsion.model import ChainModel
    from torsion.params import load

    online, w, g, ph, log, bag = _open_loop_sweep(
        spawn, tmp_path, "sweep", 120, frequencies_rad_s="40.0,150.0,201.4,500.0", amplitude=0.05, settle_s=0.4,
        refine="false", progress_every_s=0.1)
    assert w.size == 4
    c = compare(w, g, ph, model_response(ChainModel(load("lofaro2008")), w, dt_s=0.001))
    assert np.max(np.abs(c["gain_error_db"])) < 0.1 and np.max(np.abs(c["phase_error_deg"])) < 1.0
    # progress and points were logged: point i of the planned total, ETA and elapsed in wall-clock
    # seconds, and a line at least every progress_every_s (0.1 s here) within a point
    assert "point 1/4 settling" in log and "point 4/4" in log and "sweep complete" in log
    lines = re.findall(r"\[(\d+\.\d+)\] \[analyzer\]: (point \d+/\d+ .*)", log)
    assert all(re.search(r"(ETA \d+ s|ETA -- \(rate not measured yet\)), elapsed [\d.]+ s \(wall clock\)", ln)
               for _, ln in lines), lines
    assert any("ETA -- " not in ln for _, ln in lines[1:]), "no wall-clock ETA once the sweep ran"
    assert any("(still)" in ln for _, ln in lines), "no progress line within a point"
    gaps = np.diff([float(t) for t, _ in lines])
    assert gaps.max() < 0.1 + 1.0, gaps.max()          # timer and sample granularity under load
    done = [ln for ln in log.splitlines() if "sweep complete" in ln][0]
    assert not re.search(r"\bnan\b", done) and "w_r not located" in done and "(refine: false" in done, done
    # offline, from the raw signals in the bag: the same points within 0.05 dB
    off = recompute_bag(bag)
    og = np.array([p["gain_db"] for p in off["points"]])
    np.testing.assert_allclose([p["w_rad_s"] for p in off["points"]], w, rtol=1e-12)
    assert np.max(np.abs(og - g)) < 0.05


def test_chirp_through_the_nodes_matches_zoh_model_and_bag_recomputation(spawn, tmp_path):
    """The chirp survey (excitation: chirp) through the plant node, lofaro2008 open loop 20..1000 rad/s:
    every bin is the exact sampled response (lockstep, noise-free: periodic steady state), the
    coherence is 1 to within rounding, and the recorded bag recomputes to the same bins."""
    from torsion.fr.compare import compare, model_response
    from torsion.fr.offline import recompute_bag
    from torsion.model import ChainModel
    from torsion.params import load

    online, w, g, ph, log, bag = _open_loop_sweep(
        spawn, tmp_path, "chirp", 180, excitation="chirp", w_min_rad_s=20.0, w_max_rad_s=1000.0, amplitude=0.05,
        chirp_resolution_rad_s=2.0, chirp_sweeps=2)
    coh = np.array([p["coherence"] for p in online["points"]])
    np.testing.assert_allclose(np.diff(w), 2.0, rtol=1e-2)          # DFT bins 2 rad/s apart (whole turns)
    assert w[0] >= 20.0 and w[-1] <= 1000.0 and w.size > 480
    mdl = ChainModel(load("lofaro2008"))
    c = compare(w, g, ph, model_response(mdl, w, dt_s=0.001))
    assert np.max(np.abs(c["gain_error_db"])) < 1e-3 and np.max(np.abs(c["phase_error_deg"])) < 1e-2
    assert coh.min() > 0.9999
    assert abs(online["w_r_rad_s"] / mdl.w_r_rad_s - 1) < 0.01 and abs(online["w_ar_rad_s"] / mdl.w_ar_rad_s - 1) < 0.01
    assert "chirp plant_input" in log and "point 3/3 measuring" in log and "sweep complete" in log
    off = recompute_bag(bag)
    assert off["excitation"] == "chirp"
    np.testing.assert_allclose([p["w_rad_s"] for p in off["points"]], w, rtol=1e-12)
    assert np.max(np.abs(np.array([p["gain_db"] for p in off["points"]]) - g)) < 1e-9


def test_guard_trips_on_unstable_loop_and_commands_zero(spawn, tmp_path):
    """Controller-output injection around a P loop with a gain that the 1 ms sampling makes unstable:
    the output limit trips, the analyzer commands zero from then on and the result names the point."""
    from torsion.bag import field_arrays

    bag, res_file = tmp_path / "guard", tmp_path / "guard.json"
    rec = spawn("torsion_control", "recorder", ros_args=ros_params(bag=str(bag), topics=TOPICS))
    an = spawn("torsion_control", "analyzer", ros_args=ros_params(
        injection="controller_output", input="torque", control_period_s=0.001, frequencies_rad_s="50.0,100.0",
        amplitude=0.01, settle_s=0.3, refine="false", output_limit=50.0, result_file=str(res_file),
        wait_subscribers=1, start_delay_s=0.5, linger_s=0.5))
    ctl = spawn("torsion_plant", "trivial_controller", ros_args=ros_params(kp=400.0) + ["-r", "command:=command_raw"])
    plant = spawn("torsion_plant", "plant", ros_args=ros_params(params="lofaro2008", input="torque",
                                                          control_period_s=0.001, joint_states_every=0,
                                                          wait_for_subscribers=3))   # analyzer, recorder, controller
    assert _finish(spawn, an, 120) == 3, spawn.log(an)[-3000:]
    for p in (plant, ctl, rec):
        spawn.stop(p)
    res = json.loads(res_file.read_text())
    assert res["status"] == "aborted"
    assert "point 0" in res["reason"] and "output_limit" in res["reason"] and "rad/s" in res["reason"]
    assert "sweep aborted" in spawn.log(an)
    cmd = field_arrays(bag, "/command", ["state_index", "value"])
    exc = field_arrays(bag, "/excitation", ["sample_index", "value"])
    # after the trip the excitation is 0 and every command the analyzer sends is 0
    k_last = int(exc["sample_index"][np.nonzero(exc["value"])[0][-1]])
    after = cmd["value"][cmd["state_index"] > k_last + 1]
    assert after.size > 10 and np.all(after == 0.0)


@pytest.mark.parametrize("params, match", [
    (dict(w_min_rad_s=500.0, w_max_rad_s=100.0), "w_min_rad_s < w_max_rad_s"),
    (dict(w_max_rad_s=5000.0), "Nyquist"),
    (dict(amplitude=0.0), "zero"),
    (dict(injection="torque"), "parameter 'injection' (-p injection:=torque) must be one of"),
    (dict(excitation="chirp", timebase="stamps"), "evenly spaced samples"),
    (dict(excitation="chirp", chirp_sweeps=1), "coherence needs two measured sweeps"),
    (dict(excitation="noise"), "parameter 'excitation' (-p excitation:=noise) must be stepped or chirp"),
])
def test_bad_plans_rejected_at_start(spawn, params, match):
    an = spawn("torsion_control", "analyzer", ros_args=ros_params(control_period_s=0.001, **params))
    assert _finish(spawn, an, 30) == 2
    assert match in spawn.log(an)


def test_controller_fault_ends_a_closed_loop_sweep(spawn, tmp_path):
    """A law that faults mid-sweep commands 0 from then on: the analyzer (reference injection) aborts,
    names the controller's reason, exits 3 and sends a zero reference, instead of sweeping the open
    plant and calling the result complete. Composed run: analyzer, PD law and lockstep plant."""
    import yaml

    from torsion.bag import field_arrays

    res_file, bag = tmp_path / "fault.json", tmp_path / "bag"
    # |command| of the PD law on a 0.02 rad reference sine stays near kp * 0.02 = 6e-3 oz-in at 20 rad/s
    # and grows towards the rigid-body resonance; 4e-3 is crossed during point 0's settling
    sections = {
        "recorder": {"bag": str(bag), "topics": "state:torsion_msgs/msg/State,reference:torsion_msgs/msg/Reference,"
                                               "excitation:torsion_msgs/msg/Excitation,"
                                               "controller_status:torsion_msgs/msg/ControllerStatus"},
        "analyzer": {"injection": "reference", "input": "torque", "control_period_s": 0.001,
                     "frequencies_rad_s": "20.0,40.0", "amplitude": 0.02, "settle_s": 0.3, "refine": False,
                     "result_file": str(res_file), "wait_subscribers": 1, "start_delay_s": 0.2},
        "p_controller": {"law": "p", "params": "lofaro2008", "kp": 0.3, "kd": 0.05, "reference_lockstep": True,
                         "divergence_command": 4e-3},
        "plant": {"params": "lofaro2008", "input": "torque", "mode": "lockstep", "control_period_s": 0.001,
                  "wait_for_subscribers": 3, "joint_states_every": 0},
    }
    pf = tmp_path / "run.yaml"
    pf.write_text(yaml.safe_dump({k: {"ros__parameters": v} for k, v in sections.items()}))
    c = spawn("torsion_ros", "container", "recorder", "analyzer", "p_controller", "plant", "--until", "analyzer",
              ros_args=["--params-file", str(pf)])
    assert _finish(spawn, c, 120) == 3, spawn.log(c)[-3000:]
    res = json.loads(res_file.read_text())
    log = spawn.log(c)
    assert res["status"] == "aborted", res
    assert "p controller is in FAULT: divergence: |command|" in res["reason"] and "point 0" in res["reason"], res
    assert "sweep aborted" in log and "Traceback" not in log, log[-3000:]
    assert res["points"] == [], res["points"]        # nothing measured on the faulted loop
    st = field_arrays(bag, "/controller_status", ["state"])["state"]
    assert st[-1] == 2                                  # ControllerStatus.STATE_FAULT
    ref = field_arrays(bag, "/reference", ["sample_index", "position"])
    # the controller faulted within a few samples of the last nonzero reference; after it the reference is 0
    k_last = int(ref["sample_index"][np.nonzero(ref["position"])[0][-1]])
    assert np.all(ref["position"][ref["sample_index"] > k_last] == 0.0)
    assert np.count_nonzero(ref["sample_index"] > k_last) > 10
