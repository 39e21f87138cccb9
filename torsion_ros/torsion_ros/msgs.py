"""Message helpers: type lookup, stamps, joint names, State <-> the core's Measurement."""
from __future__ import annotations

import importlib
import math
from collections.abc import Iterable
from typing import TYPE_CHECKING

from torsion.laws.base import Measurement

if TYPE_CHECKING:
    from builtin_interfaces.msg import Time
    from rclpy.impl.rcutils_logger import RcutilsLogger
    from std_msgs.msg import Header

    from torsion.fr.results import PointResult, Progress, SweepResult
    from torsion.fr.session import Answer
    from torsion_msgs.msg import Command, Excitation, FrequencyPoint, FrequencyResponse, Reference, State, SweepProgress

JOINT_NAMES_2 = ("actuator", "load")


def message_class(msgtype: str) -> type:
    """The Python class of ``pkg/msg/Name`` (raises ImportError/AttributeError when not installed)."""
    pkg, _, name = msgtype.split("/")
    cls: type = getattr(importlib.import_module(f"{pkg}.msg"), name)
    return cls


def joint_names(m: int) -> list[str]:
    """actuator, load for m = 2; actuator, inertia_1 .. inertia_{m-2}, load otherwise."""
    if m == 2:
        return list(JOINT_NAMES_2)
    return ["actuator"] + [f"inertia_{i}" for i in range(1, m - 1)] + ["load"]


def time_msg(t_ns: int) -> Time:
    from builtin_interfaces.msg import Time
    return Time(sec=int(t_ns // 1_000_000_000), nanosec=int(t_ns % 1_000_000_000))


def stamp_ns(stamp: Time) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def set_stamp(stamp: Time, t_ns: int) -> None:
    """Write t_ns into an existing builtin_interfaces/Time (no new object on the hot path)."""
    stamp.sec, stamp.nanosec = t_ns // 1_000_000_000, t_ns % 1_000_000_000


def finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


def measurement(s: State) -> Measurement:
    """A torsion_msgs/State as the core's Measurement (rad, rad/s, rad/s^2, A, V, torque units).

    ``current`` is NaN where ``current_measured`` is false (no sensor, e.g. the rig, or a
    torque-driven plant), so a law that needs it faults instead of running on a fake value."""
    return Measurement(s.position, s.velocity, s.acceleration,
                       s.motor_current if s.current_measured else math.nan, s.motor_voltage, s.torque)


def fill_state(msg: State, meas: Measurement, *, electrics: bool = True) -> None:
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


# --- a sweep's messages, from the core's results (torsion.fr) ------------------------------
def fill_excitation(e: Excitation, stamp: Time, answer: Answer) -> None:
    """Excitation ``e`` for a session's Answer (torsion.fr.session): sample, value, point."""
    p = answer.point
    e.header.stamp, e.sample_index, e.value, e.measuring = stamp, answer.k, float(answer.excitation), answer.measuring
    e.point_index, e.w_rad_s, e.amplitude = (p.index, p.w_rad_s, p.amplitude) if p else (0, 0.0, 0.0)


def fill_reference(ref: Reference, stamp: Time, k: int, answer_reference: tuple[float, float, float]) -> None:
    """Reference ``ref`` for sample k: position, velocity, acceleration of a session's Answer."""
    ref.header.stamp, ref.sample_index = stamp, k
    ref.position, ref.velocity, ref.acceleration = answer_reference


def fill_command(c: Command, stamp: Time | None, k: int, value: float) -> None:
    """Command ``c`` answering sample k (``stamp`` None: the last stamp kept)."""
    if stamp is not None:
        c.header.stamp = stamp
    c.state_index, c.value = k, float(value)


def progress_msg(pr: Progress, header: Header) -> SweepProgress:
    """torsion_msgs/SweepProgress of a torsion.fr.Progress."""
    from torsion_msgs.msg import SweepProgress
    return SweepProgress(header=header, point_index=pr.point_index, point_count=pr.point_count,
                         w_rad_s=float(pr.w_rad_s), phase=pr.phase, eta_s=float(pr.eta_s),
                         elapsed_s=float(pr.elapsed_s), eta_wall_s=float(pr.eta_wall_s),
                         elapsed_wall_s=float(pr.elapsed_wall_s))


def point_msg(pt: PointResult, header: Header, input_signal: str, output_signal: str) -> FrequencyPoint:
    """torsion_msgs/FrequencyPoint of a torsion.fr.PointResult."""
    from torsion_msgs.msg import FrequencyPoint
    e, sp = pt.estimate, pt.spec
    return FrequencyPoint(header=header, point_index=sp.index, w_rad_s=sp.w_rad_s, gain_db=e.gain_db,
                          phase_deg=pt.phase_deg, amplitude=sp.amplitude, periods=e.periods, settle_s=sp.settle_s,
                          quality_db=e.quality_db, coherence=e.coherence, thd=e.thd, input_signal=input_signal,
                          output_signal=output_signal)


def response_msg(res: SweepResult, header: Header) -> FrequencyResponse:
    """torsion_msgs/FrequencyResponse of a torsion.fr.SweepResult."""
    from torsion_msgs.msg import FrequencyResponse
    a = res.arrays()
    return FrequencyResponse(
        header=header, status=FrequencyResponse.STATUS_COMPLETE if res.status == "complete" else
        FrequencyResponse.STATUS_ABORTED, reason=res.reason, failed_point_index=res.failed_point_index,
        w_rad_s=a["w_rad_s"].tolist(), gain_db=a["gain_db"].tolist(), phase_deg=a["phase_deg"].tolist(),
        quality_db=a["quality_db"].tolist(), w_r_rad_s=res.w_r_rad_s, w_ar_rad_s=res.w_ar_rad_s,
        peak_to_dip_db=res.peak_to_dip_db)


def log_lines(logger: RcutilsLogger, lines: Iterable[tuple[str, str]]) -> None:
    """(level, text) pairs to an rclpy logger (one call site per severity: rclpy refuses a severity
    that changes between calls from one line)."""
    for level, text in lines:
        if level == "error":
            logger.error(text)
        elif level == "warning":
            logger.warning(text)
        else:
            logger.info(text)
