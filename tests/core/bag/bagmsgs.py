"""Messages for the bag tests (core and ROS), serialized with rosbags from the installed definitions."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from torsion.bag import MessageTypes

T0_NS = 1_700_000_000_000_000_000


def make_types() -> MessageTypes:
    mt = MessageTypes()
    for t in ("torsion_msgs/msg/State", "torsion_msgs/msg/Command", "sensor_msgs/msg/JointState",
              "rosgraph_msgs/msg/Clock"):
        mt.ensure(t)
    return mt


@pytest.fixture(scope="session")
def types() -> MessageTypes:
    """Session fixture (import it into a test module: ``from bagmsgs import types``)."""
    return make_types()


def state_cdr(types: MessageTypes, k: int, dt_s: float = 1e-3) -> bytes:
    T = types.typestore.types
    t_ns = int(round(k * dt_s * 1e9))
    hdr = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=t_ns // 10**9, nanosec=t_ns % 10**9),
                                   frame_id="")
    msg = T["torsion_msgs/msg/State"](header=hdr, sample_index=k, dt_s=dt_s, units="oz-in",
                                      position=np.array([math.sin(k * 0.01), 0.5 * k]), velocity=np.zeros(2),
                                      acceleration=np.zeros(2), torque=0.1 * k, motor_current=math.nan,
                                      motor_voltage=math.nan, current_measured=False, rejected_commands=0,
                                      saturated_commands=0)
    return bytes(types.typestore.serialize_cdr(msg, "torsion_msgs/msg/State"))


def command_cdr(types: MessageTypes, k: int, value: float) -> bytes:
    T = types.typestore.types
    hdr = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=k), frame_id="")
    msg = T["torsion_msgs/msg/Command"](header=hdr, state_index=k, mode=0, value=value)
    return bytes(types.typestore.serialize_cdr(msg, "torsion_msgs/msg/Command"))


def clock_cdr(types: MessageTypes, t_ns: int) -> bytes:
    T = types.typestore.types
    msg = T["rosgraph_msgs/msg/Clock"](clock=T["builtin_interfaces/msg/Time"](sec=t_ns // 10**9, nanosec=t_ns % 10**9))
    return bytes(types.typestore.serialize_cdr(msg, "rosgraph_msgs/msg/Clock"))


def file_order(bag) -> list[tuple[int, int, int]]:
    """(channel id, log time, publish time) of every message of a bag folder, in the order they stand in
    its files: read front to back, record by record, as a sequential reader (rosbag2's, Foxglove's) does."""
    from mcap.records import Message
    from mcap.stream_reader import StreamReader

    out = []
    for f in sorted(Path(bag).glob("*.mcap"), key=lambda p: int(p.stem.rsplit("_", 1)[-1])):
        with open(f, "rb") as fh:
            out += [(r.channel_id, r.log_time, r.publish_time) for r in StreamReader(fh).records
                    if isinstance(r, Message)]
    return out


# -- helpers for the ROS and JS bag tests: the shared ones (tests/torsion_testing.py) ----------
import sys  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # tests/ (also for subprocesses importing this)
from torsion_testing import executable, wait_for  # noqa: E402,F401
