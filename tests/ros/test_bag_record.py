"""The recorder node over DDS: round trip of what was published (bytes, counts, types, times), topics
that appear later, no loss in a lockstep plant run, kill -9 then repair, a full disk."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import numpy as np
import pytest

from torsion_testing import ros_params

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests" / "core" / "bag"))

from bagmsgs import executable, file_order, wait_for  # noqa: E402

pytestmark = pytest.mark.ros

#: a recorder starved of CPU loses what keep-last(100) writers no longer hold; as root, raise its priority
NICE = {"niceness": -10} if os.geteuid() == 0 else {}


def _wait_log(spawn, proc, text, timeout=20.0) -> None:
    ok = wait_for(lambda: text in spawn.log(proc) or proc.poll() is not None, timeout)
    assert ok and text in spawn.log(proc), f"no {text!r} in the log:\n{spawn.log(proc)}"


@pytest.mark.parametrize("pkg, exe", [("torsion_control", "recorder"), ("torsion_control", "player")])
def test_executables_installed(pkg, exe):
    path = executable(pkg, exe)
    assert path.is_file() and path.stat().st_mode & 0o111, path


def test_round_trip_all_topics_also_late_ones(spawn, ros_context, tmp_path):
    """The bag holds the very bytes DDS delivered (a raw subscriber in the test sees the same bytes; CDR
    padding is not zeroed by Fast DDS, so they are compared with what was received, and the decoded
    content with what was published), every message, its type, header stamp and receive time."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.serialization import deserialize_message
    from rosbags.highlevel import AnyReader
    from sensor_msgs.msg import JointState

    from torsion.bag import field_arrays, read_messages
    from torsion_msgs.msg import State
    from torsion_ros import CONTROL_QOS, time_msg

    bag = tmp_path / "all"
    rec = spawn("torsion_control", "recorder",
                ros_args=ros_params(bag=str(bag), exclude="^/(rosout|parameter_events)$", discovery_period_s=0.1,
                              chunk_interval_s=0.2))
    node = rclpy.create_node("bag_test_pub", context=ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    raw: dict[str, list[bytes]] = {"/state": [], "/joint_states": []}
    sent: dict[str, list] = {"/state": [], "/joint_states": []}

    def spin(seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.01)

    try:
        from rclpy.qos import QoSProfile
        deep = QoSProfile(depth=1000)  # reliable, volatile; deep so that this test's own reader drops nothing
        node.create_subscription(State, "state", raw["/state"].append, deep, raw=True)
        node.create_subscription(JointState, "joint_states", raw["/joint_states"].append, deep, raw=True)
        pub = node.create_publisher(State, "state", CONTROL_QOS)
        # both ends must have matched: the writer's count alone can run ahead of the reader's side
        assert wait_for(lambda: pub.get_subscription_count() >= 2 and "matched /state: 1" in spawn.log(rec), 30,
                        spin=lambda: spin(0.01)), spawn.log(rec)
        for k in range(400):
            m = State(sample_index=k, dt_s=1e-3, units="oz-in", position=[0.1 * k, -0.2 * k],
                      velocity=[1.0, 2.0], acceleration=[0.0, 0.0], torque=float(k))
            m.header.stamp = time_msg(5_000_000_000 + k * 1_000_000)
            sent["/state"].append((m, 5_000_000_000 + k * 1_000_000, time.time_ns()))
            pub.publish(m)
            if k % 10 == 0:  # paced: a keep-last(100) writer drops what a slower reader has not acked
                spin(0.002)
        # a topic that appears after the recorder started
        late = node.create_publisher(JointState, "joint_states", 10)
        assert wait_for(lambda: late.get_subscription_count() >= 2 and "matched /joint_states: 1" in spawn.log(rec),
                        30, spin=lambda: spin(0.01)), spawn.log(rec)
        for k in range(50):
            m = JointState(name=["actuator", "load"], position=[float(k), 0.0])
            m.header.stamp = time_msg(7_000_000_000 + k)
            sent["/joint_states"].append((m, 7_000_000_000 + k, time.time_ns()))
            late.publish(m)
            spin(0.002)
        t_end = time.time_ns()
        wait_for(lambda: len(raw["/state"]) == 400 and len(raw["/joint_states"]) == 50, 10,
                 spin=lambda: ex.spin_once(timeout_sec=0.01))
        spin(0.3)
    finally:
        ex.shutdown()
        node.destroy_node()
    assert spawn.stop(rec) == 0, spawn.log(rec)
    assert "recorded_messages=450" in spawn.log(rec), spawn.log(rec)

    got: dict[str, list] = {"/state": [], "/joint_states": []}
    for m in read_messages(bag):
        got[m.topic].append((m.cdr, m.publish_time_ns, m.log_time_ns, m.msgtype))
    for topic, msgtype, cls in (("/state", "torsion_msgs/msg/State", State),
                                ("/joint_states", "sensor_msgs/msg/JointState", JointState)):
        assert len(got[topic]) == len(sent[topic]) == len(raw[topic])
        for (msg, _stamp, t_pub), seen, (gcdr, gpub, glog, gtype) in zip(sent[topic], raw[topic], got[topic]):
            assert gcdr == seen                          # the bytes DDS delivered, untouched
            assert deserialize_message(gcdr, cls) == msg  # ... which are the published message
            assert t_pub <= gpub <= glog                 # publish time = DDS source timestamp (rosbag2)
            assert t_pub <= glog <= t_end                # log time = receive time
            assert gtype == msgtype
    with AnyReader([bag]) as r:
        assert {c.topic: c.msgtype for c in r.connections} == {"/state": "torsion_msgs/msg/State",
                                                              "/joint_states": "sensor_msgs/msg/JointState"}
        assert sum(1 for _ in r.messages()) == 450
        assert [bytes(b) for c, _, b in r.messages() if c.topic == "/state"] == raw["/state"]
    a = field_arrays(bag, "state", ["sample_index", "position[1]"])
    np.testing.assert_array_equal(a["sample_index"], np.arange(400))
    np.testing.assert_allclose(a["position[1]"], -0.2 * np.arange(400))


def test_lockstep_plant_run_loses_nothing(spawn, ros_context, tmp_path):
    """Every State the plant published and every Command answering it is in the bag, in order.

    DDS cannot deliver what was published before both ends of a reader/writer pair matched, so the run
    starts (the controller in this process answers State 0) only once the recorder has matched both
    publishers on its side, this process's command writer counts the recorder, and the recorder has
    received a State (so the plant's writer has matched it). A State 0 published before that may be
    missing; the plant republishes a State it waits on after command_timeout_s ("paused at sample").
    (/clock is not recorded here: the plant publishes it keep-last 10.)"""
    import re

    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from torsion.bag import field_arrays, info
    from torsion_msgs.msg import Command, State
    from torsion_ros import CONTROL_QOS

    bag = tmp_path / "lockstep"
    n = 4000
    rec = spawn("torsion_control", "recorder",
                ros_args=ros_params(bag=str(bag), topics="state:torsion_msgs/msg/State,command:torsion_msgs/msg/Command",
                              discovery_period_s=0.05, stats_period_s=0.05, **NICE))
    _wait_log(spawn, rec, "recording /state")
    plant = spawn("torsion_plant", "plant", ros_args=ros_params(duration_s=n * 1e-3))
    node = rclpy.create_node("bag_test_controller", context=ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    pub = node.create_publisher(Command, "command", CONTROL_QOS)
    cmd = Command(mode=0)
    sent: list[int] = []
    latest: list = []
    gate = {"open": False}

    def answer(s):
        cmd.header.stamp = s.header.stamp
        cmd.state_index = s.sample_index
        cmd.value = -0.5 * s.position[0] - 0.01 * s.velocity[0] + 0.01
        pub.publish(cmd)
        sent.append(s.sample_index)

    def on_state(s):
        if gate["open"]:
            answer(s)
        else:
            latest[:] = [s]

    node.create_subscription(State, "state", on_state, CONTROL_QOS)
    try:
        log = lambda: spawn.log(rec)  # noqa: E731
        got_any = lambda: any(int(x) > 0 for x in re.findall(r"recorded (\d+) messages", log()))  # noqa: E731
        matched = lambda: (all(f"matched /{t}: 1 publisher(s)" in log() for t in ("state", "command"))  # noqa: E731
                           and pub.get_subscription_count() >= 2 and latest)
        assert wait_for(matched, 30, spin=lambda: ex.spin_once(timeout_sec=0.01)), log()
        # the plant publishes State 0 once more after command_timeout_s (2 s): by then the recorder has it
        received = bool(wait_for(got_any, 10, spin=lambda: ex.spin_once(timeout_sec=0.01)))
        gate["open"] = True
        answer(latest[0])
        first_answered = latest[0].sample_index
        assert wait_for(lambda: plant.poll() is not None, 120, spin=lambda: ex.spin_once(timeout_sec=0.01))
    finally:
        ex.shutdown()
        node.destroy_node()
    assert plant.returncode == 0, spawn.log(plant)
    time.sleep(0.5)
    assert spawn.stop(rec) == 0, spawn.log(rec)
    assert f"duration reached: {n} samples" in spawn.log(plant)
    repeats = spawn.log(plant).count("paused at sample")
    res = info(bag)
    counts = {t["name"]: t["count"] for t in res["topics"]}
    assert counts["/command"] == len(sent), (counts, len(sent))
    st = field_arrays(bag, "/state", ["sample_index", "header.stamp"])
    k = st["sample_index"]
    assert np.all(np.diff(k) >= 0)
    # every sample, none missing; only if the recorder had received nothing before the run started
    # (the plant's writer had not matched it yet) may the States before the first answer be absent
    k0 = 0 if received else min(int(k[0]), first_answered + 1)
    np.testing.assert_array_equal(np.unique(k), np.arange(k0, n))
    assert n - k0 <= counts["/state"] <= n - k0 + repeats, (counts, repeats, spawn.log(rec))
    np.testing.assert_array_equal(st["header.stamp"], k * 1_000_000)  # stamp k*T, in the message
    assert np.all(st["publish_time_ns"] <= st["log_time_ns"])  # publish time: DDS source timestamp (rosbag2)
    # the file front to back (a sequential reader: rosbag2's, Foxglove's) is in log-time order across
    # the two topics: the recorder drains one subscription after the other and puts them in order
    logs = [log for _, log, _ in file_order(bag)]
    assert len(logs) == counts["/state"] + counts["/command"]
    assert all(b >= a for a, b in zip(logs, logs[1:])), max(a - b for a, b in zip(logs, logs[1:]))
    assert "out_of_order=0" in spawn.log(rec), spawn.log(rec)
    cm = field_arrays(bag, "/command", ["state_index"])
    np.testing.assert_array_equal(cm["state_index"], np.array(sent))
    np.testing.assert_array_equal(np.unique(cm["state_index"]), np.arange(n))
    assert np.all(np.diff(st["log_time_ns"]) >= 0)


def test_kill_9_mid_run_then_repair(spawn, tmp_path):
    """kill -9 mid-run, then ``torsion bag repair``: everything the recorder had written but its open chunk
    is kept (the recorder logs its count every 0.1 s; the last count before the kill bounds the loss)."""
    import re

    from torsion.bag import BagTruncatedError, field_arrays, info

    bag = tmp_path / "killed"
    chunk = 32768
    rec = spawn("torsion_control", "recorder",
                ros_args=ros_params(bag=str(bag), topics="state:torsion_msgs/msg/State", chunk_interval_s=0.2,
                              chunk_size=chunk, stats_period_s=0.1))
    _wait_log(spawn, rec, "recording /state")
    plant = spawn("torsion_plant", "plant", ros_args=ros_params(mode="realtime", joint_states_every=0))
    _wait_log(spawn, rec, "matched /state: 1 publisher(s)")
    assert wait_for(lambda: max(map(int, re.findall(r"recorded (\d+) messages", spawn.log(rec))), default=0) > 1000,
                    30), spawn.log(rec)
    os.killpg(rec.pid, signal.SIGKILL)
    rec.wait(10)
    spawn.stop(plant)
    written_before_kill = max(map(int, re.findall(r"recorded (\d+) messages", spawn.log(rec))))
    assert not (bag / "metadata.yaml").exists()
    with pytest.raises(BagTruncatedError):
        info(bag / "killed_0.mcap")
    out = subprocess.run([str(Path(sys.executable).parent / "torsion"), "bag", "repair", str(bag)],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    k = field_arrays(bag, "/state", ["sample_index"])["sample_index"]
    np.testing.assert_array_equal(np.diff(k), 1)  # contiguous: nothing lost inside the kept chunks
    per_chunk = chunk // 150 + 1  # a State record is > 150 bytes, so a chunk holds fewer
    assert k.size >= written_before_kill - per_chunk, (k.size, written_before_kill)
    assert info(bag)["message_count"] == k.size


def test_disk_full_while_recording(spawn, tmp_path):
    from torsion.bag import field_arrays, info

    mnt = Path(f"/tmp/torsion-rec-tmpfs-{uuid.uuid4().hex[:8]}")
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(mnt)], capture_output=True, text=True)
    if r.returncode != 0:
        mnt.rmdir()
        pytest.skip(f"cannot mount a tmpfs ({r.stderr.strip()}); core tests cover the file-size-limit case")
    try:
        bag = mnt / "full"
        rec = spawn("torsion_control", "recorder",
                    ros_args=ros_params(bag=str(bag), topics="state:torsion_msgs/msg/State", chunk_size=32768))
        _wait_log(spawn, rec, "recording /state")
        plant = spawn("torsion_plant", "plant", ros_args=ros_params(mode="realtime", joint_states_every=0))
        assert wait_for(lambda: rec.poll() is not None, 60), "recorder did not stop on a full disk"
        spawn.stop(plant)
        log = spawn.log(rec)
        assert rec.returncode == 3, log
        assert "disk full; the bag is closed and keeps" in log, log
        res = info(bag)
        assert res["message_count"] > 1000
        k = field_arrays(bag, "/state", ["sample_index"])["sample_index"]
        np.testing.assert_array_equal(np.diff(k), 1)
        assert f"keeps {res['message_count']} of" in log
    finally:
        subprocess.run(["umount", str(mnt)], check=False)
        mnt.rmdir()
