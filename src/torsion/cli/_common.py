"""Helpers shared by the CLI modules (the JSON helpers are public in torsion.jsonio)."""
from __future__ import annotations

import numpy as np

from torsion.jsonio import dump_json, jsonable  # noqa: F401  (re-exported for the CLI modules)


def complex_pairs(values) -> list[list[float]]:
    """Sorted list of [re, im] for complex values (by imag then real)."""
    vals = sorted(np.atleast_1d(values).astype(complex), key=lambda z: (round(z.imag, 9), z.real))
    return [[float(z.real), float(z.imag)] for z in vals]
