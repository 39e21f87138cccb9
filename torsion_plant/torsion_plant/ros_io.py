"""ROS wiring shared by every node of the bench (plant, controllers, analyzer,
rig driver, recorder): QoS profiles, topic names, message builders, parameter
schema handling and the standard ``main()``. No physics or control math here.

Topics (relative names, so a namespace or remapping moves a whole bench):
  state         torsion_msgs/State           plant or rig driver -> controllers, analyzer
  joint_states  sensor_msgs/JointState       plant or rig driver -> ecosystem tools
  command       torsion_msgs/Command         controller or analyzer -> plant or rig driver
  reference     torsion_msgs/Reference       analyzer or script -> controller
  /clock        rosgraph_msgs/Clock          plant (simulated time)
"""
from __future__ import annotations

import math
import os
import sys
import time
from typing import Any, Callable, Mapping

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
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

JOINT_NAMES_2 = ("actuator", "load")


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


class ParamSchema:
    """A declared parameter schema: name -> (default, description).

    ``declare(node)`` declares them all and fails loudly on any override (from
    a YAML file or ``-p``) that the schema does not know, since rclpy would
    otherwise ignore it silently.
    """

    def __init__(self, entries: Mapping[str, tuple[Any, str]]) -> None:
        self.entries = dict(entries)

    def declare(self, node: Node) -> dict[str, Any]:
        from rcl_interfaces.msg import ParameterDescriptor
        for name, (default, desc) in self.entries.items():
            node.declare_parameter(name, default, ParameterDescriptor(description=desc))
        known = set(self.entries) | {"use_sim_time", "qos_overrides", "start_type_description_service"}
        overrides = getattr(node, "_parameter_overrides", {}) or {}
        unknown = sorted(k for k in overrides if k.split(".")[0] not in known)
        if unknown:
            raise ValueError(f"unknown parameter(s) {unknown} for node {node.get_name()}; "
                             f"known: {sorted(self.entries)}")
        return self.values(node)

    def values(self, node: Node) -> dict[str, Any]:
        return {n: node.get_parameter(n).value for n in self.entries}


def finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


def spin_hot(node: Node, executor, subscriptions, slow_period_s: float = 0.02, periodic=None) -> None:
    """Serve ``subscriptions`` from a dedicated wait set, everything else from the executor.

    The lockstep round trip (State out, Command back) is dominated by the
    executor's per-wake-up bookkeeping, not by DDS: a wait set holding only
    the hot subscriptions, taking every ready message and calling its
    callback directly, cuts that cost several-fold. Timers, services and
    other subscriptions are still served by ``executor.spin_once(0)`` every
    ``slow_period_s``. Single-threaded: callbacks never run concurrently.

    ``periodic = (period_s, fn)`` calls ``fn()`` on absolute monotonic
    deadlines t0 + n * period_s (no drift; a late tick is not repeated to
    catch up), waiting on the subscriptions in between: the free-running
    plant's wall-clock timer, with less jitter than an rclpy timer.
    """
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
    ws = _rclpy.WaitSet(len(subscriptions), 0, 0, 0, 0, 0, node.context.handle)
    timeout_ns = int(slow_period_s * 1e9)
    next_slow = time.monotonic()
    subs = [(s, s.handle, s.msg_type, s.raw, s.callback) for s in subscriptions]
    period, tick = periodic if periodic else (None, None)
    next_tick = time.monotonic() + (period or 0.0)
    while node.context.ok() and not getattr(node, "done", False):
        ws.clear_entities()
        for _, h, _, _, _ in subs:
            ws.add_subscription(h)
        wait_ns = timeout_ns
        if period is not None:
            now = time.monotonic()
            if now >= next_tick:
                tick()
                next_tick += period
                if next_tick < now:          # overran by more than a period: skip, do not burst
                    next_tick = now + period
                continue
            wait_ns = min(timeout_ns, int((next_tick - now) * 1e9))
        try:
            ws.wait(wait_ns)
        except Exception:  # noqa: BLE001 - rclpy raises RCLError once SIGINT has shut the context down
            if not node.context.ok():
                return
            raise
        for i, (_, h, mtype, raw, cb) in enumerate(subs):
            if ws.is_ready("subscription", i):
                while True:
                    with h:
                        r = h.take_message(mtype, raw)
                    if r is None:
                        break
                    cb(r[0])
        now = time.monotonic()
        if now >= next_slow:
            executor.spin_once(timeout_sec=0)
            next_slow = now + slow_period_s


def run(node_factory: Callable[[], Node], args: list[str] | None = None, *,
        executor: str = "single") -> int:
    """Standard node main: init, build, spin, clean shutdown, non-zero exit on a fault.

    A node's constructor raising ``ValueError`` (bad parameter) prints the
    reason and returns 2; a node may set ``exit_code`` to ask for a given code.
    An exception escaping a callback is printed with ``[FATAL]``, the node's
    ``on_fatal(err)`` (if any: command zero, disable the drive) is called and
    the process exits 1.
    """
    rclpy.init(args=args if args is not None else sys.argv)
    node = None
    code = 0
    try:
        try:
            node = node_factory()
        except ValueError as err:
            print(f"[FATAL] {err}", file=sys.stderr, flush=True)
            return 2
        executor = getattr(node, "executor_kind", None) or os.environ.get("TORSION_EXECUTOR") or executor
        if executor == "events":
            from rclpy.experimental import EventsExecutor
            ex = EventsExecutor()
        else:
            from rclpy.executors import SingleThreadedExecutor
            ex = SingleThreadedExecutor()
        ex.add_node(node)
        try:
            hot = getattr(node, "hot_subscriptions", None)
            periodic = getattr(node, "hot_periodic", None)
            if (hot or periodic) and os.environ.get("TORSION_HOT_LOOP", "1") != "0":
                spin_hot(node, ex, hot or [], periodic=periodic)
            else:
                while rclpy.ok() and not getattr(node, "done", False):
                    ex.spin_once(timeout_sec=0.1)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        except Exception as err:  # a node never dies silently: say why, go safe, exit non-zero
            import traceback
            traceback.print_exc()
            print(f"[FATAL] {node.get_name()}: {type(err).__name__}: {err}", file=sys.stderr, flush=True)
            safe = getattr(node, "on_fatal", None)
            if safe is not None:
                safe(err)
            return 1
        code = int(getattr(node, "exit_code", 0) or 0)
    finally:
        if node is not None:
            closer = getattr(node, "close", None)
            if closer is not None:
                closer()
            node.destroy_node()
        rclpy.try_shutdown()
    return code


__all__ = ["CONTROL_QOS", "LATCHED_QOS", "CLOCK_QOS", "STATE_TOPIC", "JOINT_STATES_TOPIC", "COMMAND_TOPIC",
           "REFERENCE_TOPIC", "ParamSchema", "joint_names", "time_msg", "stamp_ns", "finite", "run", "Parameter"]
