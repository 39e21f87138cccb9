"""torsion design modal / torsion closed-loop: JSON keys and the numbers behind them."""
import json
from pathlib import Path

import pytest

from torsion.cli import main

CONFIG = Path(__file__).resolve().parents[3] / "torsion_control" / "config"


def _json(capsys, argv):
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_design_modal_whalley(capsys):
    res = _json(capsys, ["design", "modal", "--params", "whalley2000", "--gamma", "-1,-3", "--decay", "0.5", "--json"])
    assert res["H"] == pytest.approx([2.0, 1.0], rel=1e-12)
    assert res["input_gain"] == pytest.approx(100.0)
    assert res["damping"] == pytest.approx([100.0, 100.0])
    ev = sorted(complex(*z).imag for z in res["closed_loop_eigenvalues"])
    assert ev == pytest.approx([-1.6583124, -0.8660254, 0.8660254, 1.6583124], rel=1e-7)
    assert all(z[0] == pytest.approx(-0.5, rel=1e-9) for z in res["closed_loop_eigenvalues"])


def test_design_modal_bad_gamma(capsys):
    assert main(["design", "modal", "--gamma", "-1,2", "--decay", "0.5"]) == 2
    assert "negative" in capsys.readouterr().err


@pytest.mark.parametrize("law", ["p", "notch", "lowpass", "re", "modal"])
def test_closed_loop_json(capsys, law):
    res = _json(capsys, ["closed-loop", "--controller", str(CONFIG / f"{law}.yaml"), "--json"]
                + (["--dt-s", "2e-6"] if law == "re" else []))
    for key in ("stability", "poles_z", "poles_s", "rightmost_pole_s", "gain_margin_db", "phase_margin_deg",
                "resonant_peak_db"):
        assert key in res
    assert res["law"] == law
    # the shipped PD designs are stable (tests/core/cli/test_cli_closed_loop.py: their margins);
    # RE's rate loop leaves th_a a free integrator (z = 1)
    assert res["stability"] == {"p": "stable", "notch": "stable", "lowpass": "stable", "re": "marginal",
                                "modal": "stable"}[law]


def test_closed_loop_eq36(capsys, tmp_path):
    f = tmp_path / "p10.yaml"
    f.write_text("/**:\n  ros__parameters:\n    law: p\n    kp: 10.0\n    mode: voltage\n")
    res = _json(capsys, ["closed-loop", "--controller", str(f), "--json"])
    assert max(z[0] for z in res["continuous_poles_s"]) == pytest.approx(-3.909, abs=0.01)
    assert res["stability"] == "stable" and res["input"] == "voltage"


def test_closed_loop_rejects_smc(capsys):
    assert main(["closed-loop", "--controller", str(CONFIG / "smc.yaml")]) == 2
    assert "nonlinear" in capsys.readouterr().err
