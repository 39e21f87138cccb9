"""Benchmarks keep no node logs in /tmp: a benchmark's node process (torsion.bench._proc.Proc
without a log folder) logs to a temp file that is gone once the process is stopped, its text still
readable from the Proc; with a log folder the log is kept there."""
from __future__ import annotations

import time

import pytest

from torsion.bench._proc import Proc
from torsion_testing import wait_for

pytestmark = pytest.mark.ros


def test_a_benchmark_node_leaves_no_tmp_log(tmp_path):
    p = Proc("torsion_plant", "plant")
    assert p.log_path.exists() and str(p.log_path).startswith("/tmp/torsion-plant-")
    assert wait_for(lambda: "plant lofaro2008" in p.log(), 60.0), p.log()
    p.stop()
    assert not p.log_path.exists(), p.log_path
    assert "plant lofaro2008" in p.log()
    # (no glob of /tmp here: other pytest workers' benchmark nodes log there while this runs)
    # kept with the run when the benchmark is given a log folder
    with Proc("torsion_plant", "plant", log_dir=tmp_path) as q:
        t0 = time.monotonic()
        assert wait_for(lambda: "plant lofaro2008" in q.log(), 60.0), q.log()
    assert (tmp_path / "plant.log").exists() and time.monotonic() - t0 < 60
    assert "plant lofaro2008" in (tmp_path / "plant.log").read_text()
