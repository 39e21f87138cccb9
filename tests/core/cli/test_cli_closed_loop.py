"""torsion closed-loop: the shipped designs are stable with stated margins; an unstable or marginal
loop says why (which pole, which margin, at what frequency); no margin is ever printed as nan."""
from __future__ import annotations

import json
import math
import re

import pytest
from cli_run import CONFIG, torsion

#: shipped designs at 1 ms on lofaro2008 (torsion closed-loop; measured 59.5 / 59.2 / 46.6 deg and
#: 39.3 / 39.3 / 18.5 dB): floors that a real design keeps
NAN = re.compile(r"\b(nan|inf)\b", re.IGNORECASE)
FLOORS = {"p": (45.0, 20.0), "notch": (45.0, 20.0), "lowpass": (35.0, 12.0)}


@pytest.mark.parametrize("law", sorted(FLOORS))
def test_shipped_designs_are_stable_with_margins(capsys, law):
    from torsion.cli import main
    assert main(["closed-loop", "--controller", str(CONFIG / f"{law}.yaml"), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    pm_floor, gm_floor = FLOORS[law]
    assert res["stability"] == "stable", res["reason"]
    assert res["phase_margin_deg"] >= pm_floor
    assert res["gain_margin_db"] >= gm_floor
    # the margins are those of the listed crossovers (worst of each)
    assert min(abs(m) for _, m in res["crossovers"]["gain"]) == pytest.approx(res["phase_margin_deg"])
    assert res["reason"].startswith("stable:")


def test_p_without_velocity_feedback_says_which_margin_where(tmp_path):
    """The thesis' plain P (kd 0) at 1 ms: the hold's delay takes the rigid-body loop past -180 deg."""
    f = tmp_path / "p0.yaml"
    f.write_text((CONFIG / "p.yaml").read_text().replace("kd: 0.05", "kd: 0.0"))
    r = torsion("closed-loop", "--controller", f)
    assert r.returncode == 0, r.stderr
    first, why = r.stdout.splitlines()[:2]
    assert first.endswith(": unstable")
    m = re.search(r"pole pair at s = ([\d.e+-]+) \+- ([\d.]+)j 1/s.*crosses 0 dB at ([\d.]+) rad/s with phase "
                  r"margin (-[\d.]+) deg", why)
    assert m, why
    growth, w_pole, w_c, pm = map(float, m.groups())
    assert growth > 0 and w_pole == pytest.approx(7.31, abs=0.01) and w_c == pytest.approx(w_pole, rel=0.01)
    assert pm == pytest.approx(-0.21, abs=0.01)


def test_re_at_1_ms_names_the_nyquist_gain_margin_and_prints_no_nan():
    r = torsion("closed-loop", "--controller", CONFIG / "re.yaml", "--dt-s", "1e-3")
    assert r.returncode == 0, r.stderr
    assert not NAN.search(r.stdout) and ": unstable" in r.stdout
    m = re.search(r"real pole at z = (-[\d.]+).*at ([\d.]+) rad/s, the loop gain is \+([\d.]+) dB: gain margin "
                  r"(-[\d.]+) dB", r.stdout)
    assert m, r.stdout
    z, w, lg, gm = map(float, m.groups())
    assert z < -1 and w == pytest.approx(math.pi / 1e-3, rel=1e-6) and gm == pytest.approx(-lg)
    assert "gain margin: none positive" in r.stdout and "phase margin: none" in r.stdout


def test_re_at_2_us_is_marginal_by_its_integrator_and_says_so():
    r = torsion("closed-loop", "--controller", CONFIG / "re.yaml", "--dt-s", "2e-6", "--json")
    res = json.loads(r.stdout)
    assert res["stability"] == "marginal"
    assert "z = 1" in res["reason"] and "integrat" in res["reason"]
    assert res["phase_margin_deg"] == pytest.approx(1.11, abs=0.02)         # the 7.9 krad/s mode
    assert res["phase_margin_w_rad_s"] == pytest.approx(7907, rel=0.002)


@pytest.mark.parametrize("law,dt", [("p", "1e-3"), ("notch", "1e-4"), ("lowpass", "1e-5"), ("re", "1e-4"),
                                    ("re", "7e-6"), ("modal", "1e-3")])
def test_text_never_prints_nan(capsys, law, dt):
    from torsion.cli import main
    assert main(["closed-loop", "--controller", str(CONFIG / f"{law}.yaml"), "--dt-s", dt]) == 0
    out = capsys.readouterr().out
    assert not NAN.search(out), out


def test_the_prediction_is_the_loop_the_nodes_run(tmp_path, capsys):
    """Issue 18: `torsion closed-loop --controller notch_my.yaml` predicted -15.85 dB where the sweep
    measured -8.7 dB: it drove r alone while the analyzer sends r' (and r'') too, which a PD + notch
    reads. Its resonant peak is now the response a sweep measures: the core's sample-by-sample sweep
    through the same law (the analyzer's machine, reference injection) at the predicted peak
    frequency agrees within 0.05 dB; and the band it searched is said."""
    from torsion.cli import main
    from torsion.fr.plan import SweepPlan
    from torsion.fr.simulate import simulate_sweep
    from torsion.laws import build_law, read_node_yaml
    from torsion.model import ChainModel
    from torsion.params import load
    f = tmp_path / "notch_my.yaml"
    assert main(["design", "notch", "--params", "lofaro2008", "--pd", "--out", str(f)]) == 0
    capsys.readouterr()
    assert main(["closed-loop", "--controller", str(f), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    w = res["resonant_peak_w_rad_s"]
    law = build_law(read_node_yaml(f))
    plan = SweepPlan(dt_s=1e-3, frequencies_rad_s=(w,), amplitude=0.01, injection="reference", settle_s=4.0,
                     settle_tol=1e-7, max_settle_s=12.0, measure_periods=20, refine=False)
    sw, _ = simulate_sweep(ChainModel(load("lofaro2008"), law.mode), plan, controller=law)
    assert sw.status == "complete", sw.reason
    measured_db = sw.points[0].gain_db
    assert measured_db == pytest.approx(res["resonant_peak_db"], abs=0.05), (measured_db, res["resonant_peak_db"])
    m = ChainModel(load("lofaro2008"))
    assert res["resonant_peak_band_rad_s"] == pytest.approx([0.5 * m.w_ar_rad_s, 1.5 * m.w_r_rad_s])
    assert main(["closed-loop", "--controller", str(f)]) == 0
    text = capsys.readouterr().out
    assert "r with r' and r'' as the analyzer sends them, over w_ar/2..1.5 w_r = 64.55..302.2 rad/s" in text
