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
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:   # what the lazy names are, for mypy (at run time __getattr__ imports each when first used)
    from torsion_ros.figures import write_figures as write_figures
    from torsion_ros.graph import ClashWatch as ClashWatch
    from torsion_ros.graph import StartGate as StartGate
    from torsion_ros.graph import StartHold as StartHold
    from torsion_ros.graph import state_source_clash as state_source_clash
    from torsion_ros.graph import wait_state_source_clash as wait_state_source_clash
    from torsion_ros.loop import Every as Every
    from torsion_ros.loop import Hot as Hot
    from torsion_ros.loop import HotLoop as HotLoop
    from torsion_ros.loop import TickThread as TickThread
    from torsion_ros.loop import every_period as every_period
    from torsion_ros.loop import spin_hot as spin_hot
    from torsion_ros.msgs import fill_command as fill_command
    from torsion_ros.msgs import fill_excitation as fill_excitation
    from torsion_ros.msgs import fill_reference as fill_reference
    from torsion_ros.msgs import fill_state as fill_state
    from torsion_ros.msgs import finite as finite
    from torsion_ros.msgs import joint_names as joint_names
    from torsion_ros.msgs import log_lines as log_lines
    from torsion_ros.msgs import measurement as measurement
    from torsion_ros.msgs import message_class as message_class
    from torsion_ros.msgs import point_msg as point_msg
    from torsion_ros.msgs import progress_msg as progress_msg
    from torsion_ros.msgs import response_msg as response_msg
    from torsion_ros.msgs import set_stamp as set_stamp
    from torsion_ros.msgs import stamp_ns as stamp_ns
    from torsion_ros.msgs import time_msg as time_msg
    from torsion_ros.outputs import PlantOutputs as PlantOutputs
    from torsion_ros.params import ParamSchema as ParamSchema
    from torsion_ros.qos import CLOCK_QOS as CLOCK_QOS
    from torsion_ros.qos import COMMAND_TOPIC as COMMAND_TOPIC
    from torsion_ros.qos import CONTROL_QOS as CONTROL_QOS
    from torsion_ros.qos import JOINT_STATES_TOPIC as JOINT_STATES_TOPIC
    from torsion_ros.qos import LATCHED_QOS as LATCHED_QOS
    from torsion_ros.qos import RECORDED_QOS as RECORDED_QOS
    from torsion_ros.qos import REFERENCE_TOPIC as REFERENCE_TOPIC
    from torsion_ros.qos import STATE_TOPIC as STATE_TOPIC
    from torsion_ros.qos import rclpy_qos as rclpy_qos
    from torsion_ros.qos import wait_acked as wait_acked
    from torsion_ros.qos import wait_for_subscribers as wait_for_subscribers
    from torsion_ros.runner import run as run
    from torsion_ros.runner import run_nodes as run_nodes
    from torsion_ros.stop import stop_requested as stop_requested

_WHERE = {
    "Every": "loop", "every_period": "loop", "Hot": "loop", "HotLoop": "loop", "TickThread": "loop", "spin_hot": "loop",
    "fill_state": "msgs", "finite": "msgs", "joint_names": "msgs", "measurement": "msgs", "message_class": "msgs",
    "set_stamp": "msgs", "stamp_ns": "msgs", "time_msg": "msgs", "fill_excitation": "msgs", "fill_reference": "msgs", "fill_command": "msgs", "progress_msg": "msgs",
    "point_msg": "msgs", "response_msg": "msgs", "log_lines": "msgs",
    "ParamSchema": "params", "PlantOutputs": "outputs", "write_figures": "figures",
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
