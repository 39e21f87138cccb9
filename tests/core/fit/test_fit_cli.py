"""``torsion fit`` end to end: from a recorded bag and from a bode.json; bad data give one line, no traceback."""
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
from synth import SETS, synthetic

from torsion.cli import main
from torsion.params import load


def write_bode_json(path, data, **top):
    pts = [{"w_rad_s": float(w), "gain_db": float(g), "phase_deg": float(p), "quality": 60.0, "coherence": 0.9999}
           for w, g, p in zip(data.w_rad_s, data.gain_db, data.phase_deg)]
    path.write_text(json.dumps({"injection": "plant_input", "dt_s": data.dt_s, "units": data.units,
                                "input": data.input, "output": "position[0]", **top, "points": pts}))
    return path


@pytest.fixture(scope="module")
def servo_json(tmp_path_factory):
    mapping, band, dt = SETS["servo-si"]
    _, data = synthetic(mapping, band, dt, seed=1)
    return write_bode_json(tmp_path_factory.mktemp("servo") / "bode.json", data)


def test_bode_json_to_parameter_file_that_loads(servo_json, tmp_path, capsys):
    assert main(["fit", str(servo_json), "--structure", "two-inertia", "--out", str(tmp_path), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    for key in ("params", "std", "drive_pole_rad_s", "delay_s", "w_ar_rad_s", "w_r_rad_s", "residual_gain_db_rms",
                "residual_phase_deg_rms", "converged"):
        assert key in doc, key
    assert doc["converged"] is True and doc["drive_pole_rad_s"] is None and doc["delay_s"] is None
    assert doc["params"]["units"] == "SI" and len(doc["std"]["inertias"]) == 2
    p = load(tmp_path / "fit.yaml")           # what torsion model, the plant node and the emulator load
    assert p.inertias[1] == pytest.approx(8.0e-4, rel=0.02) and p.units == "SI"
    assert doc["w_ar_rad_s"] == pytest.approx(math.sqrt(12.0 / 8.0e-4), rel=5e-3)
    assert (tmp_path / "fit.png").stat().st_size > 10_000 and "| `inertias[0]` |" in (tmp_path / "report.md").read_text()
    assert main(["model", "--params", str(tmp_path / "fit.yaml"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["w_ar_rad_s"] == pytest.approx(doc["w_ar_rad_s"], rel=1e-9)


def test_bag_is_recomputed_and_fitted(tmp_path, capsys):
    """A simulated lockstep sweep of lofaro2008 (the analyzer's SweepMachine and estimator, written as
    a bag with the analyzer's and the plant's topics): the fit gives back lofaro2008."""
    from torsion.fr import SweepPlan, gains_for
    from torsion.fr.offline import write_recording_bag
    from torsion.fr.simulate import simulate_sweep
    from torsion.model import ChainModel
    p = load("lofaro2008")
    plan = SweepPlan(dt_s=1e-3, w_min_rad_s=60.0, w_max_rad_s=400.0, points_per_decade=8, amplitude=0.05,
                     refine_tol=0.01)
    _, rec = simulate_sweep(ChainModel(p), plan, loop=gains_for(p, 20.0), record=True)
    write_recording_bag(rec, tmp_path / "bag", dt_s=1e-3)
    assert main(["fit", str(tmp_path / "bag"), "--structure", "two-inertia", "--fix", "B_a=0", "--fix", "B_L=0",
                 "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["units"] == "oz-in" and doc["dt_s"] == 1e-3 and (tmp_path / "bag" / "fit" / "fit.yaml").is_file()
    fitted = doc["params"]
    assert fitted["inertias"] == pytest.approx([0.0023, 0.0033], rel=1e-3)
    assert fitted["couplers"][0]["stiffness"] == pytest.approx(55.0, rel=1e-3)
    assert fitted["couplers"][0]["damping"] == pytest.approx(0.005, rel=0.02)
    assert doc["fixed"] == {"damping[0]": 0.0, "damping[1]": 0.0}


def _bad(tmp_path, capsys, data_fn, args=(), **top):
    mapping, band, dt = SETS["servo-si"]
    _, data = synthetic(mapping, band, dt, seed=2)
    path = write_bode_json(tmp_path / "bode.json", data, **top)
    doc = json.loads(path.read_text())
    data_fn(doc)
    path.write_text(json.dumps(doc))
    rc = main(["fit", str(path), "--structure", "two-inertia", "--out", str(tmp_path / "out"), *args])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    return err


def test_too_few_points(tmp_path, capsys):
    err = _bad(tmp_path, capsys, lambda d: d.update(points=d["points"][::15]))
    assert "too few points: 4 point(s) for 6 free parameters" in err


def test_no_antiresonance_in_the_band(tmp_path, capsys):
    err = _bad(tmp_path, capsys, lambda d: d.update(points=[p for p in d["points"] if p["w_rad_s"] > 150]))
    assert "no antiresonance in the band 173.3..1000 rad/s" in err


def test_no_resonance_in_the_band(tmp_path, capsys):
    err = _bad(tmp_path, capsys, lambda d: d.update(points=[p for p in d["points"] if p["w_rad_s"] < 200]))
    assert "no resonance above the antiresonance" in err


def test_all_nan_points(tmp_path, capsys):
    def nan(d):
        for p in d["points"]:
            p["gain_db"] = None if p["w_rad_s"] < 100 else math.nan
    err = _bad(tmp_path, capsys, nan)
    assert "all 60 points have a non-finite w_rad_s, gain_db or phase_deg" in err


def test_closed_loop_sweep_refused(tmp_path, capsys):
    err = _bad(tmp_path, capsys, lambda d: None, injection="reference")
    assert "injection plant_input" in err


@pytest.mark.parametrize("args, says", [
    (["--fix", "J_x=1"], "unknown parameter 'J_x'"),
    (["--fix", "B_L"], "--fix wants NAME=VALUE"),
    (["--fix", "motor.drive_pole_rad_s=70"], "(with torque input: torque_lag_rad_s)"),
    (["--input", "duty"], "--input duty but"),
])
def test_bad_options(tmp_path, capsys, args, says):
    assert says in _bad(tmp_path, capsys, lambda d: None, args)


def test_duty_without_electrics(tmp_path, capsys):
    err = _bad(tmp_path, capsys, lambda d: d.update(input="duty"))
    assert "needs the motor electrics" in err and "motor.torque_constant" in err


def test_the_installed_command_prints_one_line(tmp_path):
    (tmp_path / "bode.json").write_text(json.dumps({"points": [{"w_rad_s": 10.0, "gain_db": None, "phase_deg": 0}]}))
    exe = Path(sys.executable).with_name("torsion")
    r = subprocess.run([str(exe), "fit", str(tmp_path / "bode.json"), "--structure", "chain:3", "--units", "SI"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr, r.stderr
    assert "all 1 points have a non-finite" in r.stderr
