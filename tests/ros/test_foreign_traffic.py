"""Foreign traffic: a running composed lockstep run (plant + trivial controller) keeps its own run intact
while another publisher on the same domain floods ``command`` with commands for another sample
sequence (future indices) and stale ones: the plant counts them, says once per kind what it saw and
who publishes on /command (the graph's node names and GIDs), then at most one summary line every 5 s;
never a traceback, never a line per message; the run reaches its duration and exits 0."""
from __future__ import annotations

import re
import time

import pytest

pytestmark = pytest.mark.ros


def test_a_flood_of_foreign_commands_is_counted_and_said_once(spawn, ros_context, tmp_path):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from torsion_msgs.msg import Command, State
    from torsion_ros.qos import CONTROL_QOS
    n = 20000
    # the foreign run also reads State, and the plant waits for 2 State readers (its controller and
    # this one): it starts once this participant is discovered, so the foreign writer is matched
    # before the run ends (a composed lockstep run with intra-process delivery is over in a second)
    node = rclpy.create_node("foreign_run", context=ros_context)
    pub = node.create_publisher(Command, "command", CONTROL_QOS)
    node.create_subscription(State, "state", lambda _m: None, CONTROL_QOS)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    c = spawn("torsion_ros", "container", "trivial_controller", "plant",
              ros_args=["-p", f"duration_s:={n * 1e-3}", "-p", "control_period_s:=0.001", "-p", "kp:=1.0",
                        "-p", "wait_for_subscribers:=2"])
    sent, t_end = 0, time.monotonic() + 120
    while c.poll() is None and time.monotonic() < t_end:
        for _ in range(20):
            m = Command(mode=Command.MODE_TORQUE, value=1.0)
            m.state_index = 10**9 + sent if sent % 2 else 0     # another run's samples; a stale one
            pub.publish(m)
            sent += 1
        ex.spin_once(timeout_sec=0.005)
    assert c.wait(60) == 0, spawn.log(c)[-3000:]
    node.destroy_node()
    log = spawn.log(c)
    assert sent > 1000
    assert "Traceback" not in log and "[FATAL]" not in log, log[-3000:]
    assert f"duration reached: {n} samples" in log, log[-3000:]                  # its own run, intact
    errors = [ln for ln in log.splitlines() if "[ERROR]" in ln]
    firsts = [ln for ln in errors if "publishers of command" in ln]
    assert 1 <= len(firsts) <= 2 and all("foreign_run" in ln for ln in firsts), firsts or errors[:5]
    assert len(errors) <= 2 + 30, f"{len(errors)} ERROR lines for {sent} foreign commands"
    rejected = re.findall(r"rejected (\d+), saturated \d+, stale (\d+)", log)
    assert rejected and int(rejected[-1][0]) + int(rejected[-1][1]) > 0, log[-2000:]
