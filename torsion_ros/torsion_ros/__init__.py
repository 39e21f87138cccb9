"""ROS 2 wiring shared by every node of the torsion bench (no physics or control math here).

- ``torsion_ros.qos``: topic names, QoS profiles, rosbag2 QoS -> rclpy QoS
- ``torsion_ros.params``: ``ParamSchema`` (declared parameters, one-line errors)
- ``torsion_ros.msgs``: message lookup, stamps, joint names, State <-> Measurement
- ``torsion_ros.loop``: the hot loop (``HotLoop``, ``Hot``, ``Every``, ``TickThread``, ``spin_hot``)
- ``torsion_ros.intra``: intra-process delivery (``IntraProcess``); ``torsion_ros.cdr``: ``serialize``
- ``torsion_ros.runner``: ``run`` (the standard main), ``run_nodes``
- ``torsion_ros.stop``: SIGINT/SIGTERM from an executable's first instant, ``stop_requested``
- ``torsion_ros.outputs``: ``PlantOutputs`` (a simulated plant's State, /clock and JointState)
- ``torsion_ros.graph``: ``state_source_clash``, ``wait_state_source_clash``, ``ClashWatch`` (another plant or driver on the domain, before and after the start)

The names below are loaded when first used (``from torsion_ros import CONTROL_QOS`` imports
``torsion_ros.qos``), so ``torsion_ros.stop`` can be imported before rclpy, numpy and the core.
"""
from __future__ import annotations

import importlib
from typing import Any

_WHERE = {
    "Every": "loop", "every_period": "loop", "Hot": "loop", "HotLoop": "loop", "TickThread": "loop", "spin_hot": "loop",
    "fill_state": "msgs", "finite": "msgs", "joint_names": "msgs", "measurement": "msgs", "message_class": "msgs",
    "set_stamp": "msgs", "stamp_ns": "msgs", "time_msg": "msgs", "fill_excitation": "msgs", "fill_reference": "msgs", "fill_command": "msgs", "progress_msg": "msgs",
    "point_msg": "msgs", "response_msg": "msgs", "log_lines": "msgs",
    "ParamSchema": "params", "PlantOutputs": "outputs",
    "state_source_clash": "graph",
    "wait_state_source_clash": "graph",
    "ClashWatch": "graph", "StartHold": "graph", "StartGate": "graph",
    "CLOCK_QOS": "qos", "COMMAND_TOPIC": "qos", "CONTROL_QOS": "qos", "JOINT_STATES_TOPIC": "qos",
    "LATCHED_QOS": "qos", "RECORDED_QOS": "qos", "REFERENCE_TOPIC": "qos", "STATE_TOPIC": "qos", "rclpy_qos": "qos",
    "wait_acked": "qos", "wait_for_subscribers": "qos",
    "run": "runner", "run_nodes": "runner",
    "stop_requested": "stop",
}
__all__ = sorted(_WHERE)


def __getattr__(name: str) -> Any:
    if name not in _WHERE:
        raise AttributeError(f"module 'torsion_ros' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"torsion_ros.{_WHERE[name]}"), name)
    globals()[name] = value
    return value
