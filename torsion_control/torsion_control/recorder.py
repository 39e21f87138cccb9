"""Bag recorder node: records topics as raw CDR into a rosbag2 MCAP bag (torsion.bag.Recorder).

    ros2 run torsion_control recorder --ros-args -p bag:=bags/run1 -p topics:=state,command

``recipe_file`` (a JSON file, torsion.runs.recipe) is stored in the bag's metadata.yaml custom_data
``torsion.recipe`` and as an MCAP metadata record of that name; an unreadable or malformed one is a
one-line refusal at start. ``topics`` empty records every topic it discovers, also ones that appear
later (discovery every ``discovery_period_s``). Messages are taken raw (no
deserialization) by the hot loop (torsion_ros.loop: every subscription drained
at each pass), with their receive time (log time) and source timestamp (publish
time), and written in log-time order across topics (torsion.bag.Recorder.drained,
called by the loop after each pass). On SIGINT or SIGTERM what the subscriptions
still hold is taken and the bag is closed (summary, metadata.yaml). On a full disk the bag is closed keeping
every finished chunk, the error is logged and the node exits with code 3. Prints ``recorded_messages=N`` and ``cpu_s=...`` at exit.
"""
from __future__ import annotations

import resource
import time
from collections.abc import Callable
from typing import Any

from rclpy.node import Node
from rclpy.subscription import Subscription

from torsion.bag import BagError, BagWriteError, Recorder
from torsion.runs import recipe
from torsion_ros import Every, Hot, ParamSchema, message_class, rclpy_qos, run, write_figures
from torsion_ros.params import explain, origin_of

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
    "max_file_duration_s": (600.0, "split into a new .mcap after this much log time, s (0 = never); an open file's "
                                   "MCAP chunk index is held in memory until it closes (~3 MiB an hour at 1 kHz), so a "
                                   "split bounds the recorder's memory on long runs"),
    "stats_period_s": (0.0, "log counts every this many s, and rewrite stats_file with them (0 = only at exit)"),
    "stats_file": ("", "at exit, write the counts to this JSON file (recorded_messages, recorded_bytes, cpu_s, "
                       "max_rss_kib, per_topic, out_of_order, final: true; what the benchmarks read; every "
                       "stats_period_s before, recorded_messages and recorded_bytes with final: false); '' = only "
                       "the log line"),
    "recipe_file": ("", "the run's recipe, a JSON file (torsion.runs.recipe; torsion sweep writes it), stored in the "
                        "bag: metadata.yaml custom_data 'torsion.recipe' and an MCAP metadata record of that name; "
                        "'' = none"),
    "niceness": (0, "scheduling niceness of all the recorder's threads, DDS ones included (< 0 needs "
                    "CAP_SYS_NICE): a starved reader loses what keep-last writers no longer hold"),
})


def renice_all_threads(niceness: int) -> None:
    """Linux niceness is per thread: set it on every thread of this process (DDS receive threads too)."""
    import os
    for tid in os.listdir("/proc/self/task"):
        os.setpriority(os.PRIO_PROCESS, int(tid), niceness)


class RecorderNode(Node):
    def __init__(self, **node_kw: Any) -> None:
        super().__init__("recorder", automatically_declare_parameters_from_overrides=False, **node_kw)
        p = SCHEMA.declare(self)
        path = p["bag"] or time.strftime("bags/run_%Y%m%dT%H%M%SZ", time.gmtime())
        stored: dict[str, Any] = {}
        if p["recipe_file"]:
            try:
                text = recipe.read_file(p["recipe_file"])
            except recipe.RecipeError as err:
                raise ValueError(f"parameter 'recipe_file'{origin_of(self, 'recipe_file')}: {err}") from err
            stored = {"custom_data": {recipe.RECIPE_KEY: text},
                      "mcap_metadata": {recipe.RECIPE_KEY: {recipe.MCAP_FIELD: text}}}
        try:
            self.rec = Recorder(path, [t.strip() for t in p["topics"].split(",")], exclude=p["exclude"],
                                depth=p["depth"], chunk_size=p["chunk_size"], chunk_interval_s=p["chunk_interval_s"],
                                compression=p["compression"], max_file_size=p["max_file_size"],
                                max_file_duration_s=p["max_file_duration_s"], **stored)
        except BagError as err:
            raise ValueError(explain(self, err, SCHEMA.entries)) from err
        except LookupError as err:
            raise ValueError(f"parameter 'topics'{origin_of(self, 'topics')}: {err}") from err
        self.p, self.done, self.exit_code = p, False, 0
        if p["niceness"]:
            try:
                renice_all_threads(int(p["niceness"]))
            except OSError as err:
                raise ValueError(f"parameter 'niceness' {p['niceness']}: {err.strerror}") from err
        self.hot_subscriptions: list[Hot] = []            # raw, taken with their message info by the hot loop
        self.matched: dict[str, tuple[Subscription, int]] = {}  # topic -> (subscription, publishers matched)
        self.hot_periodic = [Every(p["discovery_period_s"], self.discover, first_s=0.0)]
        if p["stats_period_s"] > 0:
            self.hot_periodic.append(Every(p["stats_period_s"], self.log_stats))
        self.stats_t0, self.stats_n0 = time.monotonic(), 0
        self.released_wall, self.release_period_s = time.monotonic(), 0.01
        self.get_logger().info(f"recording {p['topics'] or 'all topics'} into {path}"
                               + (f" (recipe {p['recipe_file']})" if p["recipe_file"] else ""))
        self.discover(typed_only=True)   # now: a node built after this one finds them subscribed

    def discover(self, typed_only: bool = False) -> None:
        """Subscribe to the topics not recorded yet, then report matches. The typed ones are
        subscribed from the start (without waiting for a publisher), the others as they appear."""
        found = [] if typed_only else self.get_topic_names_and_types()
        if typed_only:
            found = [(n, [t]) for n, t in self.rec.typed.items()]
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
            qos = rclpy_qos(q)
            try:
                cls = message_class(msgtype)
            except (ImportError, AttributeError) as err:
                self.rec.stats.skipped_types[name] = f"no Python message package: {err}"
                self.get_logger().warn(f"not recording {name}: {err}")
                continue
            self.rec.add_topic(name, msgtype, offered)
            sub = self.create_subscription(cls, name, lambda _m: None, qos, raw=True)
            self.hot_subscriptions.append(Hot(sub, self._writer_for(name), with_info=True))
            self.matched[name] = (sub, 0)
            self.get_logger().info(f"recording {name} [{msgtype}] ({'reliable' if q.reliable else 'best effort'}, "
                                   f"{'transient local' if q.transient_local else 'volatile'}, depth {q.depth})")
        self.report_matches()

    def report_matches(self) -> None:
        """Log when a subscription's number of matched publishers changes (tests wait for it)."""
        for name, (sub, before) in self.matched.items():
            now = sub.get_publisher_count()
            if now != before:
                self.matched[name] = (sub, now)
                self.get_logger().info(f"matched {name}: {now} publisher(s)")

    def _writer_for(self, name: str) -> Callable[[bytes, dict[str, Any]], None]:
        record = self.rec.record

        def write(cdr: bytes, info: dict[str, Any]) -> None:
            if self.done:
                return
            try:
                record(name, cdr, info["received_timestamp"], info["source_timestamp"])
            except BagWriteError as err:
                self.full(err)
        return write

    def hot_drained(self, wake_ns: int) -> None:
        """After a pass of the loop: release, in log-time order, what is old enough (at most every
        ``release_period_s``: one release writes a batch; held messages wait at most that longer)."""
        now = time.monotonic()
        if self.done or now - self.released_wall < self.release_period_s:
            return
        self.released_wall = now
        try:
            self.rec.drained(wake_ns)
        except BagWriteError as err:
            self.full(err)

    def full(self, err: BagWriteError) -> None:
        self.get_logger().error(f"{err}")
        self.exit_code, self.done = 3, True

    def log_stats(self) -> None:
        now, n = time.monotonic(), self.rec.stats.messages
        self.get_logger().info(f"recorded {n} messages ({(n - self.stats_n0) / max(now - self.stats_t0, 1e-9):.0f}/s)")
        self.stats_t0, self.stats_n0 = now, n
        write_figures("recorder", self.p["stats_file"],
                      {"recorded_messages": n, "recorded_bytes": self.rec.stats.bytes, "final": False}, sync=False)

    def drain(self) -> None:
        """Take what the subscriptions still hold (a stop arrived while messages were queued)."""
        for h in self.hot_subscriptions:
            sub = h.subscription
            while not self.done:
                with sub.handle:
                    r = sub.handle.take_message(sub.msg_type, True)
                if r is None:
                    break
                h.callback(r[0], r[1])

    def close(self) -> None:
        if self.context.ok():
            self.drain()
        self.rec.close()
        ru = resource.getrusage(resource.RUSAGE_SELF)
        s = self.rec.stats
        figs = {"recorded_messages": s.messages, "recorded_bytes": s.bytes, "cpu_s": ru.ru_utime + ru.ru_stime,
                "max_rss_kib": ru.ru_maxrss, "per_topic": dict(s.per_topic), "out_of_order": s.late, "final": True}
        print(f"recorded_messages={s.messages} recorded_bytes={s.bytes} cpu_s={figs['cpu_s']:.3f} "
              f"max_rss_kib={ru.ru_maxrss} per_topic={dict(s.per_topic)} out_of_order={s.late}", flush=True)
        write_figures("recorder", self.p["stats_file"], figs)


def main(args: list[str] | None = None) -> int:
    return run(RecorderNode, args)
