"""Message helpers: type lookup, stamps, joint names, State <-> the core's Measurement."""
from __future__ import annotations

import importlib
import math

from torsion.laws.base import Measurement

JOINT_NAMES_2 = ("actuator", "load")


def message_class(msgtype: str):
    """The Python class of ``pkg/msg/Name`` (raises ImportError/AttributeError when not installed)."""
    pkg, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def joint_names(m: int) -> list[str]:
    """actuator, load for m = 2; actuator, inertia_1 .. inertia_{m-2}, load otherwise."""
    if m == 2:
        return list(JOINT_NAMES_2)
    return ["actuator"] + [f"inertia_{i}" for i in range(1, m - 1)] + ["load"]


def time_msg(t_ns: int):
    from builtin_interfaces.msg import Time
    return Time(sec=int(t_ns // 1_000_000_000), nanosec=int(t_ns % 1_000_000_000))


def stamp_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def set_stamp(stamp, t_ns: int) -> None:
    """Write t_ns into an existing builtin_interfaces/Time (no new object on the hot path)."""
    stamp.sec, stamp.nanosec = t_ns // 1_000_000_000, t_ns % 1_000_000_000


def finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


def measurement(s) -> Measurement:
    """A torsion_msgs/State as the core's Measurement (rad, rad/s, rad/s^2, A, V, torque units).

    ``current`` is NaN where ``current_measured`` is false (no sensor, e.g. the rig, or a
    torque-driven plant), so a law that needs it faults instead of running on a fake value."""
    return Measurement(s.position, s.velocity, s.acceleration,
                       s.motor_current if s.current_measured else math.nan, s.motor_voltage, s.torque)


def fill_state(msg, meas: Measurement, *, electrics: bool = True) -> None:
    """Write a Measurement into a (reused) torsion_msgs/State: position, velocity, acceleration
    (numpy arrays or sequences), the drive torque and, with ``electrics``, motor current and
    voltage (else the State keeps its NaN). Header, sample index and counters are the caller's."""
    msg.position = meas.position.tolist() if hasattr(meas.position, "tolist") else list(meas.position)
    msg.velocity = meas.velocity.tolist() if hasattr(meas.velocity, "tolist") else list(meas.velocity)
    msg.acceleration = (meas.acceleration.tolist() if hasattr(meas.acceleration, "tolist")
                        else list(meas.acceleration))
    msg.torque = float(meas.torque)
    if electrics:
        msg.motor_current = float(meas.current)
        msg.motor_voltage = float(meas.voltage)
