"""A composed sweep (recorder + analyzer + plant in one container) killed or stopped mid-sweep loses at
most the point in progress: the analyzer's result_file holds every point measured so far (replaced
atomically after each point); after ``kill -9`` ``torsion bag repair`` closes the bag and ``torsion bode``
on it recomputes those points (the same gains as the online ones); SIGINT/SIGTERM mid-sweep exits 0,
quietly, with the bag closed (readable without repair) and the result marked ``interrupted``."""
from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import pytest
import yaml

from torsion_testing import wait_for

pytestmark = pytest.mark.ros

TOPICS = ",".join(f"{t}:torsion_msgs/msg/{m}" for t, m in (("state", "State"), ("command", "Command"),
                                                           ("excitation", "Excitation")))
W = [20.0, 30.0, 45.0, 70.0, 100.0, 150.0, 220.0, 330.0, 500.0, 700.0, 1000.0]


def _container(spawn, tmp: Path, freqs: list[float] = W, linger_s: float = 0.2):
    sec = {"recorder": {"bag": str(tmp / "bag"), "topics": TOPICS, "chunk_interval_s": 0.2},
           "analyzer": {"injection": "plant_input", "input": "torque", "control_period_s": 1e-3,
                        "frequencies_rad_s": ",".join(repr(w) for w in freqs), "amplitude": 0.05,
                        "settle_s": 0.3, "refine": False, "linger_s": linger_s, "loop_w_rad_s": 20.0, "result_file": str(tmp / "analyzer.json"),
                        "wait_subscribers": 1, "start_delay_s": 0.2},
           "plant": {"params": "lofaro2008", "mode": "lockstep", "control_period_s": 1e-3,
                     "wait_for_subscribers": 2, "joint_states_every": 0}}
    pf = tmp / "run.yaml"
    pf.write_text(yaml.safe_dump({k: {"ros__parameters": v} for k, v in sec.items()}))
    return spawn("torsion_ros", "container", "recorder", "analyzer", "plant", ros_args=["--params-file", str(pf)])


def _points(tmp: Path) -> tuple[str, list[dict]]:
    try:
        r = json.loads((tmp / "analyzer.json").read_text())   # never half a file: replaced atomically
    except FileNotFoundError:
        return "", []
    return r["status"], r["points"]


def _wait_points(spawn, c, tmp: Path, n: int) -> None:
    assert wait_for(lambda: len(_points(tmp)[1]) >= n or c.poll() is not None, 240, interval=0.05), spawn.log(c)
    assert c.poll() is None, f"the sweep ended before {n} points:\n{spawn.log(c)[-3000:]}"


def _bode(bag: Path, online: Path, out: Path) -> dict:
    from torsion.cli.bode import analyse
    res = analyse(str(bag), online=str(online))
    return res


def test_kill_9_mid_sweep_then_repair_and_bode_keep_the_points_measured(spawn, tmp_path):
    c = _container(spawn, tmp_path)
    _wait_points(spawn, c, tmp_path, 3)
    os.killpg(c.pid, signal.SIGKILL)
    c.wait(10)
    status, pts = _points(tmp_path)
    assert status == "running" and len(pts) >= 3 and all(p["point_index"] < len(W) for p in pts)
    from torsion.cli import main as cli
    assert cli(["bag", "repair", str(tmp_path / "bag")]) == 0
    res = _bode(tmp_path / "bag", tmp_path / "analyzer.json", tmp_path)
    oc = res["online_comparison"]
    # the points the analyzer had written are recomputed offline with the same gain (same windows, same
    # estimator); the last one may be missing: its samples may still have been in the recorder's open chunk
    # (closed every chunk_interval_s = 0.2 s) when the kill came
    assert oc["points_compared"] >= len(pts) - 1, oc
    assert oc["max_gain_difference_db"] < 0.01, oc


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_stop_mid_sweep_exits_0_with_the_bag_closed_and_the_points_kept(spawn, tmp_path, sig):
    c = _container(spawn, tmp_path)
    _wait_points(spawn, c, tmp_path, 2)
    os.killpg(c.pid, sig)
    assert c.wait(60) == 0, spawn.log(c)[-3000:]
    log = spawn.log(c)
    assert "Traceback" not in log and "[FATAL]" not in log, log[-3000:]
    status, pts = _points(tmp_path)
    assert status == "interrupted" and len(pts) >= 2
    from torsion.bag import info
    assert (tmp_path / "bag" / "metadata.yaml").is_file()
    assert info(tmp_path / "bag")["message_count"] > 0          # closed: reads without repair
    res = _bode(tmp_path / "bag", tmp_path / "analyzer.json", tmp_path)
    assert res["online_comparison"]["points_compared"] >= len(pts)


def test_a_stop_after_the_sweep_while_the_run_shuts_down_exits_0_and_keeps_the_result(spawn, tmp_path):
    """SIGTERM once the sweep is complete, while the container lingers and closes its nodes."""
    c = _container(spawn, tmp_path, W[:2], linger_s=5.0)
    assert wait_for(lambda: _points(tmp_path)[0] == "complete" or c.poll() is not None, 240, interval=0.05), \
        spawn.log(c)
    os.killpg(c.pid, signal.SIGTERM)
    assert c.wait(60) == 0, spawn.log(c)[-3000:]
    log = spawn.log(c)
    assert "Traceback" not in log and "[FATAL]" not in log, log[-3000:]
    status, pts = _points(tmp_path)
    assert status == "complete" and len(pts) == 2                 # not overwritten as interrupted
    from torsion.bag import info
    assert info(tmp_path / "bag")["message_count"] > 0
