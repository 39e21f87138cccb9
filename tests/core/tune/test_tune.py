"""torsion tune: the loop set's figures are the campaign's, the search meets its requirements on every
plant (checked by the campaign's own functions), and plants drawn from a fit follow its covariance."""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.stats
import yaml

from torsion import figures as F
from torsion import params as params_mod
from torsion.campaign import spec as spec_mod
from torsion.cli import main
from torsion.laws.closed_loop import sampled_loop
from torsion.laws.config import build_law, read_node_yaml
from torsion.laws.p import PLaw
from torsion.model import ChainModel
from torsion.tune import starting_design
from torsion.tune.loops import LoopSet
from torsion.tune.search import Requirements, law_of, tune, worst
from torsion.tune.space import space
from torsion_testing import ROOT

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "fit"))
from synth import SETS, synthetic  # noqa: E402


def _plants(n: int) -> tuple[spec_mod.Spec, list[params_mod.DriveParams]]:
    doc = yaml.safe_load((ROOT / "campaigns" / "robustness.yaml").read_text())
    doc["samples"] = n
    sp = spec_mod.loads(yaml.safe_dump(doc), ROOT / "campaigns")
    return sp, sp.drive_params()


def test_loop_set_figures_are_the_campaigns():
    """Poles, margins, TR figures and the step's command of the loop set equal torsion.figures' on
    the same plants to 1e-9 (dB, deg, |z|, oz-in): one computation, evaluated faster."""
    _, plants = _plants(5)
    cfg = starting_design("notch", plants[0], "lofaro2008", mode="torque", dt_s=1e-3)
    law = build_law({**cfg, "kp": 2.0, "notch_width": 0.1, "notch_depth": 0.02})
    got = LoopSet(plants, "torque", 1e-3).figures(law, command=True)
    for p, g in zip(plants, got):
        st = F.stability_figures(p, law, 1e-3)
        tr = F.tr_figures(F.analytic_response(p, law, 1e-3), F.open_loop_figures(p, "analytic"), 25)
        step = F.step_figures(p, law, 1e-3, amplitude=0.1)
        assert g.max_abs_pole_z == pytest.approx(st["max_abs_pole_z"], abs=1e-12)
        assert g.gain_margin_db == pytest.approx(st["gain_margin_db"], abs=1e-9)
        assert g.phase_margin_deg == pytest.approx(st["phase_margin_deg"], abs=1e-9)
        assert g.tr_mag_change_db == pytest.approx(tr["tr_mag_change_db"], abs=1e-9)
        assert g.tr_phase_change_deg == pytest.approx(tr["tr_phase_change_deg"], abs=1e-9)
        assert g.max_abs_command == pytest.approx(step["max_abs_command"], abs=1e-12)


def test_step_command_from_the_modes_is_the_stepped_ones_on_a_rig_with_a_delay():
    """The duty-driven unknown rig with a drive pole and a 1.3-period delay (delayed commands as
    states: poles at z = 0): the step's largest command from the loop's modes equals step_samples'
    to 1e-12 duty, for a notch and a PD."""
    from torsion.tune.loops import step_command_peak
    m = params_mod.to_mapping(params_mod.load(str(ROOT / "torsion_rig_driver" / "config" / "unknown_rig.yaml")))
    p = params_mod.from_mapping({**m, "delay_s": 0.009}, name="rig-delay")
    mdl = ChainModel(p, "duty")
    for cfg in (starting_design("notch", p, "lofaro2008", mode="duty", dt_s=0.007),
                starting_design("pd", p, "lofaro2008", mode="duty", dt_s=0.007)):
        loop = sampled_loop(mdl, build_law(cfg), 0.007)
        assert loop.stable
        want = float(np.max(np.abs(F.step_samples(loop, 0.1, "position[0]", 30.0)["u"])))
        assert step_command_peak(loop, 0.1, 30.0) == pytest.approx(want, abs=1e-12)


def test_bandwidth_of_a_rigid_pd_loop_is_the_second_order_formula():
    """A stiff coupler (TR at ~30 krad/s) leaves a rigid inertia J_t: with PD at 1e-5 s the loop
    r -> th_a is kp / (J_t s^2 + kd s + kp) (the reference's rate not fed), whose -3 dB bandwidth is
    w_n sqrt(1 - 2 z^2 + sqrt(4 z^4 - 4 z^2 + 2)); within 0.5 %."""
    p = params_mod.from_mapping({"units": "SI", "inertias": [1e-3, 1e-3], "couplers": [{"stiffness": 1e6,
                                 "damping": 0.0}], "damping": [0.0, 0.0]}, name="rigid")
    kp, kd, jt = 4.0, 0.08, 2e-3
    wn, z = math.sqrt(kp / jt), kd / (2 * math.sqrt(kp * jt))
    want = wn * math.sqrt(1 - 2 * z * z + math.sqrt(4 * z ** 4 - 4 * z * z + 2))
    got = F.bandwidth_rad_s(sampled_loop(ChainModel(p, "torque"), PLaw(kp, kd), 1e-5))
    assert got == pytest.approx(want, rel=5e-3)


def test_tuned_pd_meets_every_requirement_on_every_plant_and_beats_the_start():
    """10 plants of the robustness spec: the tuned PD is stable with >= 6 dB / 30 deg on each (checked
    with torsion.figures, not the loop set), keeps the start's bandwidth, and its worst TR magnitude
    change is at least 3 dB below the start design's."""
    sp, plants = _plants(10)
    start = starting_design("pd", sp.nominal, "lofaro2008", mode="torque", dt_s=1e-3)
    s = space("pd", sp.nominal, "lofaro2008", start, mode="torque", dt_s=1e-3)
    bw = F.bandwidth_rad_s(sampled_loop(ChainModel(sp.nominal, "torque"), law_of(s, s.coordinates(start)), 1e-3))
    req = Requirements(6.0, 30.0, 0.0, bw)
    loops = LoopSet(plants, "torque", 1e-3)
    out = tune(s, loops, req, start, maxiter=6)
    assert out.feasible
    law = build_law(out.config)
    for p in plants:
        st = F.stability_figures(p, law, 1e-3)
        assert st["stability"] == "stable" and st["gain_margin_db"] >= 6.0 and st["phase_margin_deg"] >= 30.0
        assert F.bandwidth_rad_s(sampled_loop(ChainModel(p, "torque"), law, 1e-3)) >= bw
    assert worst(out.figures) <= worst(loops.figures(law_of(s, s.coordinates(start)))) - 3.0


def _fit_result(tmp_path: Path) -> Path:
    mapping, band, dt = SETS["servo-si"]
    _, data = synthetic(mapping, band, dt, seed=1)
    pts = [{"w_rad_s": float(w), "gain_db": float(g), "phase_deg": float(ph), "quality": 60.0, "coherence": 0.9999}
           for w, g, ph in zip(data.w_rad_s, data.gain_db, data.phase_deg)]
    src = tmp_path / "bode.json"
    src.write_text(json.dumps({"injection": "plant_input", "dt_s": data.dt_s, "units": data.units,
                               "input": data.input, "output": "position[0]", "points": pts}))
    assert main(["fit", str(src), "--structure", "two-inertia", "--out", str(tmp_path / "fit")]) == 0
    return tmp_path / "fit" / "fit.json"


def test_fit_draws_follow_the_fits_covariance_within_the_ellipsoid(tmp_path):
    fit = _fit_result(tmp_path)
    doc = json.loads(fit.read_text())
    _, draws = spec_mod.load_fit(str(fit), 0.999)
    assert list(draws.paths) == doc["free"]
    x = draws.draw(7, 4000)
    mean, cov = np.array(draws.mean), np.array(draws.cov)
    sd = np.sqrt(np.diag(cov))
    # 4000 draws truncated at 0.999: mean within 4 standard errors, standard deviations within 5 %
    assert np.all(np.abs(x.mean(axis=0) - mean) <= 4 * sd / math.sqrt(x.shape[0]))
    assert np.allclose(x.std(axis=0), sd, rtol=0.05)
    _, half = spec_mod.load_fit(str(fit), 0.5)
    y = half.draw(7, 500)
    d = y - mean
    assert np.all(np.einsum("ij,jk,ik->i", d, np.linalg.pinv(cov), d) <= scipy.stats.chi2.ppf(0.5, len(mean)))
    assert np.array_equal(half.draw(7, 500), y)         # the seed fixes the plants


def test_campaign_spec_draws_its_plants_from_a_fit(tmp_path):
    fit = _fit_result(tmp_path)
    spec = tmp_path / "fitted.yaml"
    spec.write_text(yaml.safe_dump({"seed": 3, "samples": 4, "fit": {"result": "fit/fit.json", "confidence": 0.9},
                                    "laws": [{"law": "p", "dt_s": 1e-3, "gains": {"kp": 1.0, "kd": 0.01}}]}))
    sp = spec_mod.load(spec)
    assert sp.nominal.units == "SI" and set(sp.varied) == set(json.loads(fit.read_text())["free"])
    plants = sp.drive_params()
    assert len(plants) == 4 and len({p.inertias[1] for p in plants}) == 4
    bad = tmp_path / "nocov.json"
    bad.write_text(json.dumps({"params": {}, "free": []}))
    spec.write_text(yaml.safe_dump({"seed": 3, "samples": 4, "params": "lofaro2008", "fit": {"result": "nocov.json"},
                                    "laws": [{"law": "p", "dt_s": 1e-3}]}))
    with pytest.raises(spec_mod.SpecError, match="fit.result: .*not a torsion fit result with a covariance"):
        spec_mod.load(spec)


def test_tune_cli_from_a_fit_writes_a_design_the_controller_loads(tmp_path, capsys):
    """identify, then design for what you do not know: torsion fit, then torsion tune --fit."""
    fit = _fit_result(tmp_path)
    capsys.readouterr()
    rc = main(["tune", "pd", "--fit", str(fit), "--samples", "6", "--maxiter", "4", "--tradeoff", "none",
               "--out", str(tmp_path / "tune"), "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert rc == (0 if doc["feasible"] else 1)
    cfg = read_node_yaml(tmp_path / "tune" / "pd_tuned.yaml")
    assert cfg["kp"] == pytest.approx(doc["tuned"]["kp"], rel=1e-12) and cfg["law"] == "p"
    build_law(cfg)                                    # what the controller node builds from it
    assert (tmp_path / "tune" / "tune.png").stat().st_size > 10_000
    assert doc["plants"]["count"] == 6 and "fit" in doc["plants"]["source"]
