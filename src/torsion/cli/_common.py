"""Helpers shared by the CLI modules."""
from __future__ import annotations

import json
import math
from typing import Any

import numpy as np


def jsonable(obj: Any) -> Any:
    """numpy scalars/arrays and complex numbers to plain JSON (complex -> [re, im])."""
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
    return json.dumps(jsonable(obj), indent=2)


def complex_pairs(values) -> list[list[float]]:
    """Sorted list of [re, im] for complex values (by imag then real)."""
    vals = sorted(np.atleast_1d(values).astype(complex), key=lambda z: (round(z.imag, 9), z.real))
    return [[float(z.real), float(z.imag)] for z in vals]
