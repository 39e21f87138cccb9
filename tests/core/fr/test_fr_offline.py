"""Offline recomputation from a recorded bag reproduces the online points."""
import numpy as np
import pytest
from fr_fixtures import lofaro, open_loop_sweep  # noqa: F401 (fixtures)

from torsion.fr.offline import recompute_bag, write_recording_bag


@pytest.fixture(scope="module")
def recorded(open_loop_sweep, tmp_path_factory):
    plan, result, rec = open_loop_sweep
    bag = tmp_path_factory.mktemp("bags") / "open_loop"
    write_recording_bag(rec, bag, dt_s=plan.dt_s)
    return result, bag


def test_bag_layout(recorded):
    _, bag = recorded
    assert (bag / "metadata.yaml").is_file() and (bag / "open_loop_0.mcap").is_file()


def test_offline_matches_online_within_0p05_db(recorded):
    result, bag = recorded
    off = recompute_bag(bag)
    a = result.arrays()
    og = np.array([p["gain_db"] for p in off["points"]])
    op = np.array([p["phase_deg"] for p in off["points"]])
    ow = np.array([p["w_rad_s"] for p in off["points"]])
    np.testing.assert_allclose(ow, a["w_rad_s"], rtol=1e-12)
    assert np.max(np.abs(og - a["gain_db"])) < 0.05
    assert np.max(np.abs((op - a["phase_deg"] + 180) % 360 - 180)) < 0.5
    assert off["w_r_rad_s"] == pytest.approx(result.w_r_rad_s, rel=1e-6)
    assert off["w_ar_rad_s"] == pytest.approx(result.w_ar_rad_s, rel=1e-6)


def test_lossy_recording_skips_broken_windows_and_says_so(open_loop_sweep):
    """Samples missing in a window (a recorder that fell behind) make that point unrecoverable:
    it is listed as skipped, never estimated from a broken window; the others still match."""
    from torsion.fr.offline import recompute
    plan, result, rec = open_loop_sweep
    keep = np.ones(rec.k.size, bool)
    first_window = np.flatnonzero(rec.measuring & (rec.point_index == 0))
    keep[first_window[10:15]] = False
    exc = {"sample_index": rec.k[keep], "injection": np.zeros(keep.sum(), int),
           "point_index": rec.point_index[keep], "w_rad_s": rec.w_rad_s[keep], "amplitude": np.ones(keep.sum()),
           "value": rec.excitation[keep], "measuring": rec.measuring[keep]}
    cmd = {"state_index": rec.k, "value": rec.command}
    st = {"sample_index": rec.k, "dt_s": np.full(rec.k.size, plan.dt_s), "position[0]": rec.output}
    off = recompute(exc, cmd, st)
    assert [s["point_index"] for s in off["skipped_points"]] == [0]
    assert off["skipped_points"][0]["missing_excitation_samples"] == 5
    assert len(off["points"]) == len(result.points) - 1


def test_torsion_bode_cli_writes_plot_table_and_report(recorded, tmp_path):
    import json

    from torsion.cli import main
    result, bag = recorded
    out = tmp_path / "out"
    assert main(["bode", str(bag), "--model", "lofaro2008", "--out", str(out)]) == 0
    for name in ("bode.png", "bode.svg", "bode.csv", "bode.json", "report.md"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    doc = json.loads((out / "bode.json").read_text())
    p0 = doc["points"][0]
    for key in ("w_rad_s", "gain_db", "phase_deg", "quality", "model_gain_db", "model_phase_deg"):
        assert key in p0
    err = np.array([p["gain_db"] - p["model_gain_db"] for p in doc["points"]])
    w = np.array([p["w_rad_s"] for p in doc["points"]])
    away = np.abs(w / 129.1 - 1) > 0.01
    assert np.max(np.abs(err[away])) < 0.1          # against the ZOH model, recomputed offline
    assert doc["w_r_rad_s"] == pytest.approx(201.44, rel=2e-3)


def test_offline_path_is_ros_free():
    import subprocess
    import sys
    code = ("import sys, torsion.fr, torsion.fr.offline, torsion.fr.blocksim, torsion.cli.bode, torsion.cli.report, "
            "torsion.plots; torsion.cli.bode.analyse; assert 'rclpy' not in sys.modules, 'rclpy imported'")
    subprocess.run([sys.executable, "-c", code], check=True)
