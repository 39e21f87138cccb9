"""Live view node: a run's topics over the Foxglove WebSocket protocol (torsion.live, foxglove-sdk).

    ros2 run torsion_control foxglove                     # beside a run, or: torsion live
    ros2 run torsion_ros container ... foxglove ...      # composed with the run's nodes

Open it in the Foxglove app (open connection, ``ws://127.0.0.1:8765``) with the shipped layout
(``share/torsion_control/config/foxglove_layout.json``; docs/live-view.md). Every topic of
``topics`` is advertised at start-up as a channel with the type's ros2msg schema; the node
subscribes to it on DDS (raw: no deserialization; reliable, volatile, so it matches any writer of
the bench) while some client watches it (checked every ``sync_period_s``; /bode needs /frequency_point),
and every ``drain_period_s`` hands what its readers hold to the server as it is, CDR bytes (log
time: when the server takes them). The readers belong to a helper node ``<name>_dds`` that the hot
loop does not wake for: one pass per period, not one wake-up per message. A topic nobody watches
costs nothing (a run's /clock, /joint_states). Each FrequencyPoint also makes a ``/bode``
JSON message: the points so far and the predicted response (torsion.fr.compare.prediction:
``params``, ``law``, ``injection``, ``control_period_s`` as the analyzer's and ``torsion bode
--law``). ``port: 0`` takes a free port; the node logs ``serving ws://HOST:PORT`` and writes it to
``stats_file``. Prints
``live_messages=N`` (what it handed to the server), ``per_topic=`` and ``cpu_s=`` at exit (and to ``stats_file``).
"""
from __future__ import annotations

import resource
from collections.abc import Callable
from pathlib import Path
from typing import Any

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from torsion.bag import MessageTypes
from torsion.errors import TorsionError
from torsion.live import BODE_SCHEMA, BODE_TOPIC, DEFAULT_BACKLOG, DEFAULT_PORT, BodeView, LiveServer
from torsion_ros import Every, ParamSchema, message_class, run, write_figures

TOPICS = ("state:torsion_msgs/msg/State,command:torsion_msgs/msg/Command,reference:torsion_msgs/msg/Reference,"
          "sweep_progress:torsion_msgs/msg/SweepProgress,frequency_point:torsion_msgs/msg/FrequencyPoint,"
          "joint_states:sensor_msgs/msg/JointState,/clock:rosgraph_msgs/msg/Clock")
FREQUENCY_POINT = "torsion_msgs/msg/FrequencyPoint"

SCHEMA = ParamSchema({
    "host": ("127.0.0.1", "address the WebSocket server binds (127.0.0.1: this machine only; 0.0.0.0: every "
                          "interface, with no authentication)"),
    "port": (DEFAULT_PORT, "WebSocket port (0 = a free one, logged)"),
    "topics": (TOPICS, "comma-separated name:pkg/msg/Type to serve"),
    "depth": (10000, "subscription history depth (keep-last), messages"),
    "drain_period_s": (0.05, "how often what the DDS readers hold is handed to the server, s (the view's "
                             "added latency; one wake-up per period instead of one per message)"),
    "sync_period_s": (0.05, "how often to subscribe (on DDS) to what clients newly watch, and drop the rest, s"),
    "backlog": (DEFAULT_BACKLOG, "messages queued per client before the server drops the oldest"),
    "params": ("lofaro2008", "plant parameter set of the predicted response"),
    "law": ("", "controller YAML of a closed-loop sweep (a path, or a name in torsion_control/config: re, smc, "
                "...); '' = the ZOH plant"),
    "injection": ("plant_input", "the analyzer's injection: plant_input | reference | controller_output"),
    "input": ("torque", "plant input of the prediction without a law: torque | voltage | duty"),
    "output": ("position[0]", "the analyzer's measured output"),
    "control_period_s": (1e-3, "the run's loop period (the prediction's ZOH), s"),
    "w_min_rad_s": (20.0, "predicted curve from, rad/s"),
    "w_max_rad_s": (1000.0, "predicted curve to, rad/s"),
    "stats_file": ("", "once serving, write port and url to this JSON file (final: false); at exit, with "
                       "live_messages, per_topic and cpu_s (final: true): what the benchmarks read; '' = only the "
                       "log lines"),
})


def _unused(_msg: object) -> None:
    """rclpy wants a callback; the hot loop calls the Hot entry's instead."""


def law_file(law: str) -> str:
    """A controller YAML path, or a law name looked up in this package's config/ (installed share)."""
    if not law or "/" in law or law.endswith((".yaml", ".yml")):
        return law
    from ament_index_python.packages import get_package_share_directory
    return str(Path(get_package_share_directory("torsion_control")) / "config" / f"{law}.yaml")


class FoxgloveNode(Node):
    def __init__(self, **node_kw: Any) -> None:
        super().__init__("foxglove", automatically_declare_parameters_from_overrides=False, **node_kw)
        p = SCHEMA.declare(self)
        self.counts: dict[str, int] = {}
        self.done, self.stats_file = False, p["stats_file"]
        types = MessageTypes()
        wanted = []
        for item in (t.strip() for t in p["topics"].split(",")):
            if not item:
                continue
            name, sep, msgtype = item.partition(":")
            if not sep or not name or not msgtype:
                raise ValueError(f"parameter 'topics': {item!r} is not name:pkg/msg/Type")
            try:
                cls = message_class(msgtype)
                types.definition(msgtype)
            except (ImportError, AttributeError, TorsionError, ValueError) as err:
                raise ValueError(f"parameter 'topics': {item!r}: {err}") from err
            wanted.append((name, msgtype, cls))
        self.bode = None
        if any(m.endswith("FrequencyPoint") for _, m, _ in wanted):
            self.bode = self._bode_view(p)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=int(p["depth"]),
                         reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
        try:
            self.live = LiveServer(p["host"], int(p["port"]), types=types, backlog=int(p["backlog"]))
        except OSError as err:
            raise ValueError(f"parameters 'host'/'port': {err}") from err
        self.bode_channel = self.live.json_topic(BODE_TOPIC, BODE_SCHEMA) if self.bode else None
        self.qos, self.wanted = qos, {}
        for name, msgtype, cls in wanted:
            topic = self.resolve_topic_name(name)
            self.wanted[topic] = (msgtype, cls, self._forward(topic, msgtype))
        # the DDS readers belong to a helper node the hot loop does not serve: they are drained every
        # drain_period_s (a live view needs no per-message wake-up; one pass takes what came since)
        self.dds = rclpy.create_node(f"{self.get_name()}_dds", context=self.context,
                                     enable_rosout=False, start_parameter_services=False)
        self.subs: dict[str, tuple[Any, Callable[[bytes], None]]] = {}
        self.hot_periodic = [Every(float(p["sync_period_s"]), self.sync, first_s=0.0),
                             Every(float(p["drain_period_s"]), self.drain)]
        self.serving = {"url": f"ws://{p['host']}:{self.live.port}", "port": self.live.port}
        self.get_logger().info(f"serving {self.serving['url']} "
                               f"({', '.join(self.wanted)}{', ' + BODE_TOPIC if self.bode else ''})")
        write_figures("foxglove", self.stats_file, {**self.serving, "final": False})

    def sync(self) -> None:
        """Take from DDS what some client watches (and /frequency_point for /bode); drop the rest."""
        watched = self.live.watched()
        if BODE_TOPIC in watched:
            watched |= {t for t, (m, _, _) in self.wanted.items() if m == FREQUENCY_POINT}
        for topic in [t for t in self.subs if t not in watched]:
            self.drain()
            self.dds.destroy_subscription(self.subs.pop(topic)[0])
            self.get_logger().info(f"unsubscribed {topic}: no client watches it")
        for topic in sorted(watched - set(self.subs)):
            if topic not in self.wanted:
                continue
            msgtype, cls, forward = self.wanted[topic]
            self.subs[topic] = (self.dds.create_subscription(cls, topic, _unused, self.qos, raw=True), forward)
            self.get_logger().info(f"subscribed {topic} [{msgtype}]: watched")

    def drain(self) -> None:
        """Hand the server everything the readers hold."""
        for sub, forward in self.subs.values():
            handle, mtype = sub.handle, sub.msg_type
            while True:
                with handle:
                    r = handle.take_message(mtype, True)
                if r is None:
                    break
                forward(r[0])

    def _bode_view(self, p: dict[str, Any]) -> BodeView:
        from torsion.fr.compare import prediction
        try:
            pr = prediction(p["params"], injection=p["injection"], dt_s=float(p["control_period_s"]),
                            input=p["input"], output=p["output"], law=law_file(p["law"]) or None)
        except (TorsionError, OSError, KeyError, ValueError) as err:
            raise ValueError(f"foxglove: no predicted response ({err})") from err
        if pr.note:
            self.get_logger().warn(pr.note)
        return BodeView(pr.response, p["w_min_rad_s"], p["w_max_rad_s"], model=pr.name, how=pr.how or "")

    def _forward(self, topic: str, msgtype: str) -> Callable[[bytes], None]:
        log = self.live.topic(topic, msgtype)
        counts = self.counts
        counts[topic] = 0
        is_point = msgtype.endswith("FrequencyPoint")

        def forward(cdr: bytes) -> None:
            log(cdr, None)                   # log time: the server's clock as it takes the message
            counts[topic] += 1
            if is_point and self.bode is not None:
                self.on_point(cdr)
        return forward

    def on_point(self, cdr: bytes) -> None:
        from dataclasses import asdict, is_dataclass
        ts = self.live.types.typestore
        msg = ts.deserialize_cdr(cdr, FREQUENCY_POINT)
        fields = asdict(msg) if is_dataclass(msg) and not isinstance(msg, type) else vars(msg)   # an instance
        assert self.bode is not None and self.bode_channel is not None
        self.bode_channel.log(self.bode.point(fields))

    def close(self) -> None:
        if self.context.ok():
            self.drain()
        self.live.close()
        self.dds.destroy_node()
        ru = resource.getrusage(resource.RUSAGE_SELF)
        cpu_s = ru.ru_utime + ru.ru_stime
        print(f"live_messages={sum(self.counts.values())} per_topic={self.counts} cpu_s={cpu_s:.3f}", flush=True)
        write_figures("foxglove", self.stats_file, {**self.serving, "live_messages": sum(self.counts.values()),
                                                    "per_topic": dict(self.counts), "cpu_s": cpu_s, "final": True})


def main(args: list[str] | None = None) -> int:
    return run(FoxgloveNode, args)
