"""A node's figures file (its ``stats_file`` parameter): what the benchmarks read, never log text."""
from __future__ import annotations

from typing import Any

from torsion.jsonio import write_json_atomic


def write_figures(who: str, path: str, figs: dict[str, Any], *, sync: bool = True) -> None:
    """``figs`` to ``path`` as JSON, replaced atomically (``sync`` false: a progress file rewritten
    often, not fsynced); nothing when ``path`` is ''. A write that fails (a full disk) is said in
    one line and the node goes on."""
    if not path:
        return
    try:
        write_json_atomic(path, figs, sync=sync)
    except OSError as err:
        print(f"{who}: cannot write stats_file {path}: {err.strerror or err}", flush=True)


__all__ = ["write_figures"]
