"""The hot loop: one single-threaded loop that serves every node of a process.

A lockstep step is one State out and one Command back; rclpy's executor spends more per
wake-up on its own bookkeeping than DDS spends on the transfer. The hot loop serves the
nodes' subscriptions itself, from one rclpy wait set:

1. take what is ready, without blocking, from every subscription (each drained until
   empty), calling its callback directly, then what the process's own publishers handed it
   in memory (``torsion_ros.intra``: a publication of a callback is in the next reader's
   queue at once, so the next node's message is taken in the same pass, without a wait;
   raw subscriptions, the recorder's, get theirs serialized after the pass's other
   callbacks); then tell the nodes that asked
   (``hot_drained(wake_ns)``: every subscription that had data at ``wake_ns``, the
   system-clock time the pass began, has been drained since; the recorder writes in
   log-time order by it);
2. run the periodic work that is due (``Every``: absolute monotonic deadlines, no drift,
   a late tick not repeated to catch up: the free-running plant's clock, the recorder's
   topic discovery);
3. when a timer of a node is due, and at least every ``slow_period_s``, let the executor
   run what it has (timers, services such as the parameter services, guard conditions); with
   periodic work, only where the turn fits before the next deadline (right after a tick), so
   an executor turn (0.1-1 ms in rclpy) or a collection does not delay a tick;
4. only when nothing was taken, wait on the subscriptions until one has data, the next
   periodic deadline, the next timer or the next executor turn (a process with no
   subscription waits in the executor instead).

Every subscription of a node is the loop's: the ones it lists in ``hot_subscriptions``
(a ``Hot`` entry may give its own callback, e.g. the recorder's raw ones with their
message info), first and in that order, then all the others with their own callbacks
(``/clock`` of a ``use_sim_time`` node, the rig driver's commands). The loop moves them
into a callback group the executor never waits on, so a message is taken by exactly one
party. Callbacks never run concurrently.

Garbage collection: Python's automatic collector runs whenever allocations outnumber
deallocations by a threshold, i.e. every few hundred messages in a fast loop, and each
run walks every tracked object (numpy, scipy, rclpy: hundreds of thousands). The loop
instead collects once, freezes what exists (``gc.freeze``: the objects built before the
run are never walked again), turns the automatic collector off and runs a full
collection of what the run itself created every ``gc_period_s`` (1 s) in the slow path;
reference counting frees everything that is not a cycle at once, as always. ``stats()``
gives the collections, their longest pause and what they found; ``TORSION_GC=auto``
keeps Python's own policy (for comparison).
"""
from __future__ import annotations

import gc
import os
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING, Any

from rclpy.callback_groups import CallbackGroup
from rclpy.node import Node
from rclpy.subscription import Subscription

from torsion.sched import ask_fifo

if TYPE_CHECKING:
    from rclpy.executors import Executor

    from torsion_ros.intra import IntraProcess, LocalSub

#: what the loop takes from one subscription: (handle, message type, raw, callback, with_info, its LocalSub)
_Sub = tuple[Any, Any, bool, Callable[..., None], bool, "LocalSub | None"]


class Every:
    """``fn()`` every ``period_s`` on absolute deadlines t0 + first_s + n period (t0: when the loop
    starts; ``first_s`` the first call's delay, default one period)."""

    __slots__ = ("period_s", "fn", "next", "armed", "first_s")

    def __init__(self, period_s: float, fn: Callable[[], None], first_s: float | None = None) -> None:
        if not period_s > 0:
            raise ValueError(f"period must be > 0 s, got {period_s!r}")
        self.period_s, self.fn = float(period_s), fn
        self.next, self.armed = 0.0, False        # the first deadline: set by the loop that first serves it
        self.first_s = self.period_s if first_s is None else float(first_s)


def _deliver(queue: deque[tuple[Any, int]], cb: Callable[..., None], with_info: bool, to_cdr: bool) -> None:
    """Hand a subscription the messages queued for it in memory (``torsion_ros.intra``), in order;
    a raw subscription (``to_cdr``) gets each one serialized (``torsion_ros.cdr``), with the publish
    time as its receive and source timestamps."""
    pop = queue.popleft
    if to_cdr:
        from torsion_ros.cdr import serialize
    while queue:
        m, t = pop()
        if to_cdr:
            m = serialize(m)
        if with_info:
            cb(m, {"source_timestamp": t, "received_timestamp": t})
        else:
            cb(m)


def _take(h: Any, mtype: Any, raw: bool) -> Any:
    with h:
        return h.take_message(mtype, raw)


class TickThread:
    """``fn()`` every ``period_s`` on absolute deadlines in a thread of its own, for a free-running
    clock that must not wait behind the loop's other work (an executor turn, a recorder's batch, a
    collection: 0.2-1 ms each on a loaded machine, measured), only behind the GIL.

    A node offers one as ``hot_ticker``; the loop starts it when it starts spinning and stops it
    at the end. The thread asks for SCHED_FIFO at ``priority`` (> 0; the loop thread itself gets
    one less, so a tick preempts it), sleeps to each deadline (``time.sleep``: clock_nanosleep on
    the monotonic clock), and a tick more than a period late is skipped, not bursted. While it runs
    the interpreter's GIL switch interval is ``switch_interval_s`` (CPython's default, 5 ms, is how
    long the loop thread may keep the GIL from a tick that is due; a shorter one costs only while a
    tick waits for the GIL), and the loop's garbage collections run in this thread right after a
    tick, where the next deadline leaves room for one. Measured (composed 1 kHz plant, controller
    and recorder, SCHED_FIFO, load 12-15 on 2 cores, 5 s each): ticks from the loop p99 808 us;
    from this thread p99 283 us at a 500 us switch interval, 213 us at 100 us, 126 us at 20 us.
    """

    def __init__(self, period_s: float, fn: Callable[[], None], *, priority: int = 0,
                 switch_interval_s: float = 2e-5) -> None:
        if not period_s > 0:
            raise ValueError(f"period must be > 0 s, got {period_s!r}")
        self.period_s, self.fn, self.priority = float(period_s), fn, int(priority)
        self.switch_interval_s = float(switch_interval_s)
        self.scheduling = "normal scheduling (priority 0)"
        self.collect: Callable[[], None] | None = None     # set by the loop: one collection, timed
        self.gc_due = False
        self.gc_s = 1e-3                                     # what a collection takes, s: learnt
        self._stop = False
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        import sys
        self._switch = sys.getswitchinterval()
        sys.setswitchinterval(self.switch_interval_s)
        if self.priority > 1:
            ask_fifo(self.priority - 1)                # the loop thread: below the ticks
        self._thread = thread = threading.Thread(target=self._run, name="tick", daemon=True)
        thread.start()

    def stop(self) -> None:
        import sys
        self._stop = True
        if self._thread is not None:
            self._thread.join(5.0)
        sys.setswitchinterval(getattr(self, "_switch", 5e-3))

    def _run(self) -> None:
        self.scheduling = ask_fifo(self.priority)[1]
        monotonic, sleep, period = time.monotonic, time.sleep, self.period_s
        nxt = monotonic() + period
        while not self._stop:
            left = nxt - monotonic()
            if left > 0:
                sleep(left)
            self.fn()
            nxt += period
            now = monotonic()
            if nxt < now:                        # overran by more than a period: skip, do not burst
                nxt = now + period
            if self.gc_due and self.collect is not None and nxt - now > 2.0 * self.gc_s:
                self.gc_due = False
                t = monotonic()
                self.collect()
                self.gc_s = max(0.9 * self.gc_s, monotonic() - t)


def every_period(node: Node, period_s: float, fn: Callable[[], None], priority: int = 0) -> tuple[TickThread | None, str]:
    """Call ``fn`` every ``period_s`` for ``node``: from a TickThread (absolute deadlines, SCHED_FIFO at
    ``priority``; the default when priority > 0) or from the hot loop (``Every``; the default
    otherwise); ``TORSION_TICK=thread|loop`` chooses, ``TORSION_HOT_LOOP=0`` makes it an rclpy timer.
    Returns (the TickThread, None without one; how it ticks)."""
    how = "rclpy timer" if os.environ.get("TORSION_HOT_LOOP", "1") == "0" else \
        os.environ.get("TORSION_TICK", "thread" if priority > 0 else "loop")
    if how == "rclpy timer":
        node.create_timer(period_s, fn)
    elif how == "loop":
        # the node's hot-loop attributes (HotLoop's docstring) are its own, not Node's: set on it here
        node.hot_periodic = [*(getattr(node, "hot_periodic", None) or ()), Every(period_s, fn)]  # type: ignore[attr-defined]
    else:
        ticker = node.hot_ticker = TickThread(period_s, fn, priority=priority)  # type: ignore[attr-defined]
        return ticker, how
    return None, how


class Hot:
    """A subscription served by the hot loop with its own callback: ``callback(msg)``, or
    ``callback(msg, info)`` with ``with_info`` (info: rmw message info, e.g.
    ``received_timestamp``, ``source_timestamp``; with a ``raw=True`` subscription msg is the CDR bytes)."""

    __slots__ = ("subscription", "callback", "with_info")

    def __init__(self, subscription: Subscription, callback: Callable[..., None] | None = None, *,
                 with_info: bool = False) -> None:
        self.subscription = subscription
        self.callback = callback or subscription.callback
        self.with_info = with_info


class _LoopGroup(CallbackGroup):
    """Callback group of the subscriptions the hot loop serves: never executable by an executor."""

    def can_execute(self, entity: Any) -> bool:
        return False


def _entries(node: Node) -> list[Hot]:
    """The node's hot subscriptions first (in order), then every other subscription it has."""
    hot = [h if isinstance(h, Hot) else Hot(h) for h in getattr(node, "hot_subscriptions", None) or ()]
    listed = {id(h.subscription) for h in hot}
    return hot + [Hot(s) for s in node.subscriptions if id(s) not in listed]


def _periodic(node: Node) -> list[Every]:
    p = getattr(node, "hot_periodic", None) or ()
    return [p] if isinstance(p, Every) else list(p)


class HotLoop:
    """Serves the hot subscriptions and periodic work of its nodes (see the module docstring).

    A node takes part by its attributes: ``hot_subscriptions`` (Subscription or Hot objects;
    the list may grow while the loop runs, e.g. when the recorder discovers a topic),
    ``hot_periodic`` (Every objects) and ``hot_drained`` (called after every pass's takes
    with the pass's start time, system clock ns). Everything else of the node is the executor's.
    """

    def __init__(self, executor: Executor, context: Any, slow_period_s: float = 0.02, gc_period_s: float = 1.0,
                 intra: IntraProcess | None = None) -> None:
        self.executor, self.context = executor, context
        self.intra = intra                 # torsion_ros.intra.IntraProcess, or None: DDS only
        self.slow_period_s = float(slow_period_s)
        self.gc_period_s = float(gc_period_s)
        self.manage_gc = os.environ.get("TORSION_GC", "loop") != "auto"
        self.nodes: list[Node] = []
        self._group = _LoopGroup()
        self._guard: Any = None            # an rcl guard condition (rclpy's C extension: untyped)
        self._tickers: list[TickThread] = []
        self._shape: tuple[Any, ...] = ()
        self._subs: list[_Sub] = []
        self._late: list[tuple[LocalSub, Callable[..., None], bool]] = []
        self._drained: list[Callable[[int], None]] = []
        self.gc_runs, self.gc_max_pause_s, self.gc_total_s, self.gc_found = 0, 0.0, 0.0, 0
        self.passes, self.waits, self.cpu_s, self.wall_s = 0, 0, 0.0, 0.0

    def add(self, node: Node) -> None:
        """Serve ``node`` too (also while the loop runs: it is taken in at the next executor turn).
        A node with a ``hot_loop`` attribute is told the loop (the container's manager loads nodes)."""
        self.nodes.append(node)
        if hasattr(node, "hot_loop"):
            node.hot_loop = self
        self._shape = ()

    def remove(self, node: Node) -> None:
        """Stop serving ``node`` (from an executor turn: its subscriptions are let go before the next take)."""
        self.nodes.remove(node)
        self._shape = ()

    def _current_shape(self) -> tuple[Any, ...]:
        return tuple((len(getattr(n, "hot_subscriptions", None) or ()), sum(1 for _ in n.subscriptions),
                      sum(1 for _ in n.publishers), id(getattr(n, "hot_periodic", None))) for n in self.nodes)

    def _timer_wait_ns(self) -> int | None:
        """ns until the first of the nodes' timers is due (<= 0: due), None without timers."""
        due = None
        for n in self.nodes:
            for t in n.timers:
                if t.is_canceled():
                    continue
                left = t.time_until_next_call()
                if left is not None and (due is None or left < due):
                    due = left
        return due

    def _rebuild(self) -> tuple[list[_Sub], list[Every], Any]:
        hot = [h for n in self.nodes for h in _entries(n)]
        for h in hot:
            h.subscription.callback_group = self._group
        intra = self.intra
        fresh = intra.register(self.nodes) if intra is not None else []
        local = [intra.local(h.subscription) if intra is not None else None for h in hot]
        subs: list[_Sub] = [(h.subscription.handle, h.subscription.msg_type, h.subscription.raw, h.callback, h.with_info, ls)
                for h, ls in zip(hot, local)]
        for h, mtype, raw, cb, with_info, ls in subs:   # a new subscription: what DDS brought it so far is its own
            if ls is not None and any(ls is f for f in fresh) and self.context.ok():
                while (r := _take(h, mtype, raw)) is not None:
                    if with_info:
                        cb(r[0], r[1])
                    else:
                        cb(r[0])
        # in-memory deliveries to raw subscriptions (serialized here: the recorder's) come last in a pass
        self._late = [(ls, h.callback, h.with_info) for h, ls in zip(hot, local) if ls is not None and ls.raw]
        self._subs = subs
        periodic = [e for n in self.nodes for e in _periodic(n)]
        self._drained = [d for n in self.nodes if (d := getattr(n, "hot_drained", None))]
        now = time.monotonic()
        for e in periodic:
            if not e.armed:
                e.next, e.armed = now + e.first_s, True
        ws = None
        if subs:
            from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
            ws = _rclpy.WaitSet(len(subs), 1, 0, 0, 0, 0, self.context.handle)
            if self._guard is None:       # a publish from another thread (a TickThread) wakes the wait
                self._guard = guard = _rclpy.GuardCondition(self.context.handle)
                if intra is not None:
                    me = threading.get_ident()

                    def wake() -> None:
                        if threading.get_ident() != me:
                            guard.trigger_guard_condition()
                    intra.wake = wake
        self._shape = self._current_shape()
        return subs, periodic, ws

    def stats(self) -> dict[str, Any]:
        """The run's figures: garbage collections, passes, waits, the loop thread's CPU and wall time."""
        return {"gc_collections": self.gc_runs, "gc_max_pause_ms": self.gc_max_pause_s * 1e3,
                "gc_total_ms": self.gc_total_s * 1e3, "gc_collected": self.gc_found, "passes": self.passes,
                "waits": self.waits, "loop_cpu_s": self.cpu_s, "loop_wall_s": self.wall_s,
                **(self.intra.stats() if self.intra is not None else {})}

    def flush(self) -> None:
        """After the stop: hand what the in-memory queues still hold to their subscriptions once (what
        DDS histories hold at a stop is the nodes' own to take, e.g. the recorder's last messages)."""
        if self.intra is None or not self.context.ok():
            return
        for _, _, raw, cb, with_info, ls in self._subs:
            if ls is not None and ls.queue and not raw:
                _deliver(ls.queue, cb, with_info, False)
        for ls, cb, with_info in self._late:
            if ls.queue:
                _deliver(ls.queue, cb, with_info, True)

    def _collect(self) -> None:
        t = time.perf_counter()
        self.gc_found += gc.collect()
        dt = time.perf_counter() - t
        self.gc_runs += 1
        self.gc_total_s += dt
        self.gc_max_pause_s = max(self.gc_max_pause_s, dt)

    def spin(self, until: Callable[[], bool]) -> None:
        """Run until ``until()`` is true (checked at every executor turn: within ``slow_period_s``)."""
        was_enabled = gc.isenabled()
        if self.manage_gc:
            gc.collect()
            gc.freeze()
            gc.disable()
        cpu0, wall0 = time.thread_time(), time.monotonic()
        tickers = [t for n in self.nodes for t in [getattr(n, "hot_ticker", None)] if t is not None]
        for t in tickers:
            t.collect = self._collect
            t.start()
        self._tickers = tickers
        try:
            self._spin(until)
            self.flush()
        finally:
            for t in tickers:
                t.stop()
            self.cpu_s, self.wall_s = time.thread_time() - cpu0, time.monotonic() - wall0
            if self.manage_gc:
                self._collect()
                gc.unfreeze()
                if was_enabled:
                    gc.enable()

    def _spin(self, until: Callable[[], bool]) -> None:
        subs, periodic, ws = self._rebuild()
        late = self._late
        next_gc = time.monotonic() + self.gc_period_s
        manage_gc = self.manage_gc
        slow = self.slow_period_s
        slow_ns = int(slow * 1e9)
        next_slow = time.monotonic()
        monotonic, time_ns = time.monotonic, time.time_ns
        context = self.context
        passes = waits = 0
        turn_s = 1e-3          # what an executor turn (+ a collection) takes, s: learnt as it runs
        half_period = 0.5 * min((e.period_s for e in periodic), default=1.0)
        try:
            while True:
                passes += 1
                took = False
                drained = self._drained
                wake_ns = time_ns() if drained else 0
                for h, mtype, raw, cb, with_info, ls in subs:  # 1. take what is ready
                    while ls is None or not ls.dds_idle:      # (idle: nothing but local copies on DDS)
                        with h:
                            r = h.take_message(mtype, raw)
                        if r is None:
                            break
                        took = True
                        if ls is not None and ls.intra and ls.dds_sample_is_local():
                            continue                  # a local publisher's DDS copy: delivered in memory
                        if with_info:
                            cb(r[0], r[1])
                        else:
                            cb(r[0])
                    if ls is not None and ls.queue and not raw:
                        took = True
                        _deliver(ls.queue, cb, with_info, False)
                for ls, cb, with_info in late:
                    if ls.queue:
                        took = True
                        _deliver(ls.queue, cb, with_info, True)
                for f in drained:
                    f(wake_ns)
                now = monotonic()
                wait_ns = slow_ns
                for e in periodic:                              # 2. periodic work
                    if now >= e.next:
                        e.fn()
                        e.next += e.period_s
                        if e.next < now:          # overran by more than a period: skip, do not burst
                            e.next = now + e.period_s
                        took = True               # look again before waiting: the tick may have published
                    else:
                        wait_ns = min(wait_ns, int((e.next - now) * 1e9))
                if not took:
                    timer_ns = self._timer_wait_ns()
                    if timer_ns is not None:
                        if timer_ns <= 0:
                            next_slow = min(next_slow, now)   # a timer is due: the executor's turn now
                        else:
                            wait_ns = min(wait_ns, timer_ns)
                if now >= next_slow and until():                # a stop is never held up by the gate below
                    return
                # 3. the executor's turn; with periodic work only where it fits before the next
                # deadline (right after a tick), so it does not delay one: what a turn takes is
                # learnt (counted as at most half the shortest period), and a turn is never more
                # than 5 slow periods late
                if now >= next_slow and (not periodic or now - next_slow > 5 * slow
                                         or min(e.next for e in periodic) - now > min(turn_s, half_period)):
                    t_turn = monotonic()
                    self.executor.spin_once(timeout_sec=0)
                    turn_s = max(0.9 * turn_s, 2.0 * (monotonic() - t_turn))
                    next_slow = now + slow
                    if self._current_shape() != self._shape:
                        subs, periodic, ws = self._rebuild()
                        late = self._late
                        half_period = 0.5 * min((e.period_s for e in periodic), default=1.0)
                        took = True
                    for *_, ls in subs:       # (after the rebuild: a node the turn removed is gone from subs)
                        if ls is not None:
                            ls.check_idle()   # a writer outside the process appeared: poll DDS again
                    if manage_gc and now >= next_gc and self._tickers:
                        for t in self._tickers:      # collected in the tick thread, between ticks
                            t.gc_due = True
                        next_gc = now + self.gc_period_s
                    elif manage_gc and now >= next_gc:
                        t_turn = monotonic()
                        self._collect()
                        turn_s = max(turn_s, 2.0 * (monotonic() - t_turn))
                        next_gc = now + self.gc_period_s
                if took:
                    continue
                waits += 1                                      # 4. nothing was ready: wait
                if ws is None:                    # nothing hot: the executor waits (its timers stay on time)
                    self.executor.spin_once(timeout_sec=wait_ns * 1e-9)
                    if until():
                        return
                    continue
                ws.clear_entities()
                for h, _, _, _, _, ls in subs:
                    if ls is None or not ls.dds_idle:    # (one served in memory is woken by the guard)
                        ws.add_subscription(h)
                ws.add_guard_condition(self._guard)
                try:
                    ws.wait(wait_ns)
                except Exception:  # noqa: BLE001 - rclpy raises RCLError once the context is shut down
                    if not context.ok():
                        return
                    raise
        finally:
            self.passes, self.waits = passes, waits


def spin_hot(node: Node, executor: Executor, subscriptions: Iterable[Subscription | Hot] | None = None, *, until: Callable[[], bool] | None = None,
             slow_period_s: float = 0.02) -> HotLoop:
    """One node on a HotLoop (``subscriptions`` replaces its ``hot_subscriptions`` when given)."""
    if subscriptions is not None:
        node.hot_subscriptions = list(subscriptions)  # type: ignore[attr-defined]  # the loop's attribute, set on the node
    loop = HotLoop(executor, node.context, slow_period_s)
    loop.add(node)
    loop.spin(until or (lambda: getattr(node, "done", False) or not node.context.ok()))
    return loop
