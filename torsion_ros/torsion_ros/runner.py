"""The standard node main: ``run(NodeClass)``.

init -> build -> one hot loop -> clean shutdown, with exit codes a script can rely on:

- 0: done (a node set ``done``), or stopped by SIGINT/SIGTERM: a clean stop is quiet;
- 2: a node's constructor raised ``ValueError`` (a bad parameter): one ``[FATAL]`` line;
- 1: an exception escaped a callback: its traceback once, then ``[FATAL] <node>: <ExceptionClass> in a
  callback: <message>; stopping <the other nodes> (exit 1)`` naming the node whose code raised (the
  innermost frame of the traceback that is one of the nodes' methods); every node's
  ``on_fatal(err)`` (command zero, disable the drive, the plant holds zero) is called, then every node
  is closed as on a clean stop (a recorder closes its bag: readable without repair);
- a node's ``exit_code`` otherwise (e.g. the analyzer's 3 for an aborted sweep).

Signals: rclpy's own SIGINT/SIGTERM handler shuts the context down from another thread,
whenever the signal lands, so a callback that was publishing at that moment dies with
``RCLError: ... context is not valid`` and the node exits 1. Here the process keeps its
context until it has stopped: the first SIGINT or SIGTERM only asks the loop to stop (it
notices within one slow-path period, 20 ms), the nodes' ``close()`` runs with the context
still valid (a recorder drains and closes its bag, the plant waits for its readers'
acknowledgements), then the context is shut down. A signal while the nodes are still being
built stops once the node being built is done (so every node that exists is closed: a recorder's
bag is whole), a second signal stops at once; both exit 0. ``stop_requested()`` tells what waits
inside a constructor or a callback (the analyzer's wait for its subscribers, the player's
playback) to return. The handlers are ``torsion_ros.stop``'s, installed by the executables
before their imports (a signal then stops the process once they are done) and again here.
"""
from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from torsion_ros.intra import IntraProcess
from torsion_ros.loop import HotLoop
from torsion_ros.stop import _STOP, install_signal_handlers, stop_requested

__all__ = ["run", "run_nodes", "stop_requested"]


def _executor(nodes: Sequence[Node], kind: str) -> Executor:
    kind = next((getattr(n, "executor_kind", None) for n in nodes if getattr(n, "executor_kind", None)), None) \
        or os.environ.get("TORSION_EXECUTOR") or kind
    if kind == "events":
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    from rclpy.executors import SingleThreadedExecutor
    return SingleThreadedExecutor()


def run(node_factory: Callable[[], Node], args: list[str] | None = None, *, executor: str = "single") -> int:
    """Standard main of one node (see the module docstring)."""
    return run_nodes([node_factory], args, executor=executor)


def run_nodes(factories: Sequence[Callable[[], Node]], args: list[str] | None = None, *,
              executor: str = "single", until: Callable[[list[Node]], bool] | None = None,
              built: Callable[[list[Node]], None] | None = None,
              finished: Callable[[list[Node], dict[str, Any]], None] | None = None) -> int:
    """Build the nodes in order and serve them all from one hot loop in this process.

    ``until(nodes)`` ends the run (default: every node is ``done``); a stop signal always does.
    ``built(nodes)`` runs once they are all built (may raise ValueError: exit 2);
    ``finished(nodes, loop_stats)`` once the loop has ended, before the nodes are closed.
    """
    install_signal_handlers()
    rclpy.init(args=args if args is not None else sys.argv,
               signal_handler_options=SignalHandlerOptions.NO)
    nodes: list[Node] = []
    code = 0
    try:
        try:
            for make in factories:
                if _STOP.requested:            # stopped while building: close what is built, exit 0
                    break
                nodes.append(make())
            if built is not None:
                built(nodes)
            for n in nodes:
                IntraProcess.enabled(n)          # a non-bool use_intra_process_comms: exit 2
        except ValueError as err:
            print(f"[FATAL] {err}", file=sys.stderr, flush=True)
            return 2
        except KeyboardInterrupt:          # a second signal while building
            return 0
        if _STOP.requested:
            return 0
        ex = _executor(nodes, executor)
        for n in nodes:
            ex.add_node(n)
        ended = until or (lambda ns: all(getattr(n, "done", False) for n in ns))

        def stop() -> bool:
            return _STOP.requested or ended(nodes)
        loop = None
        try:
            if os.environ.get("TORSION_HOT_LOOP", "1") != "0":
                loop = HotLoop(ex, nodes[0].context, intra=IntraProcess())
                for n in nodes:
                    loop.add(n)
                loop.spin(stop)
            else:
                while not stop():
                    ex.spin_once(timeout_sec=0.02)
        except KeyboardInterrupt:
            pass
        except Exception as err:  # a node never dies silently: say why, go safe, exit non-zero
            import traceback
            traceback.print_exc()
            culprit = _culprit(err, nodes)
            others = [n.get_name() for n in nodes if n is not culprit]
            who = culprit.get_name() if culprit is not None else ", ".join(others)
            print(f"[FATAL] {who}: {type(err).__name__} in a callback: {err}"
                  + (f"; stopping {', '.join(others)}" if culprit is not None and others else "")
                  + f" (exit {EXIT_CALLBACK_RAISED})", file=sys.stderr, flush=True)
            for n in nodes:
                safe = getattr(n, "on_fatal", None)
                if safe is not None:
                    try:
                        safe(err)
                    except Exception as err2:  # noqa: BLE001 - going safe must not hide the fault
                        print(f"[FATAL] {n.get_name()}: on_fatal: {err2}", file=sys.stderr, flush=True)
            if loop is not None:   # the safe commands reach the container's own readers (the recorder)
                try:
                    loop.flush()
                except Exception as err2:  # noqa: BLE001 - going safe must not hide the fault
                    print(f"[FATAL] delivering the safe state in the container: {err2}", file=sys.stderr, flush=True)
            return EXIT_CALLBACK_RAISED
        if finished is not None:
            finished(nodes, loop.stats() if loop is not None else {})
        codes = [int(getattr(n, "exit_code", 0) or 0) for n in nodes]
        code = next((c for c in codes if c), 0)
    finally:
        _close(nodes)
        rclpy.try_shutdown()
    return code


#: exit status when an exception escaped a node's callback (the [FATAL] line names the node and the exception)
EXIT_CALLBACK_RAISED = 1


def _culprit(err: BaseException, nodes: Sequence[Node]) -> Node | None:
    """The node whose code raised: the innermost traceback frame whose ``self`` (or a closure's) is one of them."""
    found = None
    tb = err.__traceback__
    while tb is not None:
        me = tb.tb_frame.f_locals.get("self")
        if any(me is n for n in nodes):
            found = me
        tb = tb.tb_next
    return found


def _close(nodes: Sequence[Node]) -> None:
    for n in reversed(nodes):
        try:
            closer = getattr(n, "close", None)
            if closer is not None:
                closer()
        except KeyboardInterrupt:      # a second signal while closing: stop closing this one
            pass
        with contextlib.suppress(KeyboardInterrupt):
            n.destroy_node()
