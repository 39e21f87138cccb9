"""JSON output of the bench's figures: numpy scalars and arrays, complex numbers, non-finite values.

``dump_json(obj)`` is what every ``--json`` output and result file of the bench is written
with (the CLI, the analyzer's ``result_file``, the benchmarks): numpy values become plain
numbers and lists, a complex number ``[re, im]``, and a NaN or infinity ``null`` (JSON has
neither; a missing figure is null, never a number).
"""
from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np


def jsonable(obj: Any) -> Any:
    """numpy scalars/arrays and complex numbers to plain JSON (complex -> [re, im], nan/inf -> None)."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, (complex, np.complexfloating)):
        return [float(obj.real), float(obj.imag)]
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def dump_json(obj: Any) -> str:
    """``obj`` as indented JSON text (see ``jsonable``)."""
    return json.dumps(jsonable(obj), indent=2)


def write_json_atomic(path: str | Path, obj: Any, *, sync: bool = True) -> None:
    """``obj`` as JSON (:func:`dump_json`) to ``path``, replaced atomically (a temporary file in the same
    folder, fsync unless ``sync`` is false (a progress file rewritten often), rename): a reader never
    sees half a file. Raises OSError."""
    tmp = f"{path}.tmp{os.getpid()}"
    try:
        with open(tmp, "w") as fh:
            fh.write(dump_json(obj))
            fh.flush()
            if sync:
                os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def append_json_line(path: str | Path, obj: Any) -> None:
    """``obj`` as one line of JSON appended to ``path`` (JSON Lines: a figure a period). Raises OSError."""
    with open(path, "a") as fh:
        fh.write(json.dumps(jsonable(obj)) + "\n")


def read_json_lines(path: str | Path) -> list[Any]:
    """Every complete line of a JSON Lines file (a line still being written is left out); [] when absent."""
    try:
        text = Path(path).read_text()
    except FileNotFoundError:
        return []
    return [json.loads(line) for line in text.splitlines(keepends=True) if line.endswith("\n") and line.strip()]


__all__ = ["dump_json", "jsonable", "write_json_atomic", "append_json_line", "read_json_lines"]
