"""Stop signals, from an executable's first instant on.

SIGINT and SIGTERM ask for a clean stop: the first sets a flag that the node loop
(``torsion_ros.runner``) and what waits inside a node (``stop_requested()``) look at; a second
raises KeyboardInterrupt, for what does not look. rclpy's own handler is not used (see runner).

The executables install the handlers before they import anything heavy (``launch``, the
console scripts' entry: setup.py points each executable at its package's ``_main``). A node's
imports (rclpy, numpy, python-control, the core) take 3-4 s on an idle 2-core machine and up
to ~10 s under load; with the handlers installed only when the node loop starts, a signal in
that time was lost when the node ran as a shell's background job (which starts with SIGINT
ignored: a script's ``kill -INT`` did nothing), ended in a KeyboardInterrupt traceback from a
terminal's Ctrl-C, or killed the process (SIGTERM, exit -15). Now a stop during the imports
exits 0 as soon as they are done, building no node.

This module imports nothing but the standard library, and ``torsion_ros`` loads its other
modules only when a name is used, so importing it costs nothing.
"""
from __future__ import annotations

import importlib
import importlib.util
import signal
from collections.abc import Callable
from typing import Any


class _Stop:
    requested = False
    signum: int | None = None


_STOP = _Stop()


def stop_requested() -> bool:
    """True once SIGINT or SIGTERM asked this process to stop."""
    return _STOP.requested


def _on_signal(signum: int, frame: Any) -> None:
    again = _STOP.requested
    _STOP.requested, _STOP.signum = True, signum
    if again:
        raise KeyboardInterrupt


def install_signal_handlers() -> None:
    """SIGINT and SIGTERM ask for a clean stop; a stop asked for before (during the imports) stays asked."""
    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)


def launch(module: str) -> int:
    """An executable's main: handlers first, then import ``module`` and run its ``main()``."""
    install_signal_handlers()
    try:
        main = importlib.import_module(module).main
    except KeyboardInterrupt:      # a second signal while importing
        return 0
    if _STOP.requested:            # stopped while importing: nothing built, nothing to close
        return 0
    return int(main() or 0)


def entries(package: str) -> Callable[[str], Callable[[], int]]:
    """A package's ``_main`` module ``__getattr__``: ``<package>._main:<module>`` is ``launch("<package>.<module>")``."""
    def entry(name: str) -> Callable[[], int]:
        if name.startswith("_") or importlib.util.find_spec(f"{package}.{name}") is None:
            raise AttributeError(f"module '{package}._main' has no attribute {name!r}")
        return lambda: launch(f"{package}.{name}")
    return entry
