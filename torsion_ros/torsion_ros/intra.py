"""Intra-process delivery: the nodes of one process hand their messages to each other in memory.

rclcpp's ``IntraProcessManager`` in the form the bench's hot loop needs (``torsion_ros.loop``):

- one manager per process (``IntraProcess``, built by ``torsion_ros.runner`` for its nodes);
  every publisher and subscription of a node with ``use_intra_process_comms`` (a read-only
  parameter, default true) registers with it, matched by topic (fully qualified name) and type;
- ``publish(msg)`` on a registered publisher hands the message to every local subscription of
  its topic (no serialization): a copy (``copier``) shared by them all, as rclcpp's shared
  pointer to a const message, so the publisher may reuse and change its own object afterwards;
  the hot loop delivers it from the subscription's queue in its data-flow order;
- DDS still carries the topic to readers outside the process (another process's recorder,
  ``ros2 topic echo``, Foxglove), and only while one is matched: the publisher's matched
  readers (``get_subscription_count``, an rmw call of ~0.3 us, asked at every publish, so a
  reader that has just matched gets the next message) minus the local subscriptions it
  delivers to in memory (DDS matches those too: within one participant at once, on creation);
- only where it cannot change what a reader gets: both ends volatile and keep-last (a
  transient-local or keep-all end keeps going through DDS), QoS compatible as DDS would match
  them (a best-effort writer does not serve a reliable reader); a subscription's queue is
  keep-last with the subscription's depth, as its DDS history would be;
- a local subscription also gets the DDS copy of what a local publisher writes for an outside
  reader. rclcpp drops it by the publisher's GID; rclpy's message info has none, so a
  subscription is served in memory only while every publisher DDS matched with it is a local
  one that delivers to it in memory: it then drops every DDS sample (checked at each take: a
  writer from another process appearing switches the subscription to DDS for good, and the
  local publishers then write to DDS for it). The one sample that can be delivered twice: one
  a local publisher wrote to DDS for an outside reader in the instant an outside writer on the
  same topic matched the subscription.

Raw subscriptions (the recorder's) get the message serialized once (``serialize_message``),
when the loop reaches them: after the pass's other callbacks, off the State-Command path.
"""
from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable, Iterable
from typing import Any

from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy

PARAMETER = "use_intra_process_comms"


# --- copies -----------------------------------------------------------------------------------
_COPIERS: dict[type, Callable[[Any], Any]] = {}


def _slot_copy(expr: str, slot_type: Any, env: dict[str, Any]) -> str:
    """Python source copying ``expr`` of a rosidl slot type (rosidl_parser.definition)."""
    from rosidl_parser import definition as d
    if isinstance(slot_type, d.NamespacedType):
        cls = _message_class(slot_type)
        key = f"_c{len(env)}"
        env[key] = copier(cls)
        return f"{key}({expr})"
    if isinstance(slot_type, d.AbstractNestedType):
        inner = slot_type.value_type
        if isinstance(inner, d.NamespacedType):
            return f"[{_slot_copy('x', inner, env)} for x in {expr}]"
        if isinstance(slot_type, d.Array) and isinstance(inner, d.BasicType) and inner.typename not in (
                "boolean", "octet", "char", "wchar"):
            return f"{expr}.copy()"              # numpy array
        if isinstance(inner, d.BasicType):
            return f"{expr}[:]"                  # array.array, or a list (bool, byte)
        return f"list({expr})"                   # strings: immutable items
    return expr                                  # int, float, bool, str: immutable


def _message_class(t: Any) -> type:
    import importlib
    cls: type = getattr(importlib.import_module(".".join(t.namespaces)), t.name)
    return cls


def copier(cls: type) -> Callable[[Any], Any]:
    """A function returning an independent copy of a ``cls`` message (a rosidl Python class): one
    statement per slot, compiled once per class; nested messages and arrays copied, immutable values
    shared (as fast as building the message anew, and ~10x faster than ``copy.deepcopy``)."""
    f = _COPIERS.get(cls)
    if f is not None:
        return f
    fields = list(cls.get_fields_and_field_types())   # type: ignore[attr-defined]
    env: dict[str, Any] = {"_new": cls.__new__, "_cls": cls}
    lines = ["def copy_msg(m):", "    o = _new(_cls)"]
    for name, t in zip(fields, cls.SLOT_TYPES):        # type: ignore[attr-defined]
        lines.append(f"    o._{name} = {_slot_copy(f'm._{name}', t, env)}")
    if "_check_fields" in cls.__slots__:               # type: ignore[attr-defined]
        lines.append("    o._check_fields = m._check_fields")
    lines.append("    return o")
    exec("\n".join(lines), env)                        # noqa: S102 - generated from the message's own slot types
    made: Callable[[Any], Any] = env["copy_msg"]
    _COPIERS[cls] = made
    return made


# --- QoS --------------------------------------------------------------------------------------
def _eligible(qos: Any) -> bool:
    return bool(qos.durability != DurabilityPolicy.TRANSIENT_LOCAL and qos.history != HistoryPolicy.KEEP_ALL)


def _compatible(pub_qos: Any, sub_qos: Any) -> bool:
    """Would DDS match them (requested-offered reliability and durability)?"""
    if sub_qos.reliability == ReliabilityPolicy.RELIABLE and pub_qos.reliability == ReliabilityPolicy.BEST_EFFORT:
        return False
    return not (sub_qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
                and pub_qos.durability == DurabilityPolicy.VOLATILE)


class LocalSub:
    """A registered subscription: its in-memory queue and whether it is served from it."""

    __slots__ = ("sub", "topic", "type", "raw", "eligible", "queue", "intra", "local_pubs", "qos", "dds_idle")

    def __init__(self, sub: Any) -> None:
        self.sub, self.topic, self.type, self.raw = sub, sub.topic_name, sub.msg_type, bool(sub.raw)
        self.qos = sub.qos_profile
        self.eligible = _eligible(self.qos)
        self.queue: deque[tuple[Any, int]] = deque(maxlen=max(1, int(self.qos.depth)))
        self.intra = False               # served in memory (drops DDS samples)
        self.local_pubs = 0              # local publishers DDS matches with it
        self.dds_idle = False            # served in memory, no publisher outside: the loop does not poll DDS

    def check_idle(self) -> None:
        """Whether the loop may leave its DDS reader unpolled (every executor turn): served in memory
        and every matched writer local, so DDS holds nothing for it but those writers' copies (which
        are dropped when it is polled again, as ``dds_sample_is_local`` says)."""
        self.dds_idle = self.intra and self.sub.get_publisher_count() <= self.local_pubs

    def dds_sample_is_local(self) -> bool:
        """A DDS sample was taken while served in memory: True if it can only be a local publisher's
        copy (every matched writer is local); else the subscription goes over to DDS."""
        if self.sub.get_publisher_count() <= self.local_pubs:
            return True
        self.intra = False
        return False


def _nothing() -> None:
    pass


class LocalPub:
    """A registered publisher: the local subscriptions it hands its messages to."""

    __slots__ = ("pub", "topic", "type", "publish_dds", "targets", "others", "local_readers", "copy", "n_intra",
                 "n_dds", "_count", "wake")

    def __init__(self, pub: Any, publish_dds: Callable[[Any], None]) -> None:
        self.pub, self.topic, self.type = pub, pub.topic_name, pub.msg_type
        self.publish_dds = publish_dds
        self.targets: list[LocalSub] = []    # served in memory by this publisher
        self.others: list[LocalSub] = []     # local, DDS matched, not served in memory: need the DDS write
        self.local_readers = 0
        self.copy = copier(self.type)
        self.n_intra = self.n_dds = 0
        self._count = pub.handle.get_subscription_count
        self.wake: Callable[[], None] = _nothing       # the loop's: wakes its wait when called off its thread

    def publish(self, msg: Any) -> None:
        targets = self.targets
        if targets:
            if any(not s.intra for s in targets):      # a subscription went over to DDS
                self.others = self.others + [s for s in targets if not s.intra]
                self.targets = targets = [s for s in targets if s.intra]
            if type(msg) is bytes:
                from rclpy.serialization import deserialize_message
                m: Any = deserialize_message(msg, self.type)
            elif type(msg) is self.type:
                m = self.copy(msg)
            else:
                self.publish_dds(msg)                   # rclpy's own TypeError for a wrong message type
                return
            t = time.time_ns()
            for s in targets:
                s.queue.append((m, t))
            self.n_intra += 1
            self.wake()
        if self._count() > self.local_readers or self.others:
            self.publish_dds(msg)
            self.n_dds += 1


class IntraProcess:
    """The process's registry (see the module docstring). ``register(nodes)`` (again after a node
    created new publishers or subscriptions) wires them; ``local(sub)`` is the loop's view."""

    def __init__(self) -> None:
        self.pubs: dict[int, LocalPub] = {}
        self.subs: dict[int, LocalSub] = {}
        self._wake: Callable[[], None] = _nothing

    @property
    def wake(self) -> Callable[[], None]:
        return self._wake

    @wake.setter
    def wake(self, fn: Callable[[], None]) -> None:
        """What a publish from another thread than the loop's calls (the loop's guard condition)."""
        self._wake = fn
        for p in self.pubs.values():
            p.wake = fn

    @staticmethod
    def enabled(node: Any) -> bool:
        """The node's ``use_intra_process_comms`` (default true). It is read from the node's overrides,
        not declared: a declaration would reach the node's own set-parameters check (the controllers
        refuse every name but theirs), and it cannot change at run time anyway.

        Raises:
            ValueError: the override is not a bool (one line, the node named).
        """
        ov = (getattr(node, "_parameter_overrides", None) or {}).get(PARAMETER)
        if ov is None:
            return True
        if not isinstance(ov.value, bool):
            raise ValueError(f"parameter '{PARAMETER}' of node {node.get_name()} must be a bool, got {ov.value!r}")
        return bool(ov.value)

    def register(self, nodes: Iterable[Any]) -> list[LocalSub]:
        """Register the publishers and subscriptions of ``nodes`` not registered yet, then pair them.
        Returns the subscriptions registered now: what their DDS history holds predates this (no local
        publisher handed it over in memory), so the loop takes it as it is before serving them."""
        changed = False
        new: list[LocalSub] = []
        for n in nodes:
            if not self.enabled(n):
                continue
            for p in n.publishers:
                if id(p) not in self.pubs and p.topic_name != "/rosout" and p.topic_name != "/parameter_events":
                    lp = LocalPub(p, p.publish)
                    lp.wake = self._wake
                    self.pubs[id(p)] = lp
                    p.publish = lp.publish             # the node's calls now go through the manager
                    changed = True
            for s in n.subscriptions:
                if id(s) not in self.subs:
                    self.subs[id(s)] = ls = LocalSub(s)
                    new.append(ls)
                    changed = True
        if changed:
            self._pair()
        return new

    def _pair(self) -> None:
        subs_by_topic: dict[str, list[LocalSub]] = {}
        for s in self.subs.values():
            subs_by_topic.setdefault(s.topic, []).append(s)
            s.local_pubs = 0
        pubs = list(self.pubs.values())
        blocked: set[int] = set()          # subscriptions a local DDS-only publisher writes to
        for p in pubs:
            for s in subs_by_topic.get(p.topic, ()):
                if s.type is p.type and _compatible(p.pub.qos_profile, s.qos):
                    s.local_pubs += 1
                    if not (_eligible(p.pub.qos_profile) and s.eligible):
                        blocked.add(id(s))
        for s in self.subs.values():
            s.intra = s.eligible and id(s) not in blocked and s.sub.get_publisher_count() <= s.local_pubs
            s.dds_idle = False               # polled until the loop's next check
        for p in pubs:
            local = [s for s in subs_by_topic.get(p.topic, ())
                     if s.type is p.type and _compatible(p.pub.qos_profile, s.qos)]
            p.local_readers = len(local)
            p.targets = [s for s in local if s.intra and _eligible(p.pub.qos_profile)]
            p.others = [s for s in local if s not in p.targets]

    def local(self, sub: Any) -> LocalSub | None:
        return self.subs.get(id(sub))

    def stats(self) -> dict[str, int]:
        """Messages handed over in memory, written to DDS (by the registered publishers) and of those
        the ones on volatile keep-last topics (for a reader outside the process, or one not served in memory)."""
        pubs = self.pubs.values()
        return {"intra_messages": sum(p.n_intra for p in pubs), "dds_messages": sum(p.n_dds for p in pubs),
                "dds_volatile_messages": sum(p.n_dds for p in pubs if _eligible(p.pub.qos_profile))}
