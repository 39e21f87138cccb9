"""Helpers shared by the CLI modules (the JSON helpers are public in torsion.jsonio)."""
from __future__ import annotations

import argparse
from typing import Any, TypeAlias

import numpy as np

from torsion.jsonio import dump_json, jsonable  # noqa: F401  (re-exported for the CLI modules)

# what ArgumentParser.add_subparsers() returns: each CLI module's add_parser(sub) adds its command to it
Subparsers: TypeAlias = "argparse._SubParsersAction[argparse.ArgumentParser]"


def complex_pairs(values: Any) -> list[list[float]]:
    """Sorted list of [re, im] for complex values (by imag then real)."""
    vals = sorted(np.atleast_1d(values).astype(complex), key=lambda z: (round(z.imag, 9), z.real))
    return [[float(z.real), float(z.imag)] for z in vals]

__all__ = ["Subparsers", "complex_pairs", "dump_json", "jsonable"]
