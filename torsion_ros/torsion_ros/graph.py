"""What the ROS graph says about a topic: another node already driving it.

A plant or a rig driver is the one source of State on its domain: a second one (another run on the
same ROS_DOMAIN_ID) would answer the first run's controller and analyzer with its own samples (the
issue-18 symptom: both runs die after seconds of "stale command" / "command for future sample").
``state_source_clash`` tells, from the graph as this process has discovered it, whether some other
publisher of the topic exists, in a sentence for the node's one-line refusal.
"""
from __future__ import annotations

import os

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
    who = ", ".join(f"{n}" + (f" (x{c})" if c > 1 else "") for n, c in seen.items() if c > 0)
    domain = os.environ.get("ROS_DOMAIN_ID", "0")
    return (f"another node already publishes {name} on ROS_DOMAIN_ID {domain} ({who}): a second plant or rig "
            f"driver would answer that run's nodes with its own samples; refusing to start (give this run a "
            f"ROS_DOMAIN_ID of its own)")


__all__ = ["state_source_clash"]
