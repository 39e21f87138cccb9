"""torsion sweep's run files (issue 18), without ROS: strict checking (one line naming the file and
the key), the shipped runs, the node sections a run gives, an output folder that holds a run."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from torsion.cli import main
from torsion.errors import TorsionError
from torsion.runs import RunFileError, load_run
from torsion.runs.execute import RunError, check_out, sections

ROOT = Path(__file__).resolve().parents[3]
RUNS = ROOT / "runs"


def write(tmp_path: Path, data: dict, name: str = "run.yaml") -> Path:
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data))
    return p


@pytest.mark.parametrize("data, key", [
    ({"plant": {"params": "lofaro2008"}, "sweeep": {}}, "sweeep"),
    ({"plant": {"params": "lofaro2008", "periods_s": 1e-3}}, "plant.periods_s"),
    ({"sweep": {"w_min": 20.0}}, "sweep.w_min"),
    ({"sweep": {"control_period_s": 1e-3}}, "sweep.control_period_s"),   # the run sets it from the plant
    ({"controller": {"config": "p", "gains": {}}}, "controller.gains"),
    ({"plant": {"kind": "emulator", "ports": ["a", "b", "c"]}}, "plant.ports"),
    ({"plant": {"kind": "emulator", "faults": {"garbage": 0.01}}}, "plant.faults.garbage"),
])
def test_an_unknown_key_is_one_line_naming_the_file_and_the_key(tmp_path, data, key, capsys):
    f = write(tmp_path, data)
    with pytest.raises(RunFileError) as err:
        load_run(f)
    text = str(err.value)
    assert text.startswith(f"{f}: {key}: unknown key"), text
    assert "\n" not in text
    assert main(["sweep", str(f)]) == 2
    line = capsys.readouterr().err.strip()
    assert line.count("\n") == 0 and str(f) in line and key in line, line


@pytest.mark.parametrize("data, key, what", [
    ({"sweep": {"amplitude": "big"}}, "sweep.amplitude", "must be a number"),
    ({"sweep": {"refine": "yes"}}, "sweep.refine", "true or false"),
    ({"plant": {"period_s": 0}}, "plant.period_s", "must be > 0"),
    ({"plant": {"input": "current"}}, "plant.input", "must be one of"),
    ({"controller": "no_such_law"}, "controller.config", "neither a file nor a shipped law config"),
    ({"controller": {"config": "p", "set": {"kpp": 1.0}}}, "controller", "unknown parameter(s) ['kpp']"),
    ({"controller": "smc", "plant": {"input": "voltage"}}, "plant.input", "commands torque"),
    ({"plant": {"period_s": 1e-3}, "sweep": {"w_max_rad_s": 4000.0}}, "sweep", "Nyquist"),
    ({"sweep": {"injection": "reference"}}, "sweep.injection", "needs a controller"),
    ({"plant": {"kind": "emulator", "faults": {"garbage_rate": 1.5}}}, "plant.faults.garbage_rate", "probability"),
    ({"plant": {"kind": "emulator", "faults": {"stall_s": 0}}}, "plant.faults.stall_s", "must be > 0"),
    ({"plant": {"kind": "emulator", "faults": {"seed": 1.5}}}, "plant.faults.seed", "integer"),
    ({"plant": {"kind": "sim", "faults": {"seed": 1}}}, "plant.faults", "unknown key"),
])
def test_a_bad_value_is_one_line_naming_the_key(tmp_path, data, key, what):
    f = write(tmp_path, data)
    with pytest.raises(RunFileError) as err:
        load_run(f)
    text = str(err.value)
    assert text.startswith(f"{f}: {key}:") and what in text and "\n" not in text, text


def test_the_shipped_runs_are_the_main_jobs_three():
    """runs/*.yaml: the sweeps scripts/bench.sh ran before it handed them to torsion sweep."""
    ol, re_, smc = (load_run(RUNS / f"{n}.yaml") for n in ("open_loop", "re", "smc"))
    assert (ol.controller_node, ol.injection, ol.input, ol.period_s) == (None, "plant_input", "torque", 1e-3)
    assert (re_.controller_node, re_.injection, re_.input, re_.period_s) == ("re_digital_controller", "reference",
                                                                             "voltage", 1e-4)
    assert (smc.controller_node, smc.input) == ("smc_controller", "torque")
    # smc: the band's grid (20 per decade) plus +-7 % of w_ar and w_r, 0.1 % apart or more
    from torsion.model import ChainModel
    from torsion.params import load
    m = ChainModel(load("lofaro2008"))
    w = np.array([float(x) for x in smc.sweep["frequencies_rad_s"].split(",")])
    assert w.size == 35 + 10 and np.all(np.diff(w) > 0)
    for c in (m.w_ar_rad_s, m.w_r_rad_s):
        for f in (0.93, 0.965, 1.0, 1.035, 1.07):
            assert np.min(np.abs(w / (c * f) - 1)) < 1e-5
    quick = load_run(RUNS / "smc.yaml", quick=True)
    assert len(quick.sweep["frequencies_rad_s"].split(",")) < 20 and quick.sweep["refine"] is False


def test_sections_reach_only_their_node(tmp_path):
    """One params section per node: the controller's parameters (as its file has them, then the run's
    reference_lockstep) in its own section, the plant's period and input from plant:, the analyzer's
    from sweep:."""
    spec = load_run(RUNS / "smc.yaml")
    nodes, sec = sections(spec, tmp_path / "smc", tmp_path / "logs", separate=False)
    assert nodes == ["recorder", "analyzer", "smc_controller", "plant"]
    assert sec["smc_controller"]["law"] == "smc" and sec["smc_controller"]["reference_lockstep"] is True
    assert "mode" not in sec["plant"] or sec["plant"]["mode"] == "lockstep"
    assert sec["plant"]["control_period_s"] == 1e-4 and sec["plant"]["wait_for_subscribers"] == 3
    assert sec["analyzer"]["control_period_s"] == 1e-4 and sec["analyzer"]["injection"] == "reference"
    assert sec["recorder"]["bag"] == str(tmp_path / "smc")


def test_a_design_output_is_a_controller_as_written(tmp_path):
    """torsion design notch writes the notch controller's own section (issue 18: its /** section's
    'mode: torque' reached the plant); a run file takes it as it is."""
    out = tmp_path / "notch_my.yaml"
    assert main(["design", "notch", "--params", "lofaro2008", "--pd", "--out", str(out)]) == 0
    doc = yaml.safe_load(out.read_text())
    assert list(doc) == ["notch_controller"], doc
    f = write(tmp_path, {"plant": {"params": "lofaro2008"}, "controller": str(out),
                         "sweep": {"frequencies_rad_s": [30.0, 60.0]}})
    spec = load_run(f)
    assert spec.controller_node == "notch_controller" and spec.controller["mode"] == "torque"
    nodes, sec = sections(spec, tmp_path / "o", tmp_path / "l", separate=False)
    assert sec["plant"]["mode"] == "lockstep"


def test_a_folder_that_holds_a_run_is_refused_not_reported_as_new(tmp_path):
    """Issue 18: rig.sh re-run with the same LOG_DIR printed the previous run's analyzer result as new.
    A folder with a run in it is refused (one line naming it); --replace removes it first; an empty
    folder is taken; a folder with something else in it is refused."""
    run = tmp_path / "run"
    run.mkdir()
    (run / "analyzer.json").write_text("{}")
    with pytest.raises(RunError, match="holds a run") as err:
        check_out(run, False)
    assert "\n" not in str(err.value)
    assert (run / "analyzer.json").is_file()
    check_out(run, True)
    assert not run.exists()
    (tmp_path / "empty").mkdir()
    check_out(tmp_path / "empty", False)
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    with pytest.raises(RunError, match="not empty"):
        check_out(other, True)
    assert (other / "notes.txt").read_text() == "mine"
    assert issubclass(RunError, TorsionError)


def test_flags_and_files_do_not_mix(tmp_path, capsys):
    assert main(["sweep", str(RUNS / "smc.yaml"), "--params", "lofaro2008"]) == 2
    assert "not both" in capsys.readouterr().err
    assert main(["sweep"]) == 2


def test_the_emulator_runs_the_set_with_the_run_files_drive_pole(tmp_path):
    """plant.drive_pole_rad_s of an emulator run: the emulator gets one parameter set with it,
    written beside the run (emulated_params.yaml), the set the sweep is compared with (it was
    compared with the named set, without the pole); without it the named set runs as it is."""
    from torsion import params
    from torsion.runs.execute import EMULATED_PARAMS, emulated_params
    plant = {"kind": "emulator", "params": "lofaro2008", "period_s": 0.007}
    sweep = {"w_max_rad_s": 100.0}
    spec = load_run(write(tmp_path, {"plant": {**plant, "drive_pole_rad_s": 55.0}, "sweep": sweep}))
    f = Path(emulated_params(spec, tmp_path))
    assert f == tmp_path / EMULATED_PARAMS
    p, ref = params.load(f), params.load("lofaro2008")
    assert p.motor.drive_pole_rad_s == 55.0 and ref.motor.drive_pole_rad_s != 55.0
    assert (p.inertias, p.stiffness, p.damping, p.delay_s) == (ref.inertias, ref.stiffness, ref.damping, ref.delay_s)
    plain = load_run(write(tmp_path, {"plant": plant, "sweep": sweep}))
    assert emulated_params(plain, tmp_path / "x") == "lofaro2008"


def test_the_emulator_runs_the_set_with_the_run_files_delay(tmp_path):
    """plant.delay_s of an emulator run (issue 18: the emulator with a parameter set, drive pole and
    delay): written into the set as emulated (the emulator queues the drive's inputs by it,
    torsion.rig.devices.RigPlant; the sweep is compared with that set, delay included); a negative
    delay is refused naming the key."""
    from torsion import params
    from torsion.runs.execute import emulated_params
    plant = {"kind": "emulator", "params": "lofaro2008", "period_s": 0.007}
    sweep = {"w_max_rad_s": 100.0}
    spec = load_run(write(tmp_path, {"plant": {**plant, "delay_s": 0.004, "drive_pole_rad_s": 70.0}, "sweep": sweep}))
    p = params.load(emulated_params(spec, tmp_path))
    assert (p.delay_s, p.motor.drive_pole_rad_s) == (0.004, 70.0)
    ref = params.load("lofaro2008")
    assert (p.inertias, p.stiffness, p.damping) == (ref.inertias, ref.stiffness, ref.damping)
    with pytest.raises(RunFileError, match=r"plant\.delay_s: must be >= 0"):
        load_run(write(tmp_path, {"plant": {**plant, "delay_s": -0.001}, "sweep": sweep}))


def test_parallel_runs_start_longest_first():
    """Issue 23 (the main job's wall time): several runs start longest first, by their planned sweep
    (a lockstep run: planned steps x ~0.1 ms; the main job's: re and smc at 0.1 ms, ~208 k steps each,
    before open_loop's 31 k at 1 ms), so the run that starts last is the short one."""
    from torsion.cli.sweep import LOCKSTEP_STEP_S, expected_s
    ol, re_, smc = (load_run(RUNS / f"{n}.yaml") for n in ("open_loop", "re", "smc"))
    assert expected_s(re_) > expected_s(ol) * 5 and expected_s(smc) > expected_s(ol) * 5
    assert expected_s(ol) == pytest.approx(31_172 * LOCKSTEP_STEP_S, rel=0.01)
