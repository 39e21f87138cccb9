"""torsion report thesis: Table 3 swept with refinement equals the exact analytic figures; the rows
carry the keys the issue lists; Table 4's continuous column passes its halving check."""
import json
import math
import subprocess
import sys

import pytest

from torsion import figures as F
from torsion.cli import report as R
from torsion.laws.closed_loop import continuous_response, sampled_loop
from torsion.laws.re import RELaw
from torsion.model import ChainModel

KEYS = ("tr_mag_change_db", "tr_phase_change_deg")


def _ol(jl):
    return F.open_loop_figures(R._params(jl), "analytic")


@pytest.mark.parametrize("ratio", [10])
def test_refined_digital_sweep_is_the_exact_figure(ratio):
    """The digital RE at 1e-4 s swept (grid + golden-section refinement on the measured extrema)
    against its exact sampled closed loop: within 0.1 dB (and 0.5 deg)."""
    jl = round(ratio * R.J_A, 9)
    p, law, ol = R._params(jl), R.re_digital_law(jl), _ol(jl)
    resp = F.swept_response(p, law, R.RE_DIGITAL_DT_S)
    swept = F.tr_figures(resp, ol, 25)
    exact = F.exact_tr_figures(sampled_loop(ChainModel(p, "voltage"), law, R.RE_DIGITAL_DT_S).response,
                               ol["model_w_ar_rad_s"], ol["model_w_r_rad_s"])
    print(f"ratio {ratio}: swept {swept['tr_mag_change_db']:.4f} dB {swept['tr_phase_change_deg']:.3f} deg, "
          f"exact {exact['tr_mag_change_db']:.4f} dB {exact['tr_phase_change_deg']:.3f} deg, "
          f"{swept['measured_points']} points ({swept['refined_points']} refined)")
    assert swept["refined_points"] > 0
    assert abs(swept["tr_mag_change_db"] - exact["tr_mag_change_db"]) < 0.1
    assert abs(swept["tr_phase_change_deg"] - exact["tr_phase_change_deg"]) < 0.5


def test_exact_figures_polish_the_grid():
    """exact_tr_figures on a coarse grid reaches the dense grid's value (the narrow ratio-100 pair)."""
    jl = round(100 * R.J_A, 9)
    ol = _ol(jl)
    war, wr = ol["model_w_ar_rad_s"], ol["model_w_r_rad_s"]
    volt = ChainModel(R._params(jl), "voltage")
    f = lambda w: continuous_response(volt, RELaw(), w)  # noqa: E731
    coarse, dense = F.exact_tr_figures(f, war, wr, points=2001), F.exact_tr_figures(f, war, wr, points=50001)
    assert abs(coarse["tr_mag_change_db"] - dense["tr_mag_change_db"]) < 0.01
    assert dense["tr_mag_change_db"] == pytest.approx(13.58, abs=0.01)


@pytest.mark.long
@pytest.mark.parametrize("ratio", list(R.TABLE3))
def test_table3_row_swept_equals_exact(ratio):
    """Every Table 3 row: the continuous RE swept and refined within 0.1 dB of its exact analytic
    figure; the digital RE at 1e-4 s stable and within 1 dB / 5 deg of the continuous RE."""
    row = R.re_row(ratio, 25, {})
    m, a, d = row["measured"], row["analytic"], row["digital"]
    print(f"ratio {ratio}: swept {m['tr_mag_change_db']:.3f} / {m['tr_phase_change_deg']:.2f}, exact "
          f"{a['tr_mag_change_db']:.3f} / {a['tr_phase_change_deg']:.2f}, digital {d['tr_mag_change_db']:.3f} / "
          f"{d['tr_phase_change_deg']:.2f} (stable {d['stable']})")
    assert abs(m["tr_mag_change_db"] - a["tr_mag_change_db"]) < 0.1
    assert abs(d["tr_mag_change_db"] - d["analytic"]["tr_mag_change_db"]) < 0.1
    assert d["stable"] is True
    assert abs(d["tr_mag_change_db"] - a["tr_mag_change_db"]) < 1.0
    assert abs(d["tr_phase_change_deg"] - a["tr_phase_change_deg"]) < 5.0


@pytest.mark.long
def test_report_json_keys_and_the_halving_check(tmp_path):
    """``torsion report thesis --ratios 0.5 --json``: the keys of issue 10; the continuous SMC column
    converged (halving its event grid moves the figures by <= 0.01 dB / deg)."""
    code = "import sys; from torsion.cli import main; sys.exit(main(sys.argv[1:]))"
    out = subprocess.run([sys.executable, "-c", code, "report", "thesis", "--ratios", "0.5", "--json",
                          "--out", str(tmp_path)], capture_output=True, text=True, timeout=3600)
    assert out.returncode == 0, out.stderr[-3000:]
    doc = json.loads((tmp_path / "thesis.json").read_text())
    (t3,), (t4,) = doc["table3"], doc["table4"]
    assert t3["ratio"] == 0.5 and t4["ratio"] == 0.5
    for col in ("measured", "digital"):
        assert all(math.isfinite(t3[col][k]) for k in KEYS)
    assert isinstance(t3["digital"]["stable"], bool)
    for col in ("thesis", "continuous", "sampled"):
        assert all(math.isfinite(t4[col][k]) for k in KEYS)
    ch = t4["continuous_check"]
    assert ch["tr_mag_change_moved_db"] <= 0.01 and ch["tr_phase_change_moved_deg"] <= 0.01
    assert "apparent inertia" in doc["table4_why"]


def test_closed_loop_figure_draws_each_loop_against_its_prediction(tmp_path):
    """The report's closed-loop figure: one PNG per loop, the measured closed loop against its own
    predicted closed loop (for the digital RE, a linear loop swept in closed form: within 0.05 dB /
    0.1 deg of it at every point, the TR cluster included), the open loop in a panel of its own."""
    from matplotlib.image import imread
    _, _, ol_fn = F.open_loop_sweeper(R._params(0.0033))
    ol = ol_fn([40.0, 100.0, 129.1, 160.0, 201.4, 400.0])
    law = R.re_digital_law(0.0033)
    w = [30.0, 120.0, 128.0, 129.5, 131.0, 200.0, 700.0]
    doc = R.figure_closed(tmp_path, "fig", "test", [
        ("", "digital RE", R.re_digital_sweeper(0.0033),
         ("sampled closed loop", R.predicted_re(0.0033, law, R.RE_DIGITAL_DT_S))),
        ("_ideal", "digital RE against th_a = r", R.re_digital_sweeper(0.0033), ("th_a = r", R.ideal_sliding))],
        ol, None, w_rad_s=w)
    main, other = doc["loops"]["main"], doc["loops"]["_ideal"]
    print(main, other)
    assert main["max_gain_error_db"] < 0.05 and main["max_phase_error_deg"] < 0.1
    assert other["max_gain_error_db"] > 5.0          # a wrong prediction shows (the RE loop integrates)
    for lp in (main, other):
        img = imread(tmp_path / lp["file"])
        assert img.shape[0] > img.shape[1]            # three panels: gain, phase, the open loop
