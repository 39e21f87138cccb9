"""Topic names and QoS profiles of the bench, and rosbag2 QoS -> rclpy QoS.

Topics (relative names, so a namespace or remapping moves a whole bench):
  state         torsion_msgs/State           plant or rig driver -> controllers, analyzer
  joint_states  sensor_msgs/JointState       plant or rig driver -> ecosystem tools
  command       torsion_msgs/Command         controller or analyzer -> plant or rig driver
  reference     torsion_msgs/Reference       analyzer or script -> controller
  /clock        rosgraph_msgs/Clock          plant (simulated time)
"""
from __future__ import annotations

import time
from collections.abc import Iterable
from typing import Any

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

STATE_TOPIC = "state"
JOINT_STATES_TOPIC = "joint_states"
COMMAND_TOPIC = "command"
REFERENCE_TOPIC = "reference"

#: Lockstep traffic must not drop a sample: reliable, keep-last (the readers' profile, and the
#: writers' of signals nobody records).
CONTROL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                         reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
#: Status/progress/results: reliable, a late joiner gets the last one.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: /clock: reliable with room, so a recorder that falls behind briefly gets every tick resent.
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE)
#: Writers of the per-sample signals a recorder must get whole (state, command, reference,
#: excitation): a deep writer history (20 s at 1 kHz), so a recorder that falls behind for a while
#: (a lockstep run is not paced by it; at load 9 one lagged 1.4 s) is still served by resends.
RECORDED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20000, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)


def rclpy_qos(profile: Any, *, depth: int | None = None, keep_all: bool = False) -> QoSProfile:
    """An rclpy profile from a bag's QoS: a rosbags ``Qos`` (what metadata.yaml holds) or a
    ``torsion.bag.SubscriptionQos`` (rosbag2's adaptation to the offered profiles: ``reliable``,
    ``transient_local``, ``depth``). ``depth`` overrides the history depth; ``keep_all`` makes the
    history keep-all (a player publishing as fast as possible gets back-pressure from its readers)."""
    if hasattr(profile, "reliable"):
        reliable, transient, d = bool(profile.reliable), bool(profile.transient_local), int(profile.depth)
    else:
        reliable = profile.reliability.name != "BEST_EFFORT"
        transient = profile.durability.name == "TRANSIENT_LOCAL"
        d = int(profile.depth)
    return QoSProfile(history=HistoryPolicy.KEEP_ALL if keep_all else HistoryPolicy.KEEP_LAST,
                      depth=int(depth if depth is not None else d) or 1,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if transient else DurabilityPolicy.VOLATILE)


def wait_acked(publishers: Iterable[Any], timeout_s: float, logger: Any = None) -> list[str]:
    """Before a node goes: wait (``timeout_s`` in all) until every reliable subscriber of each
    publisher has acknowledged everything sent, so a recorder that lags gets the tail of the run
    (what a writer still holds dies with its process). Returns the topics not acknowledged in time
    (and warns of them on ``logger`` when given)."""
    from rclpy.duration import Duration
    end = time.monotonic() + timeout_s
    late = []
    for pub in publishers:
        if pub is None:
            continue
        try:
            if not pub.wait_for_all_acked(Duration(seconds=max(0.0, end - time.monotonic()))):
                late.append(pub.topic_name)
        except Exception:  # noqa: BLE001 - the context is already shut down: nothing left to wait for
            pass
    if late and logger is not None:
        logger.warning(f"not acknowledged by every subscriber within {timeout_s:g} s: {late}")
    return late


def wait_for_subscribers(publishers: Iterable[Any], n: int, timeout_s: float = 20.0) -> None:
    """Block until every publisher has ``n`` subscribers (graph updates need no spinning); ValueError
    after ``timeout_s``; returns early on a stop request."""
    from torsion_ros.stop import stop_requested
    pubs = list(publishers)
    end = time.monotonic() + timeout_s
    while n > 0 and not stop_requested() and any(pb.get_subscription_count() < n for pb in pubs):
        if time.monotonic() > end:
            raise ValueError(f"wait_subscribers: fewer than {n} subscriber(s) on "
                             f"{[pb.topic_name for pb in pubs]} after {timeout_s:g} s")
        time.sleep(0.05)
