"""What the ROS graph says about a topic: another node already driving it.

A plant or a rig driver is the one source of State on its domain: a second one (another run on the
same ROS_DOMAIN_ID) would answer the first run's controller and analyzer with its own samples (the
issue-18 symptom: both runs die after seconds of "stale command" / "command for future sample").
``state_source_clash`` tells, from the graph as this process has discovered it, whether some other
publisher of the topic exists, in a sentence for the node's one-line refusal. Discovery knows an
endpoint before the name of its node (rmw reports ``_NODE_NAME_UNKNOWN_`` until then):
``wait_state_source_clash`` looks for a while and prefers a sentence that names the other node.
"""
from __future__ import annotations

import os
import time
from collections.abc import Callable

from rclpy.node import Node


def state_source_clash(node: Node, topic: str, own: int = 1) -> str | None:
    """None, or why ``node`` (which has ``own`` publishers of ``topic``) must not start: the
    other publishers of ``topic`` in the graph, by node name."""
    name = node.resolve_topic_name(topic)
    infos = node.get_publishers_info_by_topic(name)
    if len(infos) <= own:
        return None
    me = (node.get_name(), node.get_namespace())
    seen: dict[str, int] = {}
    for i in infos:
        full = f"{i.node_namespace.rstrip('/')}/{i.node_name}"
        seen[full] = seen.get(full, 0) + 1
    mine = f"{me[1].rstrip('/')}/{me[0]}"
    seen[mine] = seen.get(mine, 0) - own
    who = ", ".join((n if UNKNOWN not in n else "a node discovery has not named yet") + (f" (x{c})" if c > 1 else "")
                    for n, c in seen.items() if c > 0)
    domain = os.environ.get("ROS_DOMAIN_ID", "0")
    return (f"another node already publishes {name} on ROS_DOMAIN_ID {domain} ({who}): a second plant or rig "
            f"driver would answer that run's nodes with its own samples; refusing to start (give this run a "
            f"ROS_DOMAIN_ID of its own)")


UNKNOWN = "_NODE_NAME_UNKNOWN_"


def wait_state_source_clash(node: Node, topic: str, wait_s: float, name_wait_s: float = 2.0) -> str | None:
    """Look at the graph for up to ``wait_s``: None when no other publisher of ``topic`` appeared,
    else the clash sentence, as soon as it names the other node (at the latest ``name_wait_s``
    after the clash was first seen)."""
    end = time.monotonic() + wait_s
    first: float | None = None
    while True:
        clash = state_source_clash(node, topic)
        now = time.monotonic()
        if clash:
            first = now if first is None else first
            if "not named yet" not in clash or now - first >= name_wait_s:
                return clash
        elif now >= end:
            return None
        time.sleep(0.05)


class ClashWatch:
    """After the start: discovery may show another State source only once both run (a second run
    started within the first's start-up look). For ``watch_s`` after it is made, ``node`` looks at
    the graph every ``every_s`` and calls ``on_clash(sentence)`` once on a clash (preferring a
    sentence that names the other node, as :func:`wait_state_source_clash`)."""

    def __init__(self, node: Node, topic: str, on_clash: Callable[[str], None], watch_s: float = 10.0,
                 every_s: float = 0.25, name_wait_s: float = 2.0) -> None:
        self.node, self.topic, self.on_clash, self.name_wait_s = node, topic, on_clash, name_wait_s
        self.until = time.monotonic() + watch_s
        self.first: float | None = None
        self.timer = node.create_timer(every_s, self.look)

    def look(self) -> None:
        now = time.monotonic()
        clash = state_source_clash(self.node, self.topic)
        if clash:
            self.first = now if self.first is None else self.first
            if "not named yet" not in clash or now - self.first >= self.name_wait_s:
                self.timer.cancel()
                self.on_clash(clash)
        elif now > self.until:
            self.timer.cancel()


__all__ = ["state_source_clash", "wait_state_source_clash", "ClashWatch"]
