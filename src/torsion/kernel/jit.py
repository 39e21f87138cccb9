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


_borrow: Any = None


def borrowed() -> Callable[[Any], Any]:
    """``borrow(a)``: a view of the C-contiguous array ``a`` that carries no reference count (numba
    ``carray`` over its data pointer), for a compiled loop to rebind its array arguments to before
    the loop; the identity with compilation off.

    Why: numba increments and decrements an array's reference count (an atomic add, ~10 ns) at
    every use by an inlined per-sample function, and its pruning pass does not remove them across
    the branches of a sample loop (numba issue #2350). Profiled (``perf``) on the SMC sweep point
    of ``torsion bench kernel``, 78 % of the loop's time was ``NRT_incref``/``NRT_decref``:
    285 ns/sample, 92 ns with borrowed views, the same numbers bit for bit. A view does not keep
    its array alive: borrow only arrays the caller holds for the whole call (the loop's
    arguments)."""
    global _borrow
    if not enabled():
        return lambda a: a
    if _borrow is None:
        numba = _configure()
        from numba.core import types
        from numba.core.errors import TypingError
        from numba.extending import intrinsic

        pointer: Any = types.CPointer

        @intrinsic
        def _data(typingctx: Any, arr: Any) -> Any:
            if not isinstance(arr, types.Array) or arr.layout != "C":
                raise TypingError(f"borrow: a C-contiguous array, got {arr}")

            def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
                return context.make_array(signature.args[0])(context, builder, value=args[0]).data
            return pointer(arr.dtype)(arr), codegen

        data: Any = _data

        def borrow(a: Any) -> Any:
            return numba.carray(data(a), a.shape)
        _borrow = numba.njit(nogil=True, inline="always")(borrow)   # inlined: its callers are cached
    out: Callable[[Any], Any] = _borrow
    return out


__all__ = ["compiled", "borrowed", "enabled", "cache_dir", "source_hash", "SOURCES"]
