"""The one check of a number that enters the core: parameter files, law gains, sweep plans.

``number(value, name, kind=..., error=...)`` returns ``float(value)`` or
raises ``error`` with one line that names the key::

    parameter 'inertias[0]' must be a number, got 'abc'
    gain 'kp' must be finite, got nan
    plan field 'dt_s' must be > 0, got 0.0

Accepted: ints and floats (numpy scalars too), and strings that are float
literals (``'23e-4'``: YAML 1.1, which PyYAML follows, reads a float written
without a dot as a string, so a value the user wrote as a number is taken as
one). Refused: booleans, None, other types, strings that are not float
literals, NaN, infinities (unless ``allow_inf``), and values of the wrong sign
(``positive``: > 0, ``nonneg``: >= 0).
"""
from __future__ import annotations

import math
import numbers
from typing import Any

from torsion.errors import ParameterError


def number(value: Any, name: str, *, kind: str = "parameter", error: type[Exception] = ParameterError,
           positive: bool = False, nonneg: bool = False, allow_inf: bool = False) -> float:
    """``value`` as a float, checked (see the module docstring); ``kind`` starts the message."""
    what = f"{kind} '{name}'"
    if isinstance(value, str):
        try:
            v = float(value)
        except ValueError:
            raise error(f"{what} must be a number, got {value!r}") from None
    elif isinstance(value, numbers.Real) and not isinstance(value, bool):
        try:
            v = float(value)
        except OverflowError:  # an int beyond the float range (YAML reads 1000...0 as an int)
            raise error(f"{what} must be finite, got an integer beyond the float range (1.8e308)") from None
    else:
        raise error(f"{what} must be a number, got {value!r}")
    if math.isnan(v) or (math.isinf(v) and not allow_inf):
        raise error(f"{what} must be finite, got {value!r}")
    if positive and v <= 0:
        raise error(f"{what} must be > 0, got {v!r}")
    if nonneg and v < 0:
        raise error(f"{what} must be >= 0, got {v!r}")
    return v


__all__ = ["number"]
