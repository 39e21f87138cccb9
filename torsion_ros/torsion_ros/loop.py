"""The hot loop: one single-threaded loop that serves every node of a process.

A lockstep step is one State out and one Command back; rclpy's executor spends more per
wake-up on its own bookkeeping than DDS spends on the transfer. The hot loop serves the
subscriptions on a lockstep path itself, from one rclpy wait set:

1. take what is ready, without blocking, from every hot subscription (each drained until
   empty), calling its callback directly: in one process a callback's publication is
   already in the reader's history (intra-process delivery), so the next node's message
   is taken in the same pass, without a wait;
2. run the periodic work that is due (``Every``: absolute monotonic deadlines, no drift,
   a late tick not repeated to catch up: the free-running plant's clock, the recorder's
   topic discovery);
3. every ``slow_period_s`` let the executor run everything else once without waiting
   (timers, services, parameter services, other subscriptions);
4. only when nothing was taken, wait on the hot subscriptions until one has data, the
   next periodic deadline, or the next slow-path turn (a process with no hot
   subscription waits in the executor instead, so its timers and subscriptions are
   served as rclpy would serve them).

Hot subscriptions are the executor's no more: the loop moves them into a callback group
the executor never waits on, so a message is never taken twice or by the wrong party
(the recorder's raw subscriptions have no executor callback). Callbacks never run
concurrently.
"""
from __future__ import annotations

import time
from typing import Callable, Iterable

from rclpy.callback_groups import CallbackGroup


class Every:
    """``fn()`` every ``period_s`` on absolute deadlines t0 + n period (t0: when the loop starts)."""

    __slots__ = ("period_s", "fn", "next")

    def __init__(self, period_s: float, fn: Callable[[], None]) -> None:
        if not period_s > 0:
            raise ValueError(f"period must be > 0 s, got {period_s!r}")
        self.period_s, self.fn, self.next = float(period_s), fn, None


class Hot:
    """A subscription served by the hot loop with its own callback: ``callback(msg)``, or
    ``callback(msg, info)`` with ``with_info`` (info: rmw message info, e.g.
    ``received_timestamp``, ``source_timestamp``; with a ``raw=True`` subscription msg is the CDR bytes)."""

    __slots__ = ("subscription", "callback", "with_info")

    def __init__(self, subscription, callback: Callable | None = None, *, with_info: bool = False) -> None:
        self.subscription = subscription
        self.callback = callback or subscription.callback
        self.with_info = with_info


class _LoopGroup(CallbackGroup):
    """Callback group of the subscriptions the hot loop serves: never executable by an executor."""

    def can_execute(self, entity) -> bool:
        return False


def _entries(node) -> list[Hot]:
    return [h if isinstance(h, Hot) else Hot(h) for h in getattr(node, "hot_subscriptions", None) or ()]


def _periodic(node) -> list[Every]:
    p = getattr(node, "hot_periodic", None) or ()
    return [p] if isinstance(p, Every) else list(p)


class HotLoop:
    """Serves the hot subscriptions and periodic work of its nodes (see the module docstring).

    A node takes part by its attributes: ``hot_subscriptions`` (Subscription or Hot objects;
    the list may grow while the loop runs, e.g. when the recorder discovers a topic),
    ``hot_periodic`` (Every objects) and ``hot_drained`` (called after every pass's takes
    with the pass's start time, system clock ns). Everything else of the node is the executor's.
    """

    def __init__(self, executor, context, slow_period_s: float = 0.02) -> None:
        self.executor, self.context = executor, context
        self.slow_period_s = float(slow_period_s)
        self.nodes: list = []
        self._group = _LoopGroup()
        self._shape: tuple = ()

    def add(self, node) -> None:
        self.nodes.append(node)

    def _current_shape(self) -> tuple:
        return tuple((len(getattr(n, "hot_subscriptions", None) or ()), id(getattr(n, "hot_periodic", None)))
                     for n in self.nodes)

    def _rebuild(self):
        hot = [h for n in self.nodes for h in _entries(n)]
        for h in hot:
            h.subscription.callback_group = self._group
        subs = [(h.subscription.handle, h.subscription.msg_type, h.subscription.raw, h.callback, h.with_info)
                for h in hot]
        periodic = [e for n in self.nodes for e in _periodic(n)]
        self._drained = [n.hot_drained for n in self.nodes if getattr(n, "hot_drained", None)]
        now = time.monotonic()
        for e in periodic:
            if e.next is None:
                e.next = now + e.period_s
        ws = None
        if subs:
            from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
            ws = _rclpy.WaitSet(len(subs), 0, 0, 0, 0, 0, self.context.handle)
        self._shape = self._current_shape()
        return subs, periodic, ws

    def spin(self, until: Callable[[], bool]) -> None:
        """Run until ``until()`` is true (checked every pass) or the context is shut down."""
        subs, periodic, ws = self._rebuild()
        slow = self.slow_period_s
        slow_ns = int(slow * 1e9)
        next_slow = time.monotonic()
        monotonic, time_ns = time.monotonic, time.time_ns
        context = self.context
        while not until():
            took = False
            drained = self._drained
            wake_ns = time_ns() if drained else 0
            for h, mtype, raw, cb, with_info in subs:
                while True:
                    with h:
                        r = h.take_message(mtype, raw)
                    if r is None:
                        break
                    took = True
                    if with_info:
                        cb(r[0], r[1])
                    else:
                        cb(r[0])
            for f in drained:
                f(wake_ns)
            now = monotonic()
            wait_ns = slow_ns
            for e in periodic:
                if now >= e.next:
                    e.fn()
                    e.next += e.period_s
                    if e.next < now:          # overran by more than a period: skip, do not burst
                        e.next = now + e.period_s
                    took = True               # look again before waiting: the tick may have published
                else:
                    wait_ns = min(wait_ns, int((e.next - now) * 1e9))
            if now >= next_slow:
                self.executor.spin_once(timeout_sec=0)
                next_slow = now + slow
                if self._current_shape() != self._shape:
                    subs, periodic, ws = self._rebuild()
                    took = True
            if took:
                continue
            if ws is None:                    # nothing hot: the executor waits (its timers stay on time)
                self.executor.spin_once(timeout_sec=wait_ns * 1e-9)
                next_slow = monotonic() + slow
                continue
            ws.clear_entities()
            for h, _, _, _, _ in subs:
                ws.add_subscription(h)
            try:
                ws.wait(wait_ns)
            except Exception:  # noqa: BLE001 - rclpy raises RCLError once the context is shut down
                if not context.ok():
                    return
                raise


def spin_hot(node, executor, subscriptions: Iterable | None = None, *, until: Callable[[], bool] | None = None,
             slow_period_s: float = 0.02) -> None:
    """One node on a HotLoop (``subscriptions`` replaces its ``hot_subscriptions`` when given)."""
    if subscriptions is not None:
        node.hot_subscriptions = list(subscriptions)
    loop = HotLoop(executor, node.context, slow_period_s)
    loop.add(node)
    loop.spin(until or (lambda: getattr(node, "done", False) or not node.context.ok()))
