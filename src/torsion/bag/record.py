"""What the recorder node does, without ROS: choose topics and QoS, write raw CDR in log-time order.

The node (``torsion_control/recorder.py``) discovers topics, asks
:meth:`Recorder.wants` whether to record one and :meth:`Recorder.subscription_qos`
how to subscribe (rosbag2's adaptation: reliable only if every publisher is
reliable, transient-local only if every one is), then hands each taken
message to :meth:`Recorder.record` with its receive time (the log time) and
the DDS source timestamp (the publish time, as rosbag2 Jazzy's recorder
writes it), and after each wake-up of its wait set, once every ready
subscription is drained, calls :meth:`Recorder.drained` with the time the wait
returned.

Order: the node drains one subscription after the other, so a topic drained
later holds messages received before the last ones of the topic drained
first; written as taken, log times would jump back between topics by as much
as the recorder lagged (hundreds of ms under load). The writer holds the
messages (``BagWriter(order_window_s=...)``) and :meth:`drained` releases, in
log-time order, every message received more than ``hold_s`` before the wait
returned: every subscription that had data then has been drained since, so
nothing older can still come (``hold_s`` covers the time DDS takes from
stamping a sample to offering it). ``order_window_s`` bounds what is held
if ``drained`` is not called.
"""
from __future__ import annotations

import re
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from . import metadata as md
from .errors import BagError, BagTypeError, BagWriteError
from .msgdefs import MessageTypes, normalize
from .writer import BagWriter


@dataclass
class SubscriptionQos:
    """How to subscribe (plain values; the node builds an rclpy QoSProfile from them)."""
    reliable: bool
    transient_local: bool
    depth: int


@dataclass
class RecorderStats:
    messages: int = 0          # written to the bag (not counting those held for ordering)
    bytes: int = 0             # received
    per_topic: dict[str, int] = field(default_factory=dict)   # written
    late: int = 0              # written after a message with a later log time (order not kept)
    skipped_types: dict[str, str] = field(default_factory=dict)  # topic -> why


class Recorder:
    """Decides what to record and writes it through a :class:`BagWriter`.

    Args:
        path: the bag folder to create.
        topics: topic names to record (absolute or relative: compared after a leading '/'
            is added); empty = all discovered topics. ``name:pkg/msg/Type`` also gives the
            type, so the node subscribes at once instead of waiting to discover a publisher
            (nothing published before discovery is then missed).
        exclude: regular expression of topic names never recorded ('' = none).
        depth: subscription history depth (keep-last); large, so bursts are not dropped.
        hold_s: what :meth:`drained` keeps back from the wait's return time, s (module docstring).
        order_window_s: the writer's order window, s: the most a message is held without ``drained``.
        writer_options: passed to :class:`BagWriter` (chunk_size, compression, max_file_size, ...).
    """

    def __init__(self, path: str, topics: Sequence[str] = (), exclude: str = "", depth: int = 10000,
                 types: MessageTypes | None = None, hold_s: float = 0.05, order_window_s: float = 1.0,
                 **writer_options: Any) -> None:
        if depth <= 0:
            raise BagError(f"depth must be > 0, got {depth}")
        self.topics: set[str] = set()
        #: topics given with their type: subscribe at once
        self.typed: dict[str, str] = {}
        for t in topics:
            if not t:
                continue
            name, _, msgtype = t.partition(":")
            self.topics.add(self.absolute(name))
            if msgtype:
                self.typed[self.absolute(name)] = normalize(msgtype)
        try:
            self.exclude = re.compile(exclude) if exclude else None
        except re.error as err:
            raise BagError(f"exclude {exclude!r} is not a regular expression: {err}") from err
        self.depth = int(depth)
        self.types = types or MessageTypes()
        for msgtype in self.typed.values():
            self.types.ensure(msgtype)
        if not 0 <= hold_s <= order_window_s:
            raise BagError(f"hold_s ({hold_s}) must be within 0..order_window_s ({order_window_s})")
        self.hold_ns = int(hold_s * 1e9)
        self.writer = BagWriter(path, types=self.types, order_window_s=order_window_s, **writer_options)
        self.stats = RecorderStats()
        self.error: BagWriteError | None = None

    @staticmethod
    def absolute(name: str) -> str:
        return name if name.startswith("/") else "/" + name

    def wants(self, name: str, msgtypes: Sequence[str]) -> str | None:
        """The type to record ``name`` as, or None (not selected, excluded, already recording, unknown type)."""
        name = self.absolute(name)
        if self.writer.has_topic(name) or name in self.stats.skipped_types:
            return None
        if self.topics and name not in self.topics:
            return None
        if self.exclude is not None and self.exclude.search(name):
            return None
        if len(msgtypes) != 1:
            self.stats.skipped_types[name] = f"topic has {len(msgtypes)} types {list(msgtypes)}"
            return None
        try:
            return self.types.ensure(msgtypes[0])
        except BagTypeError as err:
            self.stats.skipped_types[name] = str(err)
            return None

    def subscription_qos(self, offered: Sequence[Any]) -> SubscriptionQos:
        """rosbag2's QoS adaptation from the publishers' offered profiles."""
        profiles = [md.to_qos(p) for p in offered]
        reliable = bool(profiles) and all(p.reliability.name == "RELIABLE" for p in profiles)
        transient = bool(profiles) and all(p.durability.name == "TRANSIENT_LOCAL" for p in profiles)
        return SubscriptionQos(reliable if profiles else True, transient, self.depth)

    def add_topic(self, name: str, msgtype: str, offered: Sequence[Any]) -> None:
        """Start recording ``name``; ``offered`` are the publishers' QoS profiles (stored in the bag)."""
        name = self.absolute(name)
        msgtype = normalize(msgtype)
        self.writer.add_topic(name, msgtype, qos=list(offered) if offered else None)
        self.stats.per_topic.setdefault(name, 0)

    def record(self, name: str, cdr: bytes, receive_time_ns: int, source_time_ns: int = 0) -> None:
        """Take one message: log time = receive time; publish time = the DDS source timestamp (as
        rosbag2 writes it; the receive time where the middleware gives none). The header stamp, if the
        type has one, stays in the message.

        Raises:
            BagWriteError: the disk is full (the bag is then closed; what was written is kept).
        """
        if not receive_time_ns:
            receive_time_ns = time.time_ns()
        self._do(self.writer.write, name, receive_time_ns, cdr, source_time_ns or receive_time_ns)
        self.stats.bytes += len(cdr)

    def drained(self, wait_returned_ns: int) -> None:
        """Every subscription ready when the wait returned (system clock, ns) has been drained: write
        what was received up to ``hold_s`` before (in log-time order).

        Raises:
            BagWriteError: the disk is full.
        """
        self._do(self.writer.release, int(wait_returned_ns) - self.hold_ns)
        self._count()

    def _do(self, fn: Callable[..., object], *args: Any) -> None:
        try:
            fn(*args)
        except BagWriteError as err:
            self.error = err
            self._count()
            raise

    def _count(self) -> None:
        w = self.writer
        self.stats.messages = w.message_count
        self.stats.per_topic.update(w.counts())
        self.stats.late = w.late_messages

    def close(self) -> None:
        if self.error is None:
            self.writer.close()
        self._count()


__all__ = ["Recorder", "RecorderStats", "SubscriptionQos"]
