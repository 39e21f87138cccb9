"""Runs that replay (issue 22 item 4), through the real nodes: a lockstep closed-loop sweep records its
recipe in its bag, ``torsion sweep --replay BAG`` runs it again from the bag alone into another folder,
and the replay's offline Bode (bode.json, as torsion bode computes it from the bag) is the original's
point by point; a recorder given a recipe file it cannot read refuses in one line."""
from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from torsion.runs import recipe as R

pytestmark = pytest.mark.filterwarnings("ignore")

#: lockstep is deterministic: the replay's figures are the original's to rounding (relative)
REL_TOL = 1e-12


def torsion(*args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", "import sys; from torsion.cli import main; sys.exit(main())",
                           *args], capture_output=True, text=True, timeout=timeout, env={**os.environ})


def _rel(a: float, b: float) -> float:
    return 0.0 if a == b else abs(a - b) / max(abs(a), abs(b))


def test_a_lockstep_sweep_replayed_from_its_bag_measures_what_the_original_measured(tmp_path):
    """The shipped notch controller on lofaro2008 in lockstep at three frequencies (below, between and
    above w_ar / w_r), then --replay of its bag, copied alone into a folder of its own (nothing else of
    the run is read), into another folder: every figure of the replay's bode.json points (frequency,
    gain, phase, quality, the prediction and the errors against it) equals the original's within 1e-12
    relative (measured: identical), and the replay's bag holds the same run in its recipe."""
    orig, again = tmp_path / "orig", tmp_path / "again"
    t0 = time.monotonic()
    r = torsion("sweep", "--params", "lofaro2008", "--controller", "notch", "--frequencies-rad-s", "40,150,300",
                "--out", str(orig))
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-2000:]
    t_orig = time.monotonic() - t0
    rec = R.read_recipe(orig)
    assert rec is not None and rec["recipe_version"] == 1
    assert rec["controller"]["node"] == "notch_controller"
    assert rec["controller"]["parameters"]["reference_lockstep"] is True
    assert rec["params"]["name"] == "lofaro2008" and rec["sweep"]["frequencies_rad_s"] == "40,150,300"
    assert json.loads((orig / R.RECIPE_FILE).read_text()) == rec
    run_params = yaml.safe_load((orig / "params.yaml").read_text())
    assert rec["nodes"] == run_params
    assert run_params["recorder"]["ros__parameters"]["recipe_file"].endswith(R.RECIPE_FILE)
    # the bag alone, in a folder of its own: nothing else of the original's is read
    bag = tmp_path / "bag_only"
    bag.mkdir()
    for f in [orig / "metadata.yaml", *orig.glob("*.mcap")]:
        shutil.copy(f, bag / f.name)
    t1 = time.monotonic()
    rr = torsion("sweep", "--replay", str(bag), "--out", str(again))
    assert rr.returncode == 0, rr.stdout[-3000:] + rr.stderr[-2000:]
    t_replay = time.monotonic() - t1
    for f in ("metadata.yaml", "bode.json", "report.md", "analyzer.json", "params.yaml", "recipe.json", "run.json",
              "replay/run.yaml", "replay/notch.yaml", "replay/lofaro2008.yaml"):
        assert (again / f).is_file(), f
    assert json.loads((again / "run.json").read_text())["replay_of"] == str(bag.resolve())
    assert "A replay of the bag" in (again / "report.md").read_text()
    # every figure of every point of the offline Bode (torsion bode's, from each bag): the original's
    a = json.loads((orig / "bode.json").read_text())
    b = json.loads((again / "bode.json").read_text())
    assert len(a["points"]) == len(b["points"]) == 3 and a["model"] == b["model"]
    worst = 0.0
    for p, q in zip(a["points"], b["points"]):
        assert p.keys() == q.keys()
        for k, v in p.items():
            if isinstance(v, float):
                worst = max(worst, _rel(v, q[k]))
                assert math.isclose(v, q[k], rel_tol=REL_TOL, abs_tol=0.0) or (math.isnan(v) and math.isnan(q[k])), \
                    (p["w_rad_s"], k, v, q[k])
            else:
                assert v == q[k], (k, v, q[k])
    # the replay's bag holds the recipe it ran: the same run
    rec2 = R.read_recipe(again)
    assert rec2 is not None and rec2["run"] == rec["run"] and rec2["plan"] == rec["plan"]
    assert rec2["controller"]["parameters"]["kp"] == rec["controller"]["parameters"]["kp"]
    print(f"replay: largest relative difference {worst:.3g}; original {t_orig:.1f} s, replay {t_replay:.1f} s")


def test_a_recorder_whose_recipe_file_cannot_be_read_refuses_in_one_line(spawn, tmp_path):
    missing = tmp_path / "no_recipe.json"
    p = spawn("torsion_control", "recorder", ros_args=["-p", f"bag:={tmp_path / 'bag'}", "-p", "topics:=state",
                                                       "-p", f"recipe_file:={missing}"])
    assert p.wait(60) == 2, spawn.log(p)
    log = spawn.log(p)
    fatal = [ln for ln in log.splitlines() if "FATAL" in ln]
    assert len(fatal) == 1 and "recipe_file" in fatal[0] and str(missing) in fatal[0] and "cannot read" in fatal[0], log
    assert "Traceback" not in log and not (tmp_path / "bag").exists(), log


def test_an_emulator_run_replays_on_the_emulator_with_the_set_it_emulated(tmp_path):
    """A two-point open-loop duty sweep of the rig emulator with a drive pole of the run file's, then
    --replay of its bag: the replay runs a new emulator (its log, its ports) on the very set the
    original emulated (emulated_params.yaml equal, the recipe's run and plan equal). The measured
    figures are not compared: the emulated rig runs in wall-clock time behind serial ports."""
    run = tmp_path / "emu.yaml"
    rig = Path(__file__).resolve().parents[2] / "torsion_rig_driver" / "config" / "unknown_rig.yaml"
    run.write_text(yaml.safe_dump({
        "plant": {"kind": "emulator", "params": str(rig), "drive_pole_rad_s": 400.0, "period_s": 0.007,
                  "driver": {"command_timeout_s": 1.0}},
        "sweep": {"frequencies_rad_s": [20, 60], "amplitude": 0.05, "settle_s": 0.5, "settle_periods": 2.0,
                  "measure_periods": 4, "refine": False}}))
    orig, again = tmp_path / "orig", tmp_path / "again"
    r = torsion("sweep", str(run), "--out", str(orig))
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-2000:]
    rr = torsion("sweep", "--replay", str(orig), "--out", str(again))
    assert rr.returncode == 0, rr.stdout[-3000:] + rr.stderr[-2000:]
    assert "emulator up" in rr.stdout and (again / "emulator.log").is_file()
    assert (again / "emulated_params.yaml").read_text() == (orig / "emulated_params.yaml").read_text()
    a, b = R.read_recipe(orig), R.read_recipe(again)
    assert a is not None and b is not None
    assert a["run"] == b["run"] and a["plan"] == b["plan"] and a["emulated_params"] == b["emulated_params"]
    assert a["params"]["motor"]["drive_pole_rad_s"] == 400.0 == b["params"]["motor"]["drive_pole_rad_s"]
    assert len(json.loads((again / "bode.json").read_text())["points"]) == 2
