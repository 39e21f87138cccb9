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
from typing import Any

from rclpy.node import Node
from rclpy.publisher import Publisher


def _clash(node: Node, topic: str, own: int = 1) -> tuple[str, bool] | None:
    """None, or (the sentence, whether discovery has named every other publisher's node)."""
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
    others = [n for n, c in seen.items() if c > 0]
    who = ", ".join((n if UNKNOWN not in n else "a node discovery has not named yet") +
                    (f" (x{seen[n]})" if seen[n] > 1 else "") for n in others)
    domain = os.environ.get("ROS_DOMAIN_ID", "0")
    return (f"another node already publishes {name} on ROS_DOMAIN_ID {domain} ({who}): a second plant or rig "
            f"driver would answer that run's nodes with its own samples; refusing to start (give this run a "
            f"ROS_DOMAIN_ID of its own)", not any(UNKNOWN in n for n in others))


def state_source_clash(node: Node, topic: str, own: int = 1) -> str | None:
    """None, or why ``node`` (which has ``own`` publishers of ``topic``) must not start: the
    other publishers of ``topic`` in the graph, by node name."""
    c = _clash(node, topic, own)
    return None if c is None else c[0]


UNKNOWN = "_NODE_NAME_UNKNOWN_"


class _Look:
    """Looks at the graph one time after another: the clash sentence once it names the other node
    (or ``name_wait_s`` after the clash was first seen), else None; ``pending``: a clash seen whose
    node is not named yet."""

    def __init__(self, node: Node, topic: str, name_wait_s: float) -> None:
        self.node, self.topic, self.name_wait_s = node, topic, name_wait_s
        self.first: float | None = None
        self.pending = False

    def __call__(self) -> str | None:
        c = _clash(self.node, self.topic)
        self.pending = False
        if c is None:
            return None
        now = time.monotonic()
        self.first = now if self.first is None else self.first
        if c[1] or now - self.first >= self.name_wait_s:
            return c[0]
        self.pending = True
        return None


def wait_state_source_clash(node: Node, topic: str, wait_s: float, name_wait_s: float = 2.0) -> str | None:
    """Look at the graph for up to ``wait_s``: None when no other publisher of ``topic`` appeared,
    else the clash sentence, as soon as it names the other node (at the latest ``name_wait_s``
    after the clash was first seen)."""
    end = time.monotonic() + wait_s
    look = _Look(node, topic, name_wait_s)
    while True:
        clash = look()
        if clash:
            return clash
        if not look.pending and time.monotonic() >= end:
            return None
        time.sleep(0.05)


class ClashWatch:
    """After the start: discovery may show another State source only once both run (a second run
    started within the first's start-up look). For ``watch_s`` after it is made, ``node`` looks at
    the graph every ``every_s`` and calls ``on_clash(sentence)`` once on a clash (preferring a
    sentence that names the other node, as :func:`wait_state_source_clash`)."""

    def __init__(self, node: Node, topic: str, on_clash: Callable[[str], None], watch_s: float = 10.0,
                 every_s: float = 0.25, name_wait_s: float = 2.0) -> None:
        self.on_clash, self.look = on_clash, _Look(node, topic, name_wait_s)
        self.until = time.monotonic() + watch_s
        self.timer = node.create_timer(every_s, self.step)

    def step(self) -> None:
        clash = self.look()
        if clash:
            self.timer.cancel()
            self.on_clash(clash)
        elif not self.look.pending and time.monotonic() > self.until:
            self.timer.cancel()


__all__ = ["state_source_clash", "wait_state_source_clash", "ClashWatch"]


class StartHold:
    """Hold the first message of a run (the plant's first State) until ``delay_s`` wall seconds have
    passed since it came and ``topic`` has 1 + ``subscribers`` subscribers, so a recorder matches the
    plant first (a lockstep plant waits for the answer: nothing is lost). ``hold(msg)``: True while
    held (the caller drops it); ``release()`` and ``kick_due()``, from a timer: the held message once
    ready; whether to answer a first message never seen."""

    def __init__(self, node: Node, topic: str, delay_s: float, subscribers: int) -> None:
        self.node, self.topic, self.delay_s, self.subscribers = node, topic, delay_s, subscribers
        self.held: Any = None                 # the held message (the plant's first State)
        self.since: float | None = None
        self.passed = False
        self.t0, self.kicks = time.monotonic(), 0

    def ready(self) -> bool:
        waited = time.monotonic() - self.since if self.since is not None else 0.0
        return (self.delay_s <= 0 and self.subscribers <= 0) or (
            waited >= self.delay_s and self.node.count_subscribers(self.topic) >= 1 + self.subscribers)

    def hold(self, msg: Any) -> bool:
        if self.passed or (self.held is None and self.ready()):
            self.passed = True
            return False
        if self.held is None:
            self.held, self.since = msg, time.monotonic()
        return True

    def release(self) -> Any:
        if self.held is None or not self.ready():
            return None
        msg, self.held, self.passed = self.held, None, True
        return msg

    def kick_due(self) -> bool:
        """Nothing came 1, 2, 3 ... s after the start: once per second, True. Discovery race: a lockstep
        plant published its first State before our subscription matched and waits for its answer (the
        caller answers sample 0 with zero)."""
        if self.passed or self.held is not None or time.monotonic() - self.t0 <= 1.0 + self.kicks:
            return False
        self.kicks += 1
        return True


class StartGate:
    """The start of a State source (the plant): refused at once when another State publisher is on the
    domain as it is built (ValueError, "<who>: ..."); later, ``open(readers)`` is True once discovery
    has had ``clash_wait_s`` with no other source and ``pub`` has ``readers`` subscribers; a source
    found meanwhile: one fatal line, ``clashed`` (the node exits 2)."""

    def __init__(self, node: Node, pub: Publisher, who: str, clash_wait_s: float) -> None:
        clash = state_source_clash(node, pub.topic_name)
        if clash:
            raise ValueError(f"{who}: {clash}")
        self.node, self.pub, self.clashed = node, pub, False
        self.clear_wall = time.monotonic() + clash_wait_s

    def open(self, readers: int, also: bool = True) -> bool:
        clash = state_source_clash(self.node, self.pub.topic_name)
        if clash:
            self.node.get_logger().fatal(clash)
            self.clashed = True
            return False
        return also and time.monotonic() >= self.clear_wall and self.pub.get_subscription_count() >= readers
