"""Bag player node: publishes a bag's raw CDR messages on their topics (torsion.bag.Player).

    ros2 run torsion_control player --ros-args -p bag:=bags/run1 -p rate:=2.0 -p loop:=true

Original timing scaled by ``rate`` (``rate: 0`` = as fast as possible), ``loop``,
``start_offset_s``, ``topics`` (comma-separated selection), ``remap``
(``from:to,...``), ``/clock`` from the bag's log times for ``use_sim_time``
nodes (``publish_clock``). Publishers use the QoS recorded in the bag. With
``wait_for_subscribers_s`` > 0 it waits (at most that long) until every
topic (and /clock) has a subscriber before starting. Exits 0 when done (prints
``played_messages=N``).
"""
from __future__ import annotations

import time
from typing import Any

from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from torsion.bag import BagError, Player
from torsion.jsonio import write_json_atomic
from torsion_ros import CLOCK_QOS, ParamSchema, message_class, rclpy_qos, run, stop_requested, time_msg, wait_acked
from torsion_ros.params import explain

SCHEMA = ParamSchema({
    "bag": ("", "bag folder or lone .mcap to play"),
    "topics": ("", "comma-separated bag topics to play ('' = all)"),
    "remap": ("", "comma-separated from:to topic renames, e.g. /state:/replay/state"),
    "rate": (1.0, "playback speed factor (1 = original timing; 0 = as fast as possible)"),
    "loop": (False, "play again from the start when done"),
    "start_offset_s": (0.0, "skip this much bag time at the start, s"),
    "publish_clock": (True, "publish /clock with the bag time (log time)"),
    "clock_period_s": (0.01, "bag-time period of /clock messages, s"),
    "wait_for_subscribers_s": (0.0, "wait up to this long for a subscriber on every topic before playing, s"),
    "start_delay_s": (0.0, "after the subscribers are there, wait this long before playing, s (lets both ends "
                            "of every DDS match finish)"),
    "ack_timeout_s": (5.0, "at the end, wait up to this long for reliable subscribers to acknowledge everything, s"),
    "stats_file": ("", "at the end, write played_messages and wall_s (s) to this JSON file ('' = only the log line)"),
})


class PlayerNode(Node):
    def __init__(self, **node_kw: Any) -> None:
        super().__init__("player", automatically_declare_parameters_from_overrides=False, **node_kw)
        p = SCHEMA.declare(self)
        if not p["bag"]:
            raise ValueError("parameter 'bag' must name a bag folder or .mcap file")
        remap = {}
        for pair in filter(None, (x.strip() for x in p["remap"].split(","))):
            src, sep, dst = pair.partition(":")
            if not sep or not src or not dst:
                raise ValueError(f"parameter 'remap': {pair!r} is not from:to")
            remap[src] = dst
        try:
            self.player = Player(p["bag"], [t.strip() for t in p["topics"].split(",") if t.strip()], remap,
                                 rate=p["rate"], loop=p["loop"], start_offset_s=p["start_offset_s"],
                                 clock=p["publish_clock"], clock_period_s=p["clock_period_s"])
        except BagError as err:
            raise ValueError(explain(self, err, SCHEMA.entries)) from err
        self.p, self.done, self.exit_code = p, False, 0
        self.pubs = {}
        for t in self.player.topics:
            q = t.qos[0]
            # as fast as possible: keep-all, so a reliable subscriber gets every message (back-pressure)
            qos = rclpy_qos(q, depth=max(q.depth, 100), keep_all=p["rate"] <= 0)
            try:
                self.pubs[t.out_name] = self.create_publisher(message_class(t.msgtype), t.out_name, qos)
            except (ImportError, AttributeError, ValueError) as err:
                raise ValueError(f"cannot publish {t.bag_name} [{t.msgtype}]: {err}") from err
        self.clock_pub = self.create_publisher(Clock, "/clock", CLOCK_QOS) if p["publish_clock"] else None
        self.get_logger().info(f"playing {p['bag']}: {[(t.bag_name, t.out_name) for t in self.player.topics]} "
                               f"at rate {p['rate']:g}{' (as fast as possible)' if p['rate'] <= 0 else ''}")
        self.create_timer(0.01, self.play)

    def play(self) -> None:
        """Runs once: the whole playback (publishing needs no executor)."""
        if self.done:
            return
        end = time.monotonic() + self.p["wait_for_subscribers_s"]
        waiting = list(self.pubs.values()) + ([self.clock_pub] if self.clock_pub is not None else [])
        while (time.monotonic() < end and not stop_requested()
               and not all(pub.get_subscription_count() for pub in waiting)):
            time.sleep(0.02)
        t_go = time.monotonic() + self.p["start_delay_s"]
        while time.monotonic() < t_go and not stop_requested():
            time.sleep(0.02)
        clock = Clock()
        n = 0
        t0 = time.monotonic()
        for ev in self.player.events():
            if stop_requested():
                break
            # sleep only when ahead by more than 1 ms: bursts of at most 1 ms keep the average rate
            # exact at high rates, where a sleep per message would be longer than the gap
            due = t0 + ev.wall_s
            while (delay := due - time.monotonic()) > 1e-3 and not stop_requested():
                time.sleep(min(delay, 0.1))
            if ev.kind == "clock":
                clock.clock = time_msg(ev.bag_time_ns)
                assert self.clock_pub is not None      # clock events: only with publish_clock, which made it
                self.clock_pub.publish(clock)
            else:
                self.pubs[ev.topic].publish(ev.cdr)
                n += 1
        wall = time.monotonic() - t0
        # reliable subscribers get what is still in flight before this process ends
        if not stop_requested():
            wait_acked(self.pubs.values(), self.p["ack_timeout_s"], self.get_logger())
        print(f"played_messages={n} wall_s={wall:.3f}", flush=True)
        if self.p["stats_file"]:
            write_json_atomic(self.p["stats_file"], {"played_messages": n, "wall_s": wall})
        self.done = True


def main(args: list[str] | None = None) -> int:
    return run(PlayerNode, args)
