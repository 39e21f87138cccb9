"""An independent MCAP reader of another implementation (Foxglove's TypeScript @mcap/core indexed
reader + @foxglove/rosmsg2-serialization, from npm) opens the bags and decodes every message:
one written by the recorder node from DDS, a zstd-compressed one, and one repaired after truncation."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests" / "core" / "bag"))

from bagmsgs import wait_for  # noqa: E402


@pytest.fixture(scope="module")
def js_reader() -> Path:
    if shutil.which("node") is None or shutil.which("npm") is None:
        pytest.skip("node/npm not installed")
    if not (HERE / "node_modules" / "@mcap" / "core").is_dir():
        r = subprocess.run(["npm", "ci", "--no-audit", "--no-fund"], cwd=HERE, capture_output=True, text=True,
                           timeout=300)
        if r.returncode != 0:
            text = r.stderr + r.stdout
            if any(s in text for s in ("ENOTFOUND", "EAI_AGAIN", "ECONNREFUSED", "ETIMEDOUT", "network")):
                pytest.skip(f"npm cannot reach its registry: {text.strip().splitlines()[-1]}")
            raise AssertionError(f"npm ci failed:\n{text}")
    return HERE / "read_bag.mjs"


def js_read(reader: Path, files) -> dict:
    r = subprocess.run(["node", str(reader), *map(str, files)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def _check_all_decoded(res: dict, expected_counts: dict[str, int]) -> None:
    assert res["profile"] == "ros2"
    assert {t: v["count"] for t, v in res["topics"].items()} == expected_counts
    for topic, v in res["topics"].items():
        assert v["errors"] == [] and v["decoded"] == v["count"], (topic, v["errors"])
        assert v["max_trailing_bytes"] < 4, (topic, v["max_trailing_bytes"])  # CDR pads to 4 bytes at most
        assert v["message_encoding"] == "cdr" and v["schema_encoding"] == "ros2msg"
        assert v["topic_type_hash"].startswith("RIHS01_") and v["has_offered_qos_profiles"]
    assert res["statistics_message_count"] == sum(expected_counts.values())


def test_js_decodes_zstd_and_repaired_bags(js_reader, tmp_path):
    from bagmsgs import T0_NS, clock_cdr, command_cdr, make_types, state_cdr

    from torsion.bag import BagWriter, repair
    types = make_types()
    n = 1500
    for compression in ("", "zstd"):
        bag = tmp_path / f"b{compression}"
        with BagWriter(bag, types=types, compression=compression, chunk_size=16 * 1024) as w:
            w.add_topic("/state", "torsion_msgs/msg/State")
            w.add_topic("/command", "torsion_msgs/msg/Command")
            w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
            for k in range(n):
                w.write("/state", T0_NS + k, state_cdr(types, k))
                w.write("/command", T0_NS + k, command_cdr(types, k, 0.5 * k))
                w.write("/clock", T0_NS + k, clock_cdr(types, k))
        res = js_read(js_reader, [bag / f"{bag.name}_0.mcap"])
        _check_all_decoded(res, {"/state": n, "/command": n, "/clock": n})
        st = res["topics"]["/state"]
        assert st["sample_index"] == list(range(n))
        assert st["last"]["position"]["1"] == pytest.approx(0.5 * (n - 1))
        # none given: the log time, as rosbag2's writer (both are JS Numbers here: compare them, not digits)
        assert st["publish_time_last"] == st["log_time_last"]
        assert float(st["publish_time_last"]) == float(T0_NS + n - 1)
        assert res["topics"]["/command"]["last"]["value"] == pytest.approx(0.5 * (n - 1))
        assert st["topic_type_hash"] == types.rihs01("torsion_msgs/msg/State")
    # cut a copy short (a killed recorder), repair it: the JS reader opens it and decodes all that is left
    cut = tmp_path / "cut"
    cut.mkdir()
    data = (tmp_path / "b" / "b_0.mcap").read_bytes()
    (cut / "cut_0.mcap").write_bytes(data[: len(data) * 3 // 5])
    rep = repair(cut)
    kept = rep["message_count"]
    assert 0 < kept < 3 * n
    res = js_read(js_reader, [cut / "cut_0.mcap"])
    assert sum(v["count"] for v in res["topics"].values()) == kept == res["statistics_message_count"]
    assert all(v["decoded"] == v["count"] and not v["errors"] for v in res["topics"].values())
    ks = res["topics"]["/state"]["sample_index"]
    assert ks == list(range(len(ks)))


@pytest.mark.ros
def test_js_decodes_every_message_the_recorder_wrote(js_reader, spawn, ros_context, tmp_path):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from torsion.bag import info
    from torsion_msgs.msg import Command, State
    from torsion_ros import CONTROL_QOS, time_msg

    bag = tmp_path / "rec"
    rec = spawn("torsion_control", "recorder",
                ros_args=["-p", f"bag:={bag}", "-p", "discovery_period_s:=0.1", "-p",
                          "topics:=state:torsion_msgs/msg/State,command:torsion_msgs/msg/Command,"
                          "joint_states:sensor_msgs/msg/JointState,/clock:rosgraph_msgs/msg/Clock"])
    node = rclpy.create_node("js_bag_pub", context=ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    pubs = {"state": node.create_publisher(State, "state", CONTROL_QOS),
            "command": node.create_publisher(Command, "command", CONTROL_QOS),
            # deep writer histories: this test is about decoding every message, so none may be overwritten
            # in a writer's history while the recorder is behind (depth 10 can lose a burst)
            "joint_states": node.create_publisher(JointState, "joint_states", CONTROL_QOS),
            "clock": node.create_publisher(Clock, "/clock", CONTROL_QOS)}
    n = 300
    try:
        # both ends of every match: the recorder's readers have matched these writers (its log) and these
        # writers have matched its readers; a writer that has not yet sends nothing to that reader, and a
        # volatile reader matched later gets none of it (clean-clone CI, the session's first ROS test:
        # 0 of 300 States, 128 of 300 Commands recorded)
        ok = wait_for(lambda: all(f"matched /{t}: 1 publisher(s)" in spawn.log(rec) for t in pubs)
                      and all(p.get_subscription_count() >= 1 for p in pubs.values()), 30,
                      spin=lambda: ex.spin_once(timeout_sec=0.01))
        assert ok, spawn.log(rec)
        wait_for(lambda: False, 0.5, spin=lambda: ex.spin_once(timeout_sec=0.01))
        for k in range(n):
            stamp = time_msg(k * 1_000_000)
            s = State(sample_index=k, dt_s=1e-3, units="oz-in", position=[0.001 * k, 0.0], velocity=[0.0, 0.0],
                      acceleration=[0.0, 0.0], torque=0.0, motor_current=float("nan"))
            s.header.stamp = stamp
            pubs["state"].publish(s)
            c = Command(state_index=k, mode=0, value=-0.5 * k)
            c.header.stamp = stamp
            pubs["command"].publish(c)
            js = JointState(name=["actuator", "load"], position=[0.001 * k, 0.0], velocity=[0.0, 0.0], effort=[0.0])
            js.header.stamp = stamp
            pubs["joint_states"].publish(js)
            pubs["clock"].publish(Clock(clock=stamp))
            if k % 20 == 0:
                time.sleep(0.003)
        wait_for(lambda: False, 0.5, spin=lambda: ex.spin_once(timeout_sec=0.01))
    finally:
        ex.shutdown()
        node.destroy_node()
    assert spawn.stop(rec) == 0, spawn.log(rec)
    res = js_read(js_reader, [bag / "rec_0.mcap"])
    _check_all_decoded(res, {"/state": n, "/command": n, "/joint_states": n, "/clock": n})
    assert res["topics"]["/state"]["sample_index"] == list(range(n))
    assert res["topics"]["/state"]["last"]["motor_current"] is None  # NaN survives (JSON null)
    assert res["topics"]["/joint_states"]["last"]["name"] == ["actuator", "load"]
    assert res["topics"]["/command"]["last"]["value"] == pytest.approx(-0.5 * (n - 1))
    py = {t["name"]: (t["type"], t["count"], t["type_hash"]) for t in info(bag)["topics"]}
    assert {t: (v["type"], v["count"], v["topic_type_hash"]) for t, v in res["topics"].items()} == py
