"""Topic names and QoS profiles of the bench, and rosbag2 QoS -> rclpy QoS.

Topics (relative names, so a namespace or remapping moves a whole bench):
  state         torsion_msgs/State           plant or rig driver -> controllers, analyzer
  joint_states  sensor_msgs/JointState       plant or rig driver -> ecosystem tools
  command       torsion_msgs/Command         controller or analyzer -> plant or rig driver
  reference     torsion_msgs/Reference       analyzer or script -> controller
  /clock        rosgraph_msgs/Clock          plant (simulated time)
"""
from __future__ import annotations

from typing import Any

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

STATE_TOPIC = "state"
JOINT_STATES_TOPIC = "joint_states"
COMMAND_TOPIC = "command"
REFERENCE_TOPIC = "reference"

#: Lockstep traffic must not drop a sample: reliable, keep-last with room for a
#: recorder (not in the loop) that falls behind for a moment to get resends.
CONTROL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                         reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
#: Status/progress/results: reliable, a late joiner gets the last one.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: /clock: reliable with room, so a recorder that falls behind briefly gets every tick resent.
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE)
#: Per-sample signals a recorder must get whole (excitation, the analyzer's command/reference):
#: a deep writer history, so a reader that falls behind for a while is still served by resends.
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
