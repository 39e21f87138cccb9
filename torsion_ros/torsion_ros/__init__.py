"""ROS 2 wiring shared by every node of the torsion bench (no physics or control math here).

- ``torsion_ros.qos``: topic names, QoS profiles, rosbag2 QoS -> rclpy QoS
- ``torsion_ros.params``: ``ParamSchema`` (declared parameters, one-line errors)
- ``torsion_ros.msgs``: message lookup, stamps, joint names, State <-> Measurement
- ``torsion_ros.loop``: the hot loop (``HotLoop``, ``Hot``, ``Every``, ``spin_hot``)
- ``torsion_ros.runner``: ``run`` (the standard main), ``run_nodes``, ``stop_requested``
"""
from torsion_ros.loop import Every, Hot, HotLoop, spin_hot
from torsion_ros.msgs import fill_state, finite, joint_names, measurement, message_class, set_stamp, stamp_ns, time_msg
from torsion_ros.params import ParamSchema
from torsion_ros.qos import (
    CLOCK_QOS,
    COMMAND_TOPIC,
    CONTROL_QOS,
    JOINT_STATES_TOPIC,
    LATCHED_QOS,
    RECORDED_QOS,
    REFERENCE_TOPIC,
    STATE_TOPIC,
    rclpy_qos,
    wait_acked,
)
from torsion_ros.runner import run, run_nodes, stop_requested

__all__ = ["CLOCK_QOS", "COMMAND_TOPIC", "CONTROL_QOS", "Every", "Hot", "HotLoop", "JOINT_STATES_TOPIC",
           "LATCHED_QOS", "ParamSchema", "RECORDED_QOS", "REFERENCE_TOPIC", "STATE_TOPIC", "fill_state", "finite",
           "joint_names", "measurement", "message_class", "rclpy_qos", "run", "run_nodes", "set_stamp", "spin_hot",
           "stamp_ns", "stop_requested", "time_msg", "wait_acked"]
