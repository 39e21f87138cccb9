"""``torsion design notch``: P / PD + notch on a parameter set's w_r, written as a controller config
that the controller node and ``torsion closed-loop`` load; the predicted loop has the margin asked."""

import numpy as np
import pytest
import yaml

from torsion.cli import main
from torsion.cli.closed_loop import analyse
from torsion.laws import build_law, read_node_yaml
from torsion.model import ChainModel
from torsion.params import load, to_mapping


@pytest.fixture(scope="module")
def rig_set(tmp_path_factory):
    """lofaro2008 with a 70 rad/s drive pole and a 3.4 ms delay, as torsion fit writes a rig's set."""
    m = to_mapping(load("lofaro2008"))
    m["motor"]["drive_pole_rad_s"] = 70.0
    m["delay_s"] = 3.4e-3
    path = tmp_path_factory.mktemp("rig") / "fit.yaml"
    path.write_text(yaml.safe_dump(m))
    return path


def test_duty_p_notch_for_the_rig(rig_set, tmp_path, capsys):
    out = tmp_path / "notch_fit.yaml"
    assert main(["design", "notch", "--params", str(rig_set), "--mode", "duty", "--dt-s", "0.007", "--out", str(out)]) == 0
    assert "P + notch" in capsys.readouterr().out
    cfg = read_node_yaml(out)
    law = build_law(cfg)
    assert law.name == "notch" and law.mode == "duty" and law.kd == 0.0
    assert law.w0_rad_s == pytest.approx(ChainModel(load("lofaro2008")).w_r_rad_s, rel=1e-12)
    res = analyse(str(out), None, 0.007)
    assert res["stability"] == "stable"
    assert 45.0 <= res["phase_margin_deg"] < 46.0          # the highest crossover with the margin asked
    assert res["phase_margin_w_rad_s"] <= ChainModel(load("lofaro2008")).w_ar_rad_s / 4 * (1 + 1e-9)
    # the delay is part of the prediction: without it the same gains have more margin
    undelayed = tmp_path / "undelayed.yaml"
    m = yaml.safe_load(rig_set.read_text())
    m.pop("delay_s")
    undelayed.write_text(yaml.safe_dump(m))
    assert analyse(str(out), str(undelayed), 0.007)["phase_margin_deg"] > res["phase_margin_deg"] + 3


def test_pd_notch_crosses_where_asked(tmp_path):
    out = tmp_path / "pd.yaml"
    assert main(["design", "notch", "--params", "lofaro2008", "--pd", "--crossover-rad-s", "30", "--phase-margin-deg",
                 "50", "--out", str(out)]) == 0
    res = analyse(str(out), None, 1e-3)
    assert res["stability"] == "stable"
    assert res["phase_margin_w_rad_s"] == pytest.approx(30.0, rel=1e-3)
    assert res["phase_margin_deg"] == pytest.approx(50.0, abs=0.05)


def test_impossible_design_is_one_line(tmp_path, capsys):
    rc = main(["design", "notch", "--params", "lofaro2008", "--out", str(tmp_path / "x.yaml")])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "add velocity feedback (PD)" in err
    assert not (tmp_path / "x.yaml").exists()


def test_rig_design_keeps_its_period_through_a_stall(rig_set, tmp_path):
    """The design is for the rig's nominal 7 ms cycle (``period_s`` in the config): a State whose dt_s
    says 16 ms (a host stall; Nyquist 196 rad/s, below the 204.9 rad/s notch) steps the same filter
    instead of redesigning it at 16 ms (which cannot hold the notch: a law error, a fault)."""
    from torsion.errors import LawError
    from torsion.laws.base import Measurement, Reference

    out = tmp_path / "notch_fit.yaml"
    assert main(["design", "notch", "--params", str(rig_set), "--mode", "duty", "--dt-s", "0.007", "--out", str(out)]) == 0
    cfg = read_node_yaml(out)
    assert cfg["period_s"] == 0.007
    fixed, free = build_law(cfg), build_law({**cfg, "period_s": 0.0})
    assert fixed.lti(0.016) is fixed.lti(0.007)

    def run(law, dts):
        law.reset()
        return [law.step(Measurement(position=np.array([0.01 * i, 0.0]), velocity=np.zeros(2), acceleration=np.zeros(2)),
                         Reference(position=0.0), dt) for i, dt in enumerate(dts)]
    nominal, stalled = run(fixed, [0.007] * 6), run(fixed, [0.007] * 3 + [0.016] + [0.007] * 2)
    np.testing.assert_allclose(stalled, nominal, rtol=0, atol=0)     # one design: the same samples
    with pytest.raises(LawError, match="Nyquist|notch"):
        run(free, [0.007] * 3 + [0.016])
