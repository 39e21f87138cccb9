"""``torsion campaign --through-nodes``: each member's sweeps as composed lockstep runs of the real
nodes (recorder, analyzer, the law's controller, plant in one torsion_ros container), in parallel
on two dask workers, each in a ROS domain of its own; the figures equal the core members' and
the bags are whole and readable by an independent MCAP reader; a member whose run fails is a row
with the container's reason."""
from __future__ import annotations

import dataclasses
import json
import math
import os
import re
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from torsion import campaign

pytestmark = pytest.mark.ros

#: two plants (J_L within +-20 %), the modal law (it reads reference.position only, so the core's
#: linear sweep and the analyzer's reference, which also carries r' and r'', drive the same loop),
#: a short stepped-sine plan: 90 points (10 band + 2 x 40 around w_ar and w_r), ~26 s simulated, and
#: no closed-loop refinement (a node member has none: each golden-section step would be a run)
SPEC = """
campaign: nodes-small
seed: 7
params: lofaro2008
samples: 2
parameters:
  inertias[1]: {distribution: uniform, low: -20, high: 20, unit: "%"}
laws:
  - law: modal
    dt_s: 1.0e-3
    gains: {gamma: [-100.0, -40000.0], decay_1_s: 5.0}
figures:
  method: swept
  open_loop: analytic
  points: 10
  step: {max_duration_s: 5.0}
sweep: {settle_s: 0.05, settle_periods: 2.0, measure_periods: 2, max_settle_s: 0.2, settle_tol: 1.0e-3, refine_tol: 0}
"""

#: the node runs step the same ZOH plant and law as the core's closed-form sweep: the figures
#: agree to rounding (seen: 3e-12 dB / deg); this bound leaves room for a different summation order
TOL_DB_DEG = 1e-6
TR = ("tr_mag_change_db", "tr_phase_change_deg", "closed_loop_db_separation_db")


def _rows(out: Path) -> list[dict]:
    return pq.read_table(out / "results.parquet").to_pylist()


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("campaign-nodes")
    spec = campaign.loads(SPEC)
    core = campaign.run(spec, base / "core", workers=2)
    nodes = campaign.run(spec, base / "nodes", workers=2, through_nodes=True)
    return base, core, nodes


def test_node_figures_equal_the_core_members(runs):
    base, core, nodes = runs
    assert core["finished"] == nodes["finished"] == 2 and nodes["workers"] == 2
    a, b = _rows(base / "core"), _rows(base / "nodes")
    for rc, rn in zip(a, b):
        assert rn["reason"] == "" and rn["stable"] is True and rn["method"] == "nodes", rn["reason"]
        assert rc["method"] == "swept"
        for k in TR:
            assert math.isfinite(rn[k]) and abs(rn[k] - rc[k]) <= TOL_DB_DEG, (rn["member"], k, rn[k], rc[k])
        assert rn["tr_mag_change_db"] > 10.0           # the TR feature is there to compare (55-58 dB here)
        assert rn["measured_points"] == rc["measured_points"] == 93   # 90 band + 2 slope + 1 level
        # the other figures are the core's, from the member's model
        for k in ("gain_margin_db", "phase_margin_deg", "settling_time_s", "w_ar_rad_s", "inertias[1]"):
            assert rn[k] == rc[k], k


def test_bags_whole_and_readable_domains_apart(runs):
    base, _, _ = runs
    from mcap.reader import make_reader

    from torsion.bag import field_arrays
    domains, workers = {}, {}
    for row in _rows(base / "nodes"):
        top = base / "nodes" / "members" / f"m{row['member']:07d}"
        sweeps = sorted(top.glob("sweep*"))
        assert [s.name for s in sweeps] == ["sweep1", "sweep2", "sweep3"]
        for sw in sweeps:
            k = field_arrays(sw / "bag", "/state", ["sample_index"])["sample_index"]
            # every State 0..n-1 in order; a State twice only where the plant says it republished it
            # (a lockstep plant paused for a late answer republishes its last State: both are in the bag)
            assert k.size > 0 and (np.diff(k) >= 0).all() and (np.unique(k) == np.arange(k[-1] + 1)).all(), sw
            twice = {int(x) for x in k[1:][np.diff(k) == 0]}
            paused = {int(x) for x in re.findall(r"paused at sample (\d+)", (sw / "container.log").read_text())}
            assert twice <= paused, (sw, twice, paused)
            result = json.loads((sw / "analyzer.json").read_text())
            assert result["status"] == "complete"
            (mcap_file,) = (sw / "bag").glob("*.mcap")
            with open(mcap_file, "rb") as fh:                            # an independent reader
                counts = {}
                for _schema, channel, _msg in make_reader(fh).iter_messages():
                    counts[channel.topic] = counts.get(channel.topic, 0) + 1
            assert counts["/state"] == k.size and counts["/frequency_point"] == len(result["points"])
            assert counts["/frequency_response"] == 1 and counts["/command"] >= k[-1]
            run = json.loads((sw / "run.json").read_text())
            assert run["exit_code"] == 0
            domains.setdefault(row["member"], set()).add(run["ros_domain_id"])
            workers[row["member"]] = run["worker_pid"]
    # a worker keeps one domain; the two workers (members in parallel) never share one
    assert all(len(d) == 1 for d in domains.values())
    assert len(set(workers.values())) == 2 and len({min(d) for d in domains.values()}) == 2


def test_a_failing_node_run_is_a_row_with_its_reason(tmp_path, monkeypatch, ros_domain_id):
    """The container refuses the run (here: an analyzer parameter it does not know): the member is
    a row whose reason is the container's exit and its one-line error, not a crash. A member run in
    this process claims its own domain for its container and leaves the session's ROS_DOMAIN_ID
    (and its claim) as they were: later tests of the session stay on their domain."""
    from torsion.campaign import member as member_mod
    from torsion.campaign import nodes

    real = nodes.sections

    def bad(*a, **kw):
        names, sec = real(*a, **kw)
        sec["analyzer"]["no_such_parameter"] = 1.0
        return names, sec
    monkeypatch.setattr(nodes, "sections", bad)
    m = dataclasses.replace(campaign.members(campaign.loads(SPEC))[0], nodes_dir=str(tmp_path / "members"))
    row = member_mod.run_member(m)
    assert row["stable"] is None and row["reason"].startswith("nodes: container exited 2: "), row["reason"]
    assert "no_such_parameter" in row["reason"]
    assert row["tr_mag_change_db"] is None
    assert nodes.member_domain() != ros_domain_id and os.environ["ROS_DOMAIN_ID"] == str(ros_domain_id)
