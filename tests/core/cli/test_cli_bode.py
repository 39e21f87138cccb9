"""torsion bode / torsion bag: a mistyped output, an --out that is a file, a folder that is no bag and an
unwritable target each give one line on stderr and exit 2 (no traceback, nothing written)."""
from __future__ import annotations

import pytest
from cli_run import torsion


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    """A three-point open-loop sweep of lofaro2008, recorded as a bag."""
    from torsion.fr import SweepPlan, gains_for
    from torsion.fr.offline import write_recording_bag
    from torsion.fr.simulate import simulate_sweep
    from torsion.model import ChainModel
    from torsion.params import load
    p = load("lofaro2008")
    plan = SweepPlan(dt_s=1e-3, frequencies_rad_s=(50.0, 100.0, 300.0), amplitude=0.05, settle_s=0.2,
                     refine=False)
    _, rec = simulate_sweep(ChainModel(p), plan, loop=gains_for(p, 20.0), record=True)
    path = tmp_path_factory.mktemp("bags") / "three"
    write_recording_bag(rec, path, dt_s=1e-3)
    return path


def _one_line_error(r, *words):
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


@pytest.mark.parametrize("output,hint", [("torque[7]", "write 'torque'"), ("position", "write 'position[i]'"),
                                         ("angle[0]", "outputs: position[i]")])
def test_bad_output_is_one_line(bag, tmp_path, output, hint):
    _one_line_error(torsion("bode", bag, "--output", output, "--out", tmp_path / "out"), repr(output), hint)
    assert not (tmp_path / "out").exists()


def test_out_that_is_a_file_is_one_line(bag, tmp_path):
    f = tmp_path / "results"
    f.write_text("keep me")
    _one_line_error(torsion("bode", bag, "--out", f), "is a file, not a folder")
    assert f.read_text() == "keep me"


def test_unwritable_out_is_one_line(bag):
    _one_line_error(torsion("bode", bag, "--out", "/proc/torsion-bode-test"), "cannot write the results")


def test_empty_folder_is_not_a_bag_folder(tmp_path):
    line = _one_line_error(torsion("bode", tmp_path), "is not a bag folder", "neither metadata.yaml nor a .mcap")
    assert "repair" not in line                  # it used to send the user to bag repair, which then refused
    _one_line_error(torsion("bag", "repair", tmp_path), "is not a bag folder", "no .mcap")


def test_good_run_still_works(bag, tmp_path):
    r = torsion("bode", bag, "--model", "lofaro2008", "--out", tmp_path / "out")
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("3 points;") and (tmp_path / "out" / "bode.png").is_file()


def test_closed_loop_errors_are_located_and_given_over_the_coherent_points():
    """The headline's measured-vs-predicted line names where the largest errors are and, when some
    points are not coherent (a loaded host, a deep dip), gives the errors of the coherent ones too."""
    from torsion.cli.bode import error_text
    pts = [{"w_rad_s": 10.0, "gain_error_db": 0.1, "phase_error_deg": -1.5, "coherence": 0.9999},
           {"w_rad_s": 50.0, "gain_error_db": -0.3, "phase_error_deg": 0.5, "coherence": 0.995},
           {"w_rad_s": 189.0, "gain_error_db": 8.8, "phase_error_deg": 74.1, "coherence": 0.71}]
    text = error_text(pts)
    assert text.splitlines()[0] == ("max |gain error| 8.800 dB (at 189 rad/s), "
                                    "max |phase error| 74.10 deg (at 189 rad/s)")
    assert text.splitlines()[1].strip() == ("at the 2 of 3 points with coherence >= 0.99: max |gain error| "
                                            "0.300 dB (at 50 rad/s), max |phase error| 1.50 deg (at 10 rad/s)")
    assert "\n" not in error_text(pts[:2])                          # all coherent: one line
    assert "no point has coherence" in error_text(pts[2:])
    no_coh = [{k: v for k, v in p.items() if k != "coherence"} for p in pts]
    assert "\n" not in error_text(no_coh)                           # a run without coherence: one line
