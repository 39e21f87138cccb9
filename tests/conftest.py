"""Session isolation for every suite.

- A ROS_DOMAIN_ID unique on this machine for this pytest session, claimed with
  an flock'ed file under /tmp so that concurrent sessions never share one, and
  set before anything imports rclpy (subprocess nodes inherit it).
- Discovery limited to localhost, and every DDS socket bound to 127.0.0.1
  (scripts/fastdds_localhost.xml with Fast DDS).
- ``ros_context``: an rclpy Context per test, shut down afterwards.
- Helpers (``executable``, ``wait_for``, ``Spawner``, ``ROOT``) live in
  ``tests/torsion_testing.py``; import them from there.
- ``spawn``: start an installed executable (``<prefix>/lib/<pkg>/<exe>``, what
  ``ros2 run`` runs) in its own process group; every one is killed at teardown.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from torsion.bench._proc import claim_domain  # noqa: E402
from torsion_testing import ROOT, Spawner, executable, wait_for  # noqa: E402,F401  (re-exported)

_DOMAIN = claim_domain(1, 100, honour_env=False, seed=os.getpid())
os.environ.pop("ROS_LOCALHOST_ONLY", None)
os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
if os.environ["RMW_IMPLEMENTATION"] == "rmw_fastrtps_cpp":
    # localhost, sockets included: the bench's loopback profile, which rmw leaves alone under
    # SYSTEM_DEFAULT (its own LOCALHOST still binds every interface; scripts/_activate.sh, the same choice)
    os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(ROOT / "scripts" / "fastdds_localhost.xml")
    os.environ.pop("FASTDDS_DEFAULT_PROFILES_FILE", None)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SYSTEM_DEFAULT"
else:
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("MPLBACKEND", "Agg")


def pytest_report_header(config):
    return (f"torsion bench: ROS_DOMAIN_ID={_DOMAIN}, discovery LOCALHOST"
            f" ({os.environ.get('FASTRTPS_DEFAULT_PROFILES_FILE') or 'rmw setting'})")


@pytest.fixture(scope="session")
def ros_domain_id() -> int:
    return _DOMAIN


@pytest.fixture
def ros_context():
    rclpy = pytest.importorskip("rclpy")
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


@pytest.fixture
def spawn(tmp_path):
    s = Spawner(tmp_path)
    yield s
    s.close()
