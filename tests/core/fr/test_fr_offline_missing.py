"""torsion bode says why a figure is missing instead of printing nan: a coarse unrefined sweep (the
main job's --quick), and a recording that ends inside a point (a killed recorder, a repaired bag)."""
import dataclasses
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
from fr_fixtures import lofaro, open_loop_sweep  # noqa: F401 (fixtures)

from torsion.fr import SweepPlan, gains_for
from torsion.fr.offline import write_recording_bag
from torsion.fr.simulate import simulate_sweep

TORSION = str(Path(sys.executable).parent / "torsion")
NAN = re.compile(r"\bnan\b", re.IGNORECASE)


def _bode(bag, out):
    return subprocess.run([TORSION, "bode", str(bag), "--model", "lofaro2008", "--out", str(out)],
                          capture_output=True, text=True, timeout=120)


def test_quick_sweep_says_the_extrema_are_not_resolved(lofaro, tmp_path):
    p, model = lofaro
    plan = SweepPlan(dt_s=1e-3, w_min_rad_s=20.0, w_max_rad_s=1000.0, points_per_decade=6, amplitude=0.05,
                     settle_s=0.4, refine=False)                          # scripts/bench.sh --quick's open loop
    _, rec = simulate_sweep(model, plan, loop=gains_for(p, 20.0), record=True)
    write_recording_bag(rec, tmp_path / "quick", dt_s=1e-3)
    r = _bode(tmp_path / "quick", tmp_path / "out")
    assert r.returncode == 0, r.stderr
    head = r.stdout.split("\nwrote")[0]
    assert not NAN.search(head), head
    assert "w_ar not given" in head and "w_r not given" in head
    m = re.search(r"w_ar not resolved: the anti-resonance dip is near ([\d.]+) rad/s .* between points at ([\d.]+) "
                  r"and ([\d.]+) rad/s", head)
    assert m, head
    near, lo, hi = map(float, m.groups())
    assert lo < 129.1 < hi and lo < near < hi                            # the true w_ar is in that bracket
    assert "refine: true" in head
    report = (tmp_path / "out" / "report.md").read_text()
    assert "not resolved" in report and not NAN.search(report)


def test_recording_that_ends_inside_a_point_is_recomputed_up_to_there(open_loop_sweep, tmp_path):
    """80 % of a refined sweep's samples: the grid and the w_ar refinement are in, w_r's are not."""
    plan, result, rec = open_loop_sweep
    n = rec.k.size
    cut = int(0.8 * n)
    part = type(rec)(**{f.name: (v[:cut] if isinstance(v, np.ndarray) and v.shape[:1] == (n,) else v)
                        for f in dataclasses.fields(rec) for v in [getattr(rec, f.name)]})
    write_recording_bag(part, tmp_path / "half", dt_s=plan.dt_s)
    r = _bode(tmp_path / "half", tmp_path / "out")
    assert r.returncode == 0, r.stderr                  # it used to stop: "window ... not a whole number"
    head = r.stdout.split("\nwrote")[0]
    assert not NAN.search(head), head
    last = int(rec.point_index[cut - 1])
    assert f"the recording ends inside point {last}" in head
    given = {k: "not given" not in head.split(k)[1][:12] for k in ("w_ar", "w_r ")}
    assert any(not v for v in given.values()), head      # one extremum's refinement was cut off ...
    assert re.search(r"not resolved: the (anti-)?resonance (dip|peak) is near", head)   # ... and says why
    report = (tmp_path / "out" / "report.md").read_text()
    assert "The recording ends inside point" in report and not NAN.search(report)
