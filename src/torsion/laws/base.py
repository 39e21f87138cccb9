"""What every control law shares: the measurement and reference it is given
(:class:`Measurement`, :class:`Reference`, defined with the plant kernel in
:mod:`torsion.sim.signals`), the period check, and the linear-law machinery (a discrete LTI realization
per period, cached, stepped with explicit state).

Error policy (as control_toolbox's Pid): dt <= 0 or non-finite raises
:class:`LawError`; a non-finite measurement or reference that the law needs
returns NaN and leaves the law's state untouched, so the caller (the node)
can fault to a zero command and later ``reset()``.

Signal names used by ``needs`` and by :class:`LawLTI.inputs` are the plant
model's output names (``position[i]``, ``velocity[i]``, ``acceleration[i]``,
``current``) plus ``voltage`` and ``reference.position``,
``reference.velocity``, ``reference.acceleration``.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from torsion.checks import number
from torsion.errors import LawError
from torsion.model import INPUTS
from torsion.sim.signals import Measurement as Measurement  # what a law is given (re-exported here)
from torsion.sim.signals import Reference as Reference

MODES = INPUTS  # the plant inputs a law may command (torsion.model); duty: the rig's MVP 2001 open-loop PWM, -1..1


def signal(meas: Measurement, ref: Reference, name: str) -> float:
    """The value of one named signal (see the module docstring)."""
    if name.startswith("reference."):
        return float(getattr(ref, name.split(".", 1)[1]))
    if name in ("current", "voltage"):
        return float(getattr(meas, name))
    base, _, idx = name.partition("[")
    if base not in ("position", "velocity", "acceleration") or not idx.endswith("]"):
        raise LawError(f"unknown signal {name!r}")
    arr = getattr(meas, base)
    i = int(idx[:-1])
    if i >= len(arr):
        raise LawError(f"signal {name!r} needs {i + 1} inertias, the measurement has {len(arr)}")
    return float(arr[i])


def _accessor(name: str) -> tuple[bool, str, int]:
    """(from the reference?, attribute, index or -1) for a signal name; validates the name."""
    if name.startswith("reference."):
        attr = name.split(".", 1)[1]
        if attr not in ("position", "velocity", "acceleration"):
            raise LawError(f"unknown signal {name!r}")
        return True, attr, -1
    if name in ("current", "voltage"):
        return False, name, -1
    base, _, idx = name.partition("[")
    if base not in ("position", "velocity", "acceleration") or not idx.endswith("]"):
        raise LawError(f"unknown signal {name!r}")
    return False, base, int(idx[:-1])


def check_dt(dt_s: float) -> float:
    try:
        dt = float(dt_s)
    except (TypeError, ValueError):
        raise LawError(f"dt_s must be a number, got {dt_s!r}") from None
    if not (dt > 0 and math.isfinite(dt)):
        raise LawError(f"dt_s must be > 0 and finite, got {dt_s!r}")
    return dt


def check_gain(value: float, name: str, *, positive: bool = False, nonneg: bool = False) -> float:
    """A gain as a float (:func:`torsion.checks.number`: ints and float literals accepted)."""
    return number(value, name, kind="gain", error=LawError, positive=positive, nonneg=nonneg)


def check_mode(mode: str, allowed: Sequence[str] = MODES) -> str:
    if mode not in allowed:
        raise LawError(f"mode must be one of {tuple(allowed)}, got {mode!r}")
    return mode


class Law:
    """Base of every law: ``step(measurement, reference, dt_s) -> command``."""

    name = "law"
    #: what the command is: torque (plant torque units) or voltage (V)
    mode = "torque"
    #: signals the law reads (see the module docstring)
    needs: tuple[str, ...] = ()

    def reset(self) -> None:
        """Forget all internal state."""

    def step(self, measurement: Measurement, reference: Reference, dt_s: float) -> float:
        dt = check_dt(dt_s)
        acc = self.__dict__.get("_accessors")
        if acc is None or acc[0] != self.needs:
            acc = self._accessors = (self.needs, [_accessor(n) for n in self.needs])
        vals = [getattr(reference if src else measurement, attr) if i < 0 else getattr(measurement, attr)[i]
                for src, attr, i in acc[1]]
        if not all(map(math.isfinite, vals)):
            return math.nan
        return self._step(np.array(vals, float), dt)

    def _step(self, v: np.ndarray, dt_s: float) -> float:
        raise NotImplementedError

    def error(self, measurement: Measurement, reference: Reference) -> float:
        """Reference minus actuator angle, rad (for status)."""
        return float(reference.position - measurement.position[0])


@dataclasses.dataclass(frozen=True)
class LawLTI:
    """A linear law at one period: x+ = A x + B v, u = C x + D v, v = the named inputs."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    inputs: tuple[str, ...]
    dt_s: float

    @property
    def n_states(self) -> int:
        return int(self.A.shape[0])


def static_lti(gains: dict[str, float], dt_s: float) -> LawLTI:
    """u = sum gain * signal, no state."""
    names = tuple(gains)
    return LawLTI(np.zeros((0, 0)), np.zeros((0, len(names))), np.zeros((1, 0)),
                  np.array([[gains[n] for n in names]], float), names, dt_s)


def series(first: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
           gains_in: np.ndarray, names: tuple[str, ...], dt_s: float) -> LawLTI:
    """u = F(z) [gains_in . v] for a SISO discrete filter F = (a, b, c, d)."""
    a, b, c, d = (np.atleast_2d(np.asarray(m, float)) for m in first)
    g = np.atleast_2d(np.asarray(gains_in, float))
    return LawLTI(a, b @ g, c, d @ g, names, dt_s)


def pack_lti(sys: LawLTI) -> np.ndarray:
    """The parameter array of :func:`lti_update`: A, B (row-major), C, D of a single-output law."""
    return np.concatenate([sys.A.ravel(), sys.B.ravel(), sys.C[0].ravel(), sys.D[0].ravel()]).astype(float)


def lti_update(x: np.ndarray, par: Any, v: Any) -> float:
    """One sample of a linear law, the one formula every linear law runs (the class below per
    message, the compiled sample loop :mod:`torsion.kernel` per stretch):

        u = C x + D v,   x <- A x + B v     (x untouched and NaN returned when u is not finite)

    ``x``: the law's state buffer, 2 n floats (the state, then scratch for the update); ``par``:
    :func:`pack_lti` of its LTI at the period; ``v``: its inputs (``needs`` order)."""
    n = len(x) // 2
    nv = len(v)
    ob = n * n
    oc = ob + n * nv
    od = oc + n
    cx = 0.0
    for j in range(n):
        cx += par[oc + j] * x[j]
    dv = 0.0
    for j in range(nv):
        dv += par[od + j] * v[j]
    u = cx + dv
    if not math.isfinite(u):
        return math.nan
    for i in range(n):
        ax = 0.0
        for j in range(n):
            ax += par[i * n + j] * x[j]
        bv = 0.0
        for j in range(nv):
            bv += par[ob + i * nv + j] * v[j]
        x[n + i] = ax + bv
    for i in range(n):
        x[i] = x[n + i]
    return u


@dataclasses.dataclass
class KernelLaw:
    """A law as the compiled sample loop runs it: ``kind`` (:data:`KIND_LTI`, :data:`KIND_SMC`), its
    parameter array, its live state and diagnostics arrays (shared with the law object: a run
    continues from, and leaves, the state the law has), and the signals it reads (``needs``)."""

    kind: int
    par: np.ndarray
    state: np.ndarray
    diag: np.ndarray
    needs: tuple[str, ...]


KIND_LTI, KIND_SMC = 1, 2


class LinearLaw(Law):
    """A law that is a discrete LTI system at each period; ``lti(dt_s)`` is cached per dt and
    stepped by :func:`lti_update`."""

    def __init__(self) -> None:
        self._cache: dict[float, LawLTI] = {}
        self._packed: dict[float, tuple[np.ndarray, list[float], int]] = {}
        self._x: np.ndarray | None = None

    def lti(self, dt_s: float) -> LawLTI:
        """The law as a discrete LTI system at period dt_s (for the closed-loop analysis)."""
        dt = check_dt(dt_s)
        sys = self._cache.get(dt)
        if sys is None:
            sys = self._cache[dt] = self._design(dt)
            if sys.inputs != self.needs:
                raise LawError(f"{self.name}: LTI inputs {sys.inputs} differ from needs {self.needs}")
        return sys

    def _design(self, dt_s: float) -> LawLTI:
        raise NotImplementedError

    def reset(self) -> None:
        self._x = None

    def _parameters(self, dt_s: float) -> tuple[np.ndarray, list[float], int]:
        """(the packed LTI at dt_s, the same as a list of floats for the interpreter, n states)."""
        got = self._packed.get(dt_s)
        if got is None:
            sys = self.lti(dt_s)
            par = pack_lti(sys)
            got = self._packed[dt_s] = (par, par.tolist(), sys.n_states)
        return got

    def _state(self, n: int) -> np.ndarray:
        if self._x is None or self._x.shape[0] != 2 * n:
            self._x = np.zeros(2 * n)
        return self._x

    def _step(self, v: np.ndarray, dt_s: float) -> float:
        _, par, n = self._packed.get(dt_s) or self._parameters(dt_s)
        return lti_update(self._state(n), par, v.tolist())

    def kernel(self, dt_s: float) -> KernelLaw:
        """The law at dt_s for the compiled sample loop (its state array is the law's own)."""
        dt = check_dt(dt_s)
        par, _, n = self._parameters(dt)
        return KernelLaw(KIND_LTI, par, self._state(n), np.zeros(1), self.needs)
