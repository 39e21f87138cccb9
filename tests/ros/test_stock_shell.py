"""docs/ros-setup.md: a stock ROS 2 shell (no project profile, ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST,
the same ROS_DOMAIN_ID) sees a bench node started with the bench's profile, and reads its latched
topic (the last value at once)."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

from torsion.bench._proc import stop_group
from torsion_testing import executable, wait_for

pytestmark = pytest.mark.ros

PROBE = """
import sys, time, rclpy
from torsion_msgs.msg import ControllerStatus
from torsion_ros import LATCHED_QOS
rclpy.init()
n = rclpy.create_node("stock_shell")
got = []
n.create_subscription(ControllerStatus, "/controller_status", got.append, LATCHED_QOS)
end = time.monotonic() + 60
while time.monotonic() < end and not ("p_controller" in n.get_node_names() and got):
    rclpy.spin_once(n, timeout_sec=0.1)
print("nodes", sorted(n.get_node_names()), "status", [m.law for m in got], flush=True)
"""


def test_a_stock_shell_with_the_localhost_range_sees_the_bench(tmp_path):
    from ament_index_python.packages import get_package_share_directory
    cfg = os.path.join(get_package_share_directory("torsion_control"), "config", "p.yaml")
    log = tmp_path / "ctl.log"
    ctl = subprocess.Popen([str(executable("torsion_control", "p_controller")), "--ros-args", "--params-file", cfg],
                           stdout=open(log, "w"), stderr=subprocess.STDOUT, start_new_session=True)
    try:
        assert wait_for(lambda: "p law" in log.read_text() or ctl.poll() is not None, 60, interval=0.2), log.read_text()
        stock = {k: v for k, v in os.environ.items()
                 if k not in ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")}
        stock["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        r = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, timeout=120, env=stock)
        assert "'p_controller'" in r.stdout and "status ['p']" in r.stdout, r.stdout + r.stderr
    finally:
        assert stop_group(ctl, 10.0) == 0, log.read_text()
