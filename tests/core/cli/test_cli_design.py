"""torsion design modal on a chain that lacks the damping the method needs: it says plainly that the
loop as built is unstable (or marginal) and what damping is missing."""
from __future__ import annotations

import json

from cli_run import torsion

CHAIN3 = """name: chain3-undamped
units: SI
inertias: [100.0, 50.0, 80.0]
couplers:
  - {stiffness: 100.0, damping: 0.0}
  - {stiffness: 60.0, damping: 0.0}
damping: [0.0, 0.0, 0.0]
"""


def test_undamped_chain_is_reported_unstable(tmp_path):
    f = tmp_path / "chain3.yaml"
    f.write_text(CHAIN3)
    r = torsion("design", "modal", "--params", f, "--gamma", "-1,-3,-5", "--decay", "0.5")
    assert r.returncode == 0, r.stderr
    assert "closed loop as built: unstable" in r.stdout
    warn = [ln for ln in r.stdout.splitlines() if ln.strip().startswith("WARNING:")]
    assert len(warn) == 1, r.stdout
    w = warn[0]
    assert "UNSTABLE" in w and "right half plane" in w
    assert "every inertia 2..3" in w and "50 N m s/rad on inertia 2" in w and "80 N m s/rad on inertia 3" in w
    # and the eigenvalues it prints do have a positive real part
    r = torsion("design", "modal", "--params", f, "--gamma", "-1,-3,-5", "--decay", "0.5", "--json")
    res = json.loads(r.stdout)
    assert max(z[0] for z in res["closed_loop_eigenvalues"]) > 0.05
    assert res["stability"] == "unstable" and res["warning"].startswith("the loop as built is UNSTABLE")
    assert "warning: the loop as built is UNSTABLE" in r.stderr       # --json: said on stderr too


def test_whalley_example_has_no_warning():
    r = torsion("design", "modal", "--params", "whalley2000", "--gamma", "-1,-3", "--decay", "0.5", "--json")
    res = json.loads(r.stdout)
    assert res["stability"] == "stable" and res["warning"] is None and r.stderr == ""
    assert res["placement_error_1_s"] < 1e-9
