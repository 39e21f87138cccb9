"""Intra-process delivery in the container (torsion_ros.intra): what a run's nodes hand each other in
memory is what DDS would have carried, byte for byte; readers outside the process still get every
message over DDS; the copies handed over are the publisher's message as it was when published."""
from __future__ import annotations

import pytest

from torsion_testing import cdr_by_topic, params_file, wait_for

pytestmark = pytest.mark.ros

#: every per-sample topic of a closed-loop sweep, plus the controller's status and the sweep's points
SWEEP_TOPICS = ("state:torsion_msgs/msg/State,command:torsion_msgs/msg/Command,"
                "reference:torsion_msgs/msg/Reference,excitation:torsion_msgs/msg/Excitation,"
                "controller_status:torsion_msgs/msg/ControllerStatus,"
                "frequency_point:torsion_msgs/msg/FrequencyPoint")


def _figures(log: str) -> dict[str, float]:
    import re
    return {k: float(v) for k, v in re.findall(r"(container_\w+)=([-0-9.]+)", log)}


def test_a_sweep_records_the_same_bytes_with_and_without_intra_process(spawn, tmp_path):
    """A closed-loop sweep (recorder, analyzer, PD law, lockstep plant in one container) recorded with
    use_intra_process_comms true and false: every topic holds the same messages, byte for byte, in
    the same order; with it, the nodes' messages on volatile topics went in memory and none through
    DDS (no reader outside the process), without it none in memory."""
    def sweep(intra: bool) -> tuple[dict[str, list[bytes]], dict[str, float]]:
        bag = tmp_path / f"bag_{intra}"
        pf = params_file(tmp_path / f"run_{intra}.yaml", {
            "recorder": {"bag": str(bag), "topics": SWEEP_TOPICS},
            "analyzer": {"injection": "reference", "input": "torque", "control_period_s": 0.001,
                         "frequencies_rad_s": "20.0,60.0", "amplitude": 0.01, "settle_s": 0.2, "refine": False,
                         "wait_subscribers": 1, "linger_s": 0.0},
            "p_controller": {"law": "p", "params": "lofaro2008", "kp": 0.3, "kd": 0.05, "reference_lockstep": True},
            "plant": {"params": "lofaro2008", "input": "torque", "mode": "lockstep", "control_period_s": 0.001,
                      "wait_for_subscribers": 3, "joint_states_every": 0}})
        # the analyzer built last: its start-up kick (a zero Reference 0 when no State came within 1 s
        # wall of its construction) cannot fire when the plant, built and waiting, starts at once
        c = spawn("torsion_ros", "container", "recorder", "p_controller", "plant", "analyzer", "--until", "analyzer",
                  "--stats", ros_args=["--params-file", str(pf), "-p", f"use_intra_process_comms:={str(intra).lower()}"])
        assert c.wait(300) == 0, spawn.log(c)[-3000:]
        log = spawn.log(c)
        assert "Traceback" not in log and "[ERROR]" not in log, log[-3000:]
        return cdr_by_topic(bag), _figures(log)

    (on, f_on), (off, f_off) = sweep(True), sweep(False)
    # (latched topics, transient local: the status, progress and result, keep going through DDS)
    assert f_on["container_intra_messages"] > 0 and f_on["container_dds_volatile_messages"] == 0, f_on
    assert f_off.get("container_intra_messages", 0) == 0, f_off
    assert sorted(on) == sorted(off) == sorted("/" + t.split(":")[0] for t in SWEEP_TOPICS.split(","))
    # a run goes on after the sweep until the container notices the analyzer is done (its slow path,
    # every 20 ms of wall time: a few hundred samples at 10-20k steps/s, more under load, so the tails
    # differ in length by wall time, not by what was delivered): compared as far as both runs went;
    # the points measured are all there in both
    lengths = {t: (len(on[t]), len(off[t])) for t in on}
    assert lengths["/frequency_point"] == (2, 2), lengths
    for topic in on:
        n = min(lengths[topic])
        assert n > 0, lengths
        assert on[topic][:n] == off[topic][:n], topic


def test_a_reader_in_another_process_gets_every_message(spawn, ros_context, tmp_path):
    """A composed lockstep run (controller + plant) with a State reader in this process: the plant
    writes to DDS for it (it waits for 2 matched readers: the controller's and this one), the
    controller keeps getting State in memory and drops the DDS copy of it (else it would answer a
    State twice: a stale command). The outside reader gets every State once, in order."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    from torsion_msgs.msg import State
    n = 3000
    node = __import__("rclpy").create_node("outside_reader", context=ros_context)
    got: list[int] = []
    node.create_subscription(State, "/state", lambda m: got.append(m.sample_index),
                             QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=n, reliability=ReliabilityPolicy.RELIABLE))
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    pf = params_file(tmp_path / "run.yaml", {
        "plant": {"duration_s": n * 1e-3, "control_period_s": 1e-3, "wait_for_subscribers": 2, "joint_states_every": 0},
        "trivial_controller": {"kp": 1.0, "kd": 0.01}})
    c = spawn("torsion_ros", "container", "trivial_controller", "plant", "--stats", ros_args=["--params-file", str(pf)])
    try:
        assert wait_for(lambda: len(got) >= n or c.poll() is not None, 120, spin=lambda: ex.spin_once(0.05))
        wait_for(lambda: len(got) >= n, 10, spin=lambda: ex.spin_once(0.05))
    finally:
        ex.remove_node(node)
        node.destroy_node()
    assert c.wait(60) == 0, spawn.log(c)
    log = spawn.log(c)
    assert got == list(range(n)), (len(got), got[:5], got[-5:])
    assert "stale 0" in log and "rejected 0" in log, log[-2000:]
    figs = _figures(log)
    # State went to DDS for the outside reader; Command (no reader outside) only in memory
    assert figs["container_dds_volatile_messages"] == n and figs["container_intra_messages"] == 2 * n, figs


def test_a_message_handed_over_is_a_copy_the_publisher_cannot_change():
    """The publisher reuses and changes its message object after publishing (as the plant does): what
    the local subscription got is the message as published, and serializes as it did."""
    from rclpy.serialization import serialize_message

    from torsion_msgs.msg import State
    from torsion_ros.intra import copier
    msg = State(position=[0.1, 0.2], velocity=[0.3, 0.4], acceleration=[0.0, 0.5], units="SI", dt_s=1e-3)
    msg.header.stamp.sec, msg.sample_index = 7, 41
    before = serialize_message(msg)
    handed = copier(State)(msg)
    msg.header.stamp.sec, msg.sample_index = 8, 42
    msg.position[0] = 9.0
    msg.velocity = [1.0, 1.0]
    assert handed.header.stamp.sec == 7 and handed.sample_index == 41 and list(handed.position) == [0.1, 0.2]
    assert serialize_message(handed) == before

