"""numba's ``njit`` for the core's compiled inner loops, compiled on first call and cached on disk.

``TORSION_NUMBA=0`` in the environment runs the same functions uncompiled (plain Python, for
coverage and debugging). Importing this module compiles nothing: numba compiles a function at its
first call (``cache=True``: later processes load it from ``__pycache__``).
"""
from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, TypeVar, cast

F = TypeVar("F", bound=Callable[..., Any])

#: False when TORSION_NUMBA=0: the decorated functions stay plain Python
ENABLED = os.environ.get("TORSION_NUMBA", "1") != "0"


def njit(fn: F) -> F:
    """``numba.njit(cache=True)(fn)``, or ``fn`` itself when compilation is switched off."""
    if not ENABLED:
        return fn
    import numba
    return cast(F, numba.njit(cache=True)(fn))   # a Dispatcher, called as fn is


__all__ = ["ENABLED", "njit"]
