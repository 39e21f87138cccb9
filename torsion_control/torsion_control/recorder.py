"""Bag recorder node: records topics as raw CDR into a rosbag2 MCAP bag (torsion.bag.Recorder).

    ros2 run torsion_control recorder --ros-args -p bag:=bags/run1 -p topics:=state,command

``topics`` empty records every topic it discovers, also ones that appear
later (discovery every ``discovery_period_s``). Messages are taken raw (no
deserialization) from a dedicated wait set, drained completely at each
wake-up, with their receive time (log time) and source timestamp (publish
time), and written in log-time order across topics (torsion.bag.Recorder.drained). On SIGINT
or SIGTERM the bag is closed (summary, metadata.yaml). On a full disk the
bag is closed keeping every finished chunk, the error is logged and the node
exits with code 3. Prints ``recorded_messages=N`` and ``cpu_s=...`` at exit.
"""
from __future__ import annotations

import importlib
import resource
import sys
import time

import rclpy
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from torsion.bag import BagError, BagWriteError, Recorder
from torsion_plant.ros_io import ParamSchema

SCHEMA = ParamSchema({
    "bag": ("", "bag folder to create (must not exist); '' = bags/run_<UTC time>"),
    "topics": ("", "comma-separated topics to record, each name or name:pkg/msg/Type (typed: subscribed at "
                   "once, before any publisher exists); '' = all topics, including later ones"),
    "exclude": ("", "regular expression of topic names not to record"),
    "depth": (10000, "subscription history depth (keep-last), messages"),
    "discovery_period_s": (0.25, "how often to look for new topics, s"),
    "chunk_size": (262144, "MCAP chunk size, bytes of messages"),
    "chunk_interval_s": (0.5, "a chunk is closed at least this often, s (what a kill -9 may lose)"),
    "compression": ("", "'' or 'zstd' (zstd-compressed chunks)"),
    "max_file_size": (0, "split into a new .mcap beyond this many bytes (0 = never)"),
    "max_file_duration_s": (0.0, "split into a new .mcap after this much log time, s (0 = never)"),
    "stats_period_s": (0.0, "log counts every this many s (0 = only at exit)"),
    "niceness": (0, "scheduling niceness of all the recorder's threads, DDS ones included (< 0 needs "
                    "CAP_SYS_NICE): a starved reader loses what keep-last writers no longer hold"),
})


def renice_all_threads(niceness: int) -> None:
    """Linux niceness is per thread: set it on every thread of this process (DDS receive threads too)."""
    import os
    for tid in os.listdir("/proc/self/task"):
        os.setpriority(os.PRIO_PROCESS, int(tid), niceness)


def message_class(msgtype: str):
    pkg, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


class RecorderNode(Node):
    def __init__(self) -> None:
        super().__init__("recorder", automatically_declare_parameters_from_overrides=False)
        p = SCHEMA.declare(self)
        path = p["bag"] or time.strftime("bags/run_%Y%m%dT%H%M%SZ", time.gmtime())
        try:
            self.rec = Recorder(path, [t.strip() for t in p["topics"].split(",")], exclude=p["exclude"],
                                depth=p["depth"], chunk_size=p["chunk_size"], chunk_interval_s=p["chunk_interval_s"],
                                compression=p["compression"], max_file_size=p["max_file_size"],
                                max_file_duration_s=p["max_file_duration_s"])
        except BagError as err:
            raise ValueError(str(err)) from err
        except LookupError as err:
            raise ValueError(f"parameter 'topics': {err}") from err
        self.p, self.done, self.exit_code = p, False, 0
        if p["niceness"]:
            try:
                renice_all_threads(int(p["niceness"]))
            except OSError as err:
                raise ValueError(f"parameter 'niceness' {p['niceness']}: {err.strerror}") from err
        self.subs: list[tuple[str, object, object]] = []  # (topic, handle, msg class)
        self.matched: dict[str, tuple[object, int]] = {}  # topic -> (subscription, publishers matched)
        self.get_logger().info(f"recording {p['topics'] or 'all topics'} into {path}")

    def discover(self) -> None:
        found = self.get_topic_names_and_types()
        if not self.subs:  # first call: typed topics are subscribed without waiting for a publisher
            found = [(n, [t]) for n, t in self.rec.typed.items()] + found
        for name, types in found:
            msgtype = self.rec.wants(name, types)
            if msgtype is None:
                why = self.rec.stats.skipped_types.pop(name, None)
                if why:
                    self.rec.stats.skipped_types[name] = why
                    self.get_logger().warn(f"not recording {name}: {why}")
                continue
            offered = [i.qos_profile for i in self.get_publishers_info_by_topic(name)]
            q = self.rec.subscription_qos(offered)
            qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=q.depth,
                             reliability=ReliabilityPolicy.RELIABLE if q.reliable else ReliabilityPolicy.BEST_EFFORT,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL if q.transient_local
                             else DurabilityPolicy.VOLATILE)
            try:
                cls = message_class(msgtype)
            except (ImportError, AttributeError) as err:
                self.rec.stats.skipped_types[name] = f"no Python message package: {err}"
                self.get_logger().warn(f"not recording {name}: {err}")
                continue
            self.rec.add_topic(name, msgtype, offered)
            sub = self.create_subscription(cls, name, lambda _m: None, qos, raw=True)
            self.subs.append((name, sub.handle, cls))
            self.matched[name] = (sub, 0)
            self.get_logger().info(f"recording {name} [{msgtype}] ({'reliable' if q.reliable else 'best effort'}, "
                                   f"{'transient local' if q.transient_local else 'volatile'}, depth {q.depth})")

    def report_matches(self) -> None:
        """Log when a subscription's number of matched publishers changes (tests wait for it)."""
        for name, (sub, before) in self.matched.items():
            now = sub.get_publisher_count()
            if now != before:
                self.matched[name] = (sub, now)
                self.get_logger().info(f"matched {name}: {now} publisher(s)")

    def spin(self) -> None:
        """Dedicated wait set over the subscriptions; every ready one is drained."""
        rec = self.rec
        next_discovery = next_stats = time.monotonic()
        t0, n0 = time.monotonic(), 0
        ws = None
        while self.context.ok() and not self.done:
            now = time.monotonic()
            if now >= next_discovery:
                self.discover()
                self.report_matches()
                next_discovery = now + self.p["discovery_period_s"]
                ws = _rclpy.WaitSet(len(self.subs), 0, 0, 0, 0, 0, self.context.handle) if self.subs else None
            if self.p["stats_period_s"] > 0 and now >= next_stats:
                n = rec.stats.messages
                self.get_logger().info(f"recorded {n} messages ({(n - n0) / max(now - t0, 1e-9):.0f}/s)")
                t0, n0, next_stats = now, n, now + self.p["stats_period_s"]
            if ws is None:
                time.sleep(0.05)
                continue
            ws.clear_entities()
            for _, h, _ in self.subs:
                ws.add_subscription(h)
            try:
                ws.wait(50_000_000)
            except Exception:  # noqa: BLE001 - the context was shut down (SIGINT/SIGTERM) during the wait
                if not self.context.ok():
                    break
                raise
            woke_ns = time.time_ns()  # the clock of received_timestamp
            try:
                for i, (name, h, cls) in enumerate(self.subs):
                    if not ws.is_ready("subscription", i):
                        continue
                    while True:
                        with h:
                            r = h.take_message(cls, True)
                        if r is None:
                            break
                        info = r[1]
                        rec.record(name, r[0], info["received_timestamp"], info["source_timestamp"])
                rec.drained(woke_ns)
            except BagWriteError as err:
                self.get_logger().error(f"{err}")
                self.exit_code, self.done = 3, True
                return

    def close(self) -> None:
        self.rec.close()
        ru = resource.getrusage(resource.RUSAGE_SELF)
        s = self.rec.stats
        print(f"recorded_messages={s.messages} recorded_bytes={s.bytes} cpu_s={ru.ru_utime + ru.ru_stime:.3f} "
              f"max_rss_kib={ru.ru_maxrss} per_topic={dict(s.per_topic)} out_of_order={s.late}", flush=True)


def main(args=None) -> int:
    rclpy.init(args=args if args is not None else sys.argv)
    node = None
    try:
        try:
            node = RecorderNode()
        except ValueError as err:
            print(f"[FATAL] {err}", file=sys.stderr, flush=True)
            return 2
        try:
            node.spin()
        except KeyboardInterrupt:
            pass
        return node.exit_code
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    raise SystemExit(main())
