"""The torsion_ros container, plus one line of process figures every ``TORSION_SOAK_EVERY_S`` (60) s.

For ``torsion bench soak``: the same container (``container --help``), with a daemon thread that
prints ``soak_container period=P rss_mib=X objects=N`` (the process's resident memory and the
objects the garbage collector tracks, ``len(gc.get_objects())``, counted without a collection: the
hot loop manages collections itself) and, with ``TORSION_SOAK_FIGURES=FILE``, appends the same
figures to FILE as one JSON line a period (what the benchmark reads). With ``TORSION_SOAK_TRACEMALLOC=1`` it also traces the Python
allocations (tracemalloc; it slows the process) and prints, each period, the five source lines whose
allocations grew most since the first period (``soak_container_alloc``): what the RSS growth is.
"""
from __future__ import annotations

import gc
import os
import threading
import time


def _figures(every_s: float, trace: bool, figures_file: str) -> None:
    import tracemalloc

    from torsion.jsonio import append_json_line
    from torsion_ros.container import _rss_mib
    t0, period, first = time.monotonic(), 0, None
    while True:
        period += 1
        time.sleep(max(0.0, t0 + period * every_s - time.monotonic()))
        figs = {"period": period, "rss_mib": round(_rss_mib(), 2), "objects": len(gc.get_objects())}
        print(f"soak_container period={period} rss_mib={figs['rss_mib']:.2f} objects={figs['objects']}", flush=True)
        if figures_file:
            append_json_line(figures_file, figs)
        if trace:
            snap = tracemalloc.take_snapshot()
            if first is None:
                first = snap
                continue
            for st in snap.compare_to(first, "lineno")[:5]:
                print(f"soak_container_alloc period={period} {st}", flush=True)


def main(args: list[str] | None = None) -> int:
    from torsion_ros.container import main as container_main
    every_s = float(os.environ.get("TORSION_SOAK_EVERY_S", "60"))
    trace = os.environ.get("TORSION_SOAK_TRACEMALLOC", "") not in ("", "0")
    if trace:
        import tracemalloc
        tracemalloc.start(1)
    figures_file = os.environ.get("TORSION_SOAK_FIGURES", "")
    threading.Thread(target=_figures, args=(every_s, trace, figures_file), daemon=True, name="soak-figures").start()
    return container_main(args)
