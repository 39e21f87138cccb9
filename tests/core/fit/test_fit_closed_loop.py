"""Issue 22 item 3, the core: identification with the controller in place (torsion.fit.closed_loop).

The walkthrough's rig (unknown_rig.yaml, duty input, a 70 rad/s drive lag) under the P + notch that
``torsion design notch --mode duty --dt-s 0.007`` designs for it, excited at the reference:

- the estimator on the sampled loop itself (torsion.laws.closed_loop.sampled_loop, the responses of
  y and u to r in closed form): (Y/R) / (U/R) is the plant's sampled response to rounding, and the
  known controller predicts the command to rounding (also a PD law, whose velocity reference and
  measured velocity enter the prediction);
- the same loop swept by the analyzer's sweep machine (lockstep, no ROS), written as a bag and
  fitted by ``torsion fit --controller``: J_a, J_L, K_c and the pole as the open-loop path gets them;
- a wrong controller (kp 1.5 x, another notch) and a controller of the wrong mode are refused,
  naming the mismatch; a closed-loop bag with no controller anywhere is refused in one line.
"""
from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
import yaml

from torsion.cli import main
from torsion.fit import FitError, load
from torsion.fit import closed_loop as cl
from torsion.fr import SweepPlan
from torsion.fr.offline import write_recording_bag
from torsion.fr.simulate import simulate_sweep
from torsion.laws.closed_loop import sampled_loop
from torsion.laws.notch import NotchLaw, design_notch
from torsion.laws.p import PLaw
from torsion.model import ChainModel
from torsion.params import load as load_params
from torsion_testing import ROOT

RIG = ROOT / "torsion_rig_driver" / "config" / "unknown_rig.yaml"
DT = 0.007


def _rig() -> ChainModel:
    return ChainModel(load_params(RIG), "duty")


def _notch(model: ChainModel) -> NotchLaw:
    return design_notch(model, DT, crossover_rad_s=30.0)


def _closed_form(model: ChainModel, law, w: np.ndarray) -> dict[str, np.ndarray]:
    """Y/R, U/R and V/R (the measured velocity) of the sampled loop, r with its exact derivatives."""
    sl = sampled_loop(model, law, DT, "reference")
    k = law.lti(DT)
    n = sl.A.shape[0]
    z = np.exp(1j * w * DT)
    inputs = [sl.B[:, 0]] + ([sl.B_derivatives[:, 0], sl.B_derivatives[:, 1]] if sl.B_derivatives is not None
                             else [])
    der = [np.ones_like(z), 1j * w, -(w ** 2) + 0j]
    X = sum(d[:, None] * np.linalg.solve(z[:, None, None] * np.eye(n) - sl.A,
                                         np.broadcast_to(b.astype(complex), (z.size, n))[..., None])[..., 0]
            for b, d in zip(inputs, der))
    c_row = sl.controller_row[0]
    ref = {"reference.position": 1.0, "reference.velocity": 1j * w, "reference.acceleration": -(w ** 2)}
    feed = sum(k.D[0, j] * ref[name] for j, name in enumerate(k.inputs) if name in ref)
    return {"y_r": X @ sl.output_row("position[0]")[0], "v_r": X @ sl.output_row("velocity[0]")[0],
            "u_r": X @ c_row + feed}


@pytest.mark.parametrize("law_kind", ["notch", "pd"])
def test_estimator_recovers_the_plant_from_the_sampled_loop_exactly(law_kind):
    model = _rig()
    law = _notch(model) if law_kind == "notch" else PLaw(kp=0.2, kd=0.004, mode="duty")
    assert sampled_loop(model, law, DT, "reference").stable
    w = np.geomspace(10.0, 400.0, 60)
    f = _closed_form(model, law, w)
    plant = f["y_r"] / f["u_r"]
    truth = model.sampled(DT).response(w, model.output_index("position[0]"))
    err = np.abs(plant / truth - 1)
    print(f"{law_kind}: largest |P/P_true - 1| {err.max():.2e}")
    assert err.max() < 1e-9
    meas = {"position[0]": f["y_r"], "velocity[0]": f["v_r"]}
    chk = cl.check_controller(law, w, DT, f["u_r"], {n: meas[n] for n in law.needs if n in meas},
                              np.ones(w.size, bool))
    assert chk.passed and np.abs(chk.mismatch_db).max() < 1e-8 and np.abs(chk.mismatch_deg).max() < 1e-6
    # the coherence of the ratio: below either, the floor then applies to both
    c = cl.combined_coherence(np.array([1.0, 0.9, 0.6]), np.array([1.0, 0.8, 0.6]))
    assert c[0] == pytest.approx(1.0) and c[1] < 0.8 and c[2] < 0.5


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    """The notch loop swept at its reference by the sweep machine, as a bag; the controller's YAML."""
    model = _rig()
    law = _notch(model)
    with warnings.catch_warnings():     # 300 rad/s is above half the Nyquist: the rig's own band
        warnings.filterwarnings("ignore", "sweep reaches")
        plan = SweepPlan(dt_s=DT, injection="reference", w_min_rad_s=20.0, w_max_rad_s=300.0, points_per_decade=20,
                         amplitude=0.05, measure_periods=6, settle_s=1.0, settle_periods=4.0, refine=False)
    res, rec = simulate_sweep(model, plan, controller=law, record=True)
    assert res.status == "complete", res.reason
    folder = tmp_path_factory.mktemp("cl")
    bag = folder / "bag"
    write_recording_bag(rec, bag, dt_s=DT, injection="reference", mode=2)
    cfg = {"law": "notch", "params": str(RIG), "kp": law.kp, "kd": law.kd, "notch_w_rad_s": law.w0_rad_s,
           "notch_width": law.width, "notch_depth": law.depth, "mode": "duty", "period_s": DT}
    ctl = folder / "notch.yaml"
    ctl.write_text(yaml.safe_dump({"notch_controller": {"ros__parameters": cfg}}))
    return bag, ctl, cfg


def _fit(bag, *extra):
    return ["fit", str(bag), "--structure", "two-inertia", "--input", "duty", "--motor", "lofaro2008",
            "--drive-pole", *extra]


def test_fit_of_a_closed_loop_bag_recovers_the_rig(swept, tmp_path, capsys):
    bag, ctl, _ = swept
    out = tmp_path / "fit"
    assert main(_fit(bag, "--controller", str(ctl), "--out", str(out), "--json")) == 0
    doc = json.loads(capsys.readouterr().out)
    tp = load_params(RIG)
    p = doc["params"]
    got = {"J_a": (p["inertias"][0], tp.inertias[0]), "J_L": (p["inertias"][1], tp.inertias[1]),
           "K_c": (p["couplers"][0]["stiffness"], tp.stiffness[0]),
           "pole": (doc["drive_pole_rad_s"], tp.motor.drive_pole_rad_s)}
    for k, (v, t) in got.items():
        print(f"{k}: {v:.6g} truth {t:.6g} ({100 * (v / t - 1):+.4f} %)")
        assert abs(v / t - 1) < 1e-3, k
    cls = doc["closed_loop"]
    assert len(cls) == 1 and cls[0]["controller"]["law"] == "notch" and cls[0]["check"]["passed"]
    print("controller check:", {k: cls[0]["check"][k] for k in ("max_gain_db", "max_phase_deg")})
    assert abs(cls[0]["check"]["max_gain_db"]) < 0.05 and abs(cls[0]["check"]["max_phase_deg"]) < 0.5
    assert "Closed loop" in (out / "report.md").read_text()
    assert (out / "fit.png").is_file() and (out / "fit.yaml").is_file()


def test_the_controller_check_catches_a_wrong_controller(swept, tmp_path):
    bag, _, cfg = swept
    for name, change, what in (("kp", {"kp": 1.5 * cfg["kp"]}, "dB"),
                               ("notch", {"notch_w_rad_s": 0.8 * cfg["notch_w_rad_s"]}, "dB")):
        f = tmp_path / f"wrong_{name}.yaml"
        f.write_text(yaml.safe_dump({"notch_controller": {"ros__parameters": {**cfg, **change}}}))
        with pytest.raises(FitError, match="does not match the controller") as err:
            load(bag, controller=str(f))
        assert what in str(err.value) and "tolerance" in str(err.value)
        print(name, "->", err.value)
    f = tmp_path / "torque.yaml"
    f.write_text(yaml.safe_dump({"notch_controller": {"ros__parameters": {**cfg, "mode": "torque"}}}))
    with pytest.raises(FitError, match="commands torque, the bag's commands are duty"):
        load(bag, controller=str(f))


def test_a_closed_loop_bag_without_a_controller_is_refused(swept, capsys):
    bag, _, _ = swept
    assert main(_fit(bag)) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pass --controller" in err[0], err


def test_the_controller_from_the_bag_recipe(swept, tmp_path, capsys):
    """The run recipe in metadata.yaml custom_data (torsion.recipe, a JSON string) names the controller."""
    import shutil
    bag, ctl, cfg = swept
    b2 = tmp_path / "bag"
    shutil.copytree(bag, b2)
    meta = b2 / "metadata.yaml"
    doc = yaml.safe_load(meta.read_text())
    recipe = {"controller": {"node": "notch_controller", "parameters": cfg}, "params": {"name": "unknown_rig"},
              "sweep": {"injection": "reference"}}
    doc["rosbag2_bagfile_information"]["custom_data"] = {cl.RECIPE_KEY: json.dumps(recipe)}
    meta.write_text(yaml.safe_dump(doc, sort_keys=False))
    d = load(b2)
    assert d.closed_loop and d.closed_loop[0]["controller"]["from"].startswith("the bag's run recipe")
    assert d.closed_loop[0]["check"]["passed"]
    # open loop in the recipe but a reference injection in the data: refused
    doc["rosbag2_bagfile_information"]["custom_data"] = {cl.RECIPE_KEY: json.dumps({**recipe, "controller": None})}
    meta.write_text(yaml.safe_dump(doc, sort_keys=False))
    with pytest.raises(FitError, match="says open loop"):
        load(b2)
    # --controller FILE comes before the recipe
    assert load(b2, controller=str(ctl)).closed_loop[0]["controller"]["from"] == f"--controller {ctl}"
