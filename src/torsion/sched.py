"""The real-time scheduling request, one home: SCHED_FIFO for the calling thread.

The plant node's tick (torsion_ros.TickThread, or its hot loop), the rig driver's serial threads
and the rig emulator ask for it alike; Linux applies ``sched_setscheduler(0, ...)`` to the calling
thread only. A refusal (no CAP_SYS_NICE, no RT budget in a container) is not an error: the caller
runs at normal priority and says so (its period jitter will show it).
"""
from __future__ import annotations

import os


def ask_fifo(priority: int, zero: str = "priority 0") -> tuple[bool, str]:
    """SCHED_FIFO at ``priority`` (1..99; <= 0: not asked) for the calling thread: (granted, the
    scheduling in words, e.g. ``"SCHED_FIFO priority 10"`` or why it is normal scheduling; ``zero``
    names the setting that asked for none)."""
    if priority <= 0:
        return False, f"normal scheduling ({zero})"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))
        return True, f"SCHED_FIFO priority {int(priority)}"
    except (OSError, AttributeError) as err:
        return False, f"normal scheduling: SCHED_FIFO priority {int(priority)} refused ({err})"


def scheduling_line(asked: int, got: bool, how: str) -> tuple[str, str]:
    """(level, text) that says the scheduling a thread runs at: a warning when SCHED_FIFO was asked
    for (``asked`` > 0) and refused."""
    if got or asked <= 0:
        return "info", f"scheduling: {how}"
    return "warning", f"scheduling: {how}; the period jitter will show it"


__all__ = ["ask_fifo", "scheduling_line"]
