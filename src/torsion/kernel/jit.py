"""The one place that compiles: ``compiled(fn)`` is numba's ``njit(cache=True)`` of a plain function,
or the function itself when compilation is off.

Switch: the environment variable ``TORSION_NUMBA`` (``0``: run every kernel function in the
interpreter, the same source, for debugging and coverage; default ``1``). numba is imported only
here and only when the first kernel is built (:mod:`torsion.kernel.loop` on first use): importing
``torsion``, ``torsion.laws`` or ``torsion.fr`` neither imports numba nor compiles anything, and the
nodes never build a kernel (their laws call the same functions in the interpreter).

Cache: compiled machine code is kept on disk (numba ``cache=True``), so a second process, a Dask
worker or the next test run loads it instead of compiling. numba only checks the timestamp of the
file a compiled function is defined in, not of the functions it calls, so the cache lives in a
folder named after a hash of every kernel source file (:data:`SOURCES`): an edit to any law or to
the loop starts a fresh cache. Where: ``$NUMBA_CACHE_DIR/torsion-<hash>`` if the user set
NUMBA_CACHE_DIR, else ``<repository>/.cache/numba/torsion-<hash>`` when the source tree is
writable (an editable install), else ``~/.cache/torsion/numba/torsion-<hash>``.
"""
from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

_PKG = Path(__file__).resolve().parent.parent           # src/torsion
#: the files whose functions the kernel compiles (the cache folder is named after their hash)
SOURCES = ("kernel/loop.py", "kernel/jit.py", "laws/base.py", "laws/smc.py", "sim/plant.py", "fr/loop.py")


def enabled() -> bool:
    """Whether kernels are compiled (``TORSION_NUMBA`` unset or not ``0``)."""
    return os.environ.get("TORSION_NUMBA", "1").strip() not in ("0", "false", "no", "off")


def source_hash() -> str:
    h = hashlib.sha256()
    for rel in SOURCES:
        h.update(rel.encode())
        h.update((_PKG / rel).read_bytes())
    return h.hexdigest()[:16]


def cache_dir() -> Path:
    """The folder numba keeps the compiled kernels in (see the module docstring)."""
    name = f"torsion-{source_hash()}"
    user = os.environ.get("NUMBA_CACHE_DIR")
    if user:
        return Path(user) / name
    repo = _PKG.parent.parent                           # the repository of an editable install (src/..)
    if (repo / "src" / "torsion").is_dir() and os.access(repo, os.W_OK):
        return repo / ".cache" / "numba" / name
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "torsion" / "numba" / name


_configured = False


def _configure() -> Any:
    global _configured
    import numba
    if not _configured:
        d = cache_dir()
        d.mkdir(parents=True, exist_ok=True)
        setattr(numba.config, "CACHE_DIR", str(d))  # noqa: B010  (read where a cached function is built)
        _configured = True
    return numba


def compiled(fn: F, *, inline: bool = False) -> F:
    """numba ``njit(cache=True)`` of ``fn`` (no fastmath: IEEE arithmetic in the source's order), or
    ``fn`` itself with ``TORSION_NUMBA=0``; ``inline``: inlined into its compiled callers (a
    per-sample function: no call, no reference counting of its array arguments). Call it when
    the kernel is built, not at import."""
    if not enabled():
        return fn
    numba = _configure()
    out: F = numba.njit(cache=True, nogil=True, inline="always" if inline else "never")(fn)
    return out


__all__ = ["compiled", "enabled", "cache_dir", "source_hash", "SOURCES"]
