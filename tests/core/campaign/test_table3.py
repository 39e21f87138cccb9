"""The shipped Table 3 campaign gives the rows of `torsion report thesis` (same computation,
torsion.figures): equal to 1e-9 dB / deg."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import yaml

from torsion import campaign
from torsion_testing import ROOT

SPEC = ROOT / "campaigns" / "table3.yaml"
KEYS = ("tr_mag_change_db", "tr_phase_change_deg", "closed_loop_db_separation_db", "open_loop_db_separation_db",
        "w_ar_rad_s", "w_r_rad_s")
J_A = 0.0023


def _close(a, b, tol=1e-9):
    if a is None or b is None:          # the report's nan (w_ar at J_L:J_a 0.01) is a null in the table
        return (a is None or a != a) and (b is None or b != b)
    return abs(a - b) <= tol


def test_spec_grid_is_the_reports_ratios():
    from torsion.cli.report import TABLE3
    spec = campaign.load(SPEC)
    assert [m.plant["inertias[1]"] for m in campaign.members(spec)] == [round(r * J_A, 9) for r in TABLE3]


def test_one_row_equals_the_reports(tmp_path):
    """J_L:J_a = 0.01 (the cheapest row: its band is at 0.8-3 krad/s)."""
    from torsion.cli.report import row
    doc = yaml.safe_load(SPEC.read_text())
    doc["parameters"]["inertias[1]"]["values"] = [0.000023]
    spec = tmp_path / "t3.yaml"
    spec.write_text(yaml.safe_dump(doc))
    campaign.run(campaign.load(spec), tmp_path / "out", workers=1)
    got = pq.read_table(tmp_path / "out" / "results.parquet").to_pylist()
    assert len(got) == 1 and got[0]["stable"] and got[0]["method"] == "swept"
    want = row(0.01, "re", 25, {})
    for k in KEYS:
        assert _close(got[0][k], want["measured"][k]), (k, got[0][k], want["measured"][k])
    assert got[0]["measured_points"] == want["measured_points"]


@pytest.mark.long
def test_all_rows_equal_the_report_cli(tmp_path):
    """The whole shipped spec against `torsion report thesis --no-smc --json` (about 15 min here)."""
    torsion = str(Path(sys.executable).parent / "torsion")
    rep = subprocess.run([torsion, "report", "thesis", "--no-smc", "--json", "--out", str(tmp_path / "rep")],
                         capture_output=True, text=True, check=True)
    doc = json.loads(rep.stdout[rep.stdout.index("{"):rep.stdout.rindex("}") + 1])
    subprocess.run([torsion, "campaign", str(SPEC), "--out", str(tmp_path / "camp")], check=True,
                   capture_output=True)
    rows = pq.read_table(tmp_path / "camp" / "results.parquet").to_pylist()
    assert len(rows) == len(doc["table3"]) == 7
    for r, t in zip(rows, doc["table3"]):
        assert r["inertias[1]"] == t["J_L"]
        for k in KEYS:
            assert _close(r[k], t["measured"][k]), (t["ratio"], k, r[k], t["measured"][k])
