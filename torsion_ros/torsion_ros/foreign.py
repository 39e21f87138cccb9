"""Messages a node cannot place (foreign traffic): counted, said once per kind, then summarised at most every few s.

A second run on the same domain, a stale publisher, a command for another sample sequence: a node
that receives such messages keeps its own run and must neither die nor print a line per message.
``Tally(node, topic)``: ``tally.note(kind, text)`` logs the first message of each ``kind`` at once,
with who publishes on ``topic`` (node names and endpoint GIDs from the ROS graph: rclpy does not give
a received message's publisher), then only counts; every ``every_s`` at most one line says how many of
each kind came since. ``counts`` holds the totals.
"""
from __future__ import annotations

import time
from typing import Any

__all__ = ["Tally", "publishers_text"]


def publishers_text(node: Any, topic: str) -> str:
    """'name (gid ab12...), ...' of the publishers on ``topic`` in the graph, or why not."""
    try:
        infos = node.get_publishers_info_by_topic(node.resolve_topic_name(topic))
    except Exception as err:  # noqa: BLE001 - a graph query must not turn a warning into a crash
        return f"unknown ({type(err).__name__})"
    if not infos:
        return "none in the graph"
    parts = []
    for i in infos:
        ns = i.node_namespace.rstrip("/")
        gid = bytes(i.endpoint_gid[:8]).hex() if getattr(i, "endpoint_gid", None) else "?"
        parts.append(f"{ns}/{i.node_name} (gid {gid}...)")
    return ", ".join(parts)


class Tally:
    def __init__(self, node: Any, topic: str, every_s: float = 5.0) -> None:
        self.node, self.topic, self.every_s = node, topic, every_s
        self.counts: dict[str, int] = {}
        self._since: dict[str, int] = {}
        self._last_s = 0.0

    # one call site per severity: rclpy refuses a call site whose severity changes between calls
    def _error(self, msg: str) -> None:
        self.node.get_logger().error(msg)

    def _warning(self, msg: str) -> None:
        self.node.get_logger().warning(msg)

    def note(self, kind: str, text: str, *, level: str = "error") -> None:
        n = self.counts.get(kind, 0) + 1
        self.counts[kind] = n
        log = self._error if level == "error" else self._warning
        if n == 1:
            log(f"{text}; publishers of {self.topic}: {publishers_text(self.node, self.topic)} "
                f"(further '{kind}' messages are counted, summarised every {self.every_s:g} s)")
            self._last_s = time.monotonic()
            return
        self._since[kind] = self._since.get(kind, 0) + 1
        now = time.monotonic()
        if now - self._last_s >= self.every_s:
            self._last_s = now
            log(f"{self.topic}: since the last report " + ", ".join(f"{v} {k}" for k, v in self._since.items())
                + " (totals " + ", ".join(f"{k} {v}" for k, v in self.counts.items()) + ")")
            self._since.clear()
