"""A run's recipe in its bag (issue 22 item 4), without ROS: what torsion sweep stores (metadata.yaml
custom_data ``torsion.recipe`` and the MCAP metadata record), read back equal; the run rebuilt from it
alone gives the nodes the sections the original gave them; a bag without a recipe, a recipe of another
version and a rig run without ports are one-line refusals naming the bag."""
from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from torsion import params as params_mod
from torsion.bag import BagWriter
from torsion.cli import main
from torsion.runs import load_run
from torsion.runs import recipe as R
from torsion.runs.execute import sections


def _run_file(tmp_path: Path) -> Path:
    """A run with a parameter set file of its own, a controller with overrides and tr_points."""
    src = tmp_path / "src"
    src.mkdir()
    p = params_mod.load("lofaro2008")
    mine = params_mod.to_mapping(p.replace(inertias=(p.inertias[0], 0.2)))
    del mine["name"]                                        # named by its file's stem then
    (src / "myrig.yaml").write_text(yaml.safe_dump(mine))
    f = src / "mine.yaml"
    f.write_text(yaml.safe_dump({
        "title": "mine", "out": "out/mine",
        "plant": {"params": "myrig.yaml", "period_s": 1e-3},
        "controller": {"config": "notch", "set": {"kp": 0.25}},
        "sweep": {"w_min_rad_s": 30.0, "w_max_rad_s": 300.0, "points_per_decade": 4, "tr_points": [1.0],
                  "amplitude": 0.02}}))
    return f


def _recipe_of(run_file: Path, tmp_path: Path) -> tuple[dict, dict]:
    spec = load_run(run_file, quick=True)
    _, sec = sections(spec, tmp_path / "bag", tmp_path / "logs", separate=False)
    return R.build(spec, sec), sec


def _bag(path: Path, custom: dict[str, str] | None = None, mcap: dict[str, dict[str, str]] | None = None) -> Path:
    with BagWriter(path, custom_data=custom, mcap_metadata=mcap):
        pass
    return path


def test_the_recipe_holds_the_keys_the_fit_reads(tmp_path):
    rec, sec = _recipe_of(_run_file(tmp_path), tmp_path)
    assert rec["recipe_version"] == 1
    assert rec["controller"] == {"node": "notch_controller", "parameters": sec["notch_controller"]}
    assert rec["controller"]["parameters"]["kp"] == 0.25
    got = params_mod.from_mapping(rec["params"])
    assert got.inertias[1] == 0.2 and rec["params"]["name"] == "myrig"
    assert rec["sweep"]["amplitude"] == 0.02 and rec["sweep"]["control_period_s"] == 1e-3
    assert rec["sweep"]["settle_tol"] == 1e-3                   # a default, as the analyzer runs it
    plan = rec["plan"]
    assert plan["excitation"] == "stepped" and len(plan["points"]) >= 4
    assert all(p["measure_samples"] > 0 for p in plan["points"])
    assert rec["emulated_params"] is None and rec["separate"] is False and rec["driver_config"] is None
    assert set(rec["torsion"]) == {"version", "git_commit", "git_dirty"}
    assert rec["torsion"]["git_commit"] == "unknown" or len(rec["torsion"]["git_commit"]) == 40
    # the bag alone suffices: no path in the run, every file inlined as its content
    assert isinstance(rec["run"]["plant"]["params"], dict)
    assert isinstance(rec["run"]["controller"]["config"]["params"], dict)
    json.loads(R.dumps(rec))


def test_a_bag_holds_the_recipe_twice_and_gives_it_back(tmp_path):
    rec, _ = _recipe_of(_run_file(tmp_path), tmp_path)
    text = R.dumps(rec)
    bag = _bag(tmp_path / "bag", {R.RECIPE_KEY: text}, {R.RECIPE_KEY: {R.MCAP_FIELD: text}})
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert json.loads(meta["custom_data"][R.RECIPE_KEY]) == rec
    assert R.read_recipe(bag) == rec
    assert R.read_recipe(bag / "bag_0.mcap") == rec                # a lone file: the MCAP record
    # metadata.yaml without custom_data: the MCAP record still has it
    meta["custom_data"] = {}
    (bag / "metadata.yaml").write_text(yaml.safe_dump({"rosbag2_bagfile_information": meta}))
    assert R.read_recipe(bag) == rec
    # a killed recorder leaves no metadata.yaml: torsion bag repair rebuilds it with the recipe
    (bag / "metadata.yaml").unlink()
    assert main(["bag", "repair", str(bag)]) == 0
    custom = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]["custom_data"]
    assert json.loads(custom[R.RECIPE_KEY]) == rec


def test_the_rebuilt_run_gives_the_nodes_what_the_original_gave(tmp_path):
    """The run from the recipe alone (its files written out, read as a run file), on no other file:
    every node's section is the original's but for the paths of the inlined files."""
    run_file = _run_file(tmp_path)
    rec, sec = _recipe_of(run_file, tmp_path)
    stage = tmp_path / "stage"
    f = R.replay_files(json.loads(R.dumps(rec)), stage)
    assert f == stage / "run.yaml" and (stage / "notch.yaml").is_file() and rec["controller_file"] == "notch.yaml"
    (run_file.parent / "myrig.yaml").unlink()                       # the original's files are gone
    spec = load_run(f, name=rec["name"])
    assert spec.name == "mine" and spec.params == str(stage / "myrig.yaml")
    _, again = sections(spec, tmp_path / "bag", tmp_path / "logs", separate=False)
    paths = {"params"}
    for node in sec:
        a = {k: v for k, v in sec[node].items() if k not in paths}
        b = {k: v for k, v in again[node].items() if k not in paths}
        assert a == b, node
    assert params_mod.load(again["plant"]["params"]) == params_mod.load(str(stage / "myrig.yaml"))
    assert params_mod.to_mapping(params_mod.load(spec.params)) == rec["params"]
    ctl_set = params_mod.load(again["notch_controller"]["params"])
    assert params_mod.to_mapping(ctl_set) == params_mod.to_mapping(params_mod.load("lofaro2008"))
    assert R.build(spec, again)["plan"] == rec["plan"]


def test_a_bag_without_a_recipe_is_refused_in_one_line(tmp_path, capsys):
    bag = _bag(tmp_path / "plain")
    assert R.read_recipe(bag) is None
    assert main(["sweep", "--replay", str(bag), "--out", str(tmp_path / "again")]) == 2
    line = capsys.readouterr().err.strip()
    assert "\n" not in line and str(bag) in line and "no run recipe" in line, line
    assert not (tmp_path / "again").exists()


@pytest.mark.parametrize("text, what", [
    (json.dumps({"recipe_version": 2, "run": {}}), "recipe_version 2"),
    (json.dumps({"run": {}}), "recipe_version None"),
    ("{not json", "is not JSON"),
])
def test_a_recipe_of_another_version_is_refused_in_one_line(tmp_path, capsys, text, what):
    bag = _bag(tmp_path / "other", {R.RECIPE_KEY: text})
    with pytest.raises(R.RecipeError) as err:
        R.read_recipe(bag)
    assert what in str(err.value) and str(bag) in str(err.value)
    assert main(["sweep", "--replay", str(bag), "--out", str(tmp_path / "again")]) == 2
    line = capsys.readouterr().err.strip()
    assert "\n" not in line and str(bag) in line and what in line, line


def test_a_rig_run_replays_only_on_ports_given(tmp_path):
    f = tmp_path / "rig.yaml"
    f.write_text(yaml.safe_dump({"plant": {"kind": "rig", "ports": ["/dev/ttyS1", "/dev/ttyS2", "/dev/ttyS3"],
                                           "params": "lofaro2008"},
                                 "sweep": {"frequencies_rad_s": "20,40"}}))
    spec = load_run(f)
    _, sec = sections(spec, tmp_path / "bag", tmp_path / "logs", separate=False)
    rec = R.build(spec, sec)
    assert "rig_driver" in rec["driver_config"]                   # the shipped driver.yaml, for the record
    with pytest.raises(R.RecipeError, match="replays only on ports given: --ports"):
        R.replay_files(rec, tmp_path / "a")
    again = load_run(R.replay_files(rec, tmp_path / "b", ports=("/dev/a", "/dev/b", "/dev/c")))
    assert again.ports == ("/dev/a", "/dev/b", "/dev/c") and again.sweep == spec.sweep


def test_a_recipe_file_that_cannot_be_read_is_one_line(tmp_path):
    with pytest.raises(R.RecipeError) as err:
        R.read_file(tmp_path / "none.json")
    assert "cannot read" in str(err.value) and "\n" not in str(err.value)
