"""The plant stepper: the chain model advanced by exact zero-order hold, and what it measures.

:class:`PlantSim` is the only code that steps the model: the plant node, the
ROS-free lockstep loops (``torsion.laws.simulate``, ``torsion.fr.simulate``,
``torsion.fr.broadband``) and the rig emulator's plant (``torsion.rig.devices``)
all hold an input on one and read its :meth:`PlantSim.measurement`.

At sample k the state is x_k at t_k = t0 + k T. ``step(u)`` holds u over
[t_k, t_k + T) and moves to k + 1:

    x_{k+1} = Ad x_k + Bd u          (enabled)
    x_{k+1} = Ad x_k, electrical states set to 0   (disabled: open bridge)

(Ad, Bd) = exact ZOH of the model at T (``ChainModel.discretize``). Disabled
means the drive applies nothing: no input, and the motor current and drive
lag are held at zero after each step (the bridge is open, the chain coasts);
for a torque-driven model it is just a zero input.

The measurement at sample k is y_k = C x_k + D u with u the input held over
the last step (the accelerations and the torque depend on it), split into the
named signals of :class:`torsion.sim.signals.Measurement`: positions,
velocities, accelerations, the motor current (NaN without motor electrics),
the terminal voltage applied over the last step (NaN for a torque input; V =
duty x supply for a duty input) and the drive torque.

A parameter set with an input delay (``delay_s``) is stepped on its sampled form
(``ChainModel.sampled``: the exact ZOH with the delayed inputs as states, the
modified z-transform), so u acts on the plant ``delay_s`` after it is held; the
measurement's feedthrough and voltage are then those of the input acting.

Because the model is linear and the input held, one exact ZOH step of
``control_period_s`` equals any number of ZOH sub-steps of
``integration_step_s``; the sub-step only sets the granularity of
:meth:`substates` (e.g. for plots).
"""
from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, TypeAlias

import numpy as np

from torsion.checks import number
from torsion.errors import ParameterError
from torsion.model import ChainModel
from torsion.sim.signals import Measurement

#: a vector the plant step reads or writes: Python floats (the interpreter) or an array (the compiled loop)
Vec: TypeAlias = "list[float] | np.ndarray"


class PlantSim:
    """The chain at sample k: state x_k, the input held over the last step, time t0 + k T."""

    def __init__(self, model: ChainModel, control_period_s: float, integration_step_s: float | None = None,
                 *, t0_s: float = 0.0) -> None:
        control_period_s = number(control_period_s, "control_period_s", positive=True)
        h = integration_step_s if integration_step_s else control_period_s
        n = control_period_s / h
        if h <= 0 or abs(n - round(n)) > 1e-9 * n:
            raise ParameterError(f"parameter 'integration_step_s' ({h!r}) must divide "
                                 f"control_period_s ({control_period_s!r})")
        self.model, self.T, self.h, self.n_sub = model, float(control_period_s), float(h), int(round(n))
        self.d = model.discretize(self.T)
        self.m = model.params.m
        self.t0_s = float(t0_s)
        self.x = np.zeros(model.n_states)
        self.u = 0.0
        self.k = 0
        self._delayed = model.sampled(self.T) if model.delay_s else None
        self._past = np.zeros(0 if self._delayed is None else self._delayed.A.shape[0] - model.n_states)
        self.enabled = True
        self._electrical = 2 * self.m        # first electrical state (current, drive lag), if any
        mot = model.params.motor
        self._volts_per_unit = (math.nan if model.input == "torque" else 1.0 if model.input != "duty"
                                else mot.supply_voltage if mot is not None else math.nan)
        self._lists: tuple[list[float], list[float], list[float], list[float]] | None = None

    @property
    def t_s(self) -> float:
        return self.t0_s + self.k * self.T

    @property
    def t_ns(self) -> int:
        return int(round(self.t_s * 1e9))

    # --- stepping ------------------------------------------------------------
    def hold(self, u: float, enabled: bool | None = None) -> None:
        """Hold u from now on (and enable or disable the drive); ``advance`` applies it."""
        if enabled is not None:
            self.enabled = bool(enabled)
        self.u = float(u) if self.enabled else 0.0

    def step(self, u: float) -> None:
        """Hold u over [t_k, t_k + T) and advance to sample k + 1."""
        self.u = float(u) if self.enabled else 0.0
        self.advance(1)

    def advance(self, n: int) -> None:
        """n steps with the held input (see the module docstring): :func:`zoh_step` n times."""
        if self._lists is None:
            self._lists = self._as_lists()
        A, B = self._lists[0], self._lists[1]
        z = self.x.tolist() + self._past.tolist()
        scratch = [0.0] * len(z)
        u = self.u if self.enabled else 0.0
        nx = self.model.n_states
        for _ in range(n):
            zoh_step(z, A, B, u, self._electrical, nx, self.enabled, scratch)
        self.x, self._past = np.array(z[:nx]), np.array(z[nx:])
        self.k += n

    def _as_lists(self) -> tuple[list[float], list[float], list[float], list[float]]:
        """A, B (of the delayed form with an input delay), C, D as Python floats: the interpreter
        runs :func:`zoh_step` and :func:`plant_outputs` on these, the compiled loop on the arrays
        of :meth:`kernel_arrays`, the same numbers."""
        a = self.kernel_arrays()
        return a["A"].tolist(), a["B"].tolist(), a["C"].tolist(), a["D"].tolist()

    @property
    def acting(self) -> float:
        """The input acting on the plant at sample k (u, or with a delay the queued one)."""
        return float(self._past[-1]) if self._past.size else self.u

    def substates(self, u: float) -> np.ndarray:
        """The states at the integration sub-steps of the next period (not advancing)."""
        if self._delayed is not None:
            raise ParameterError("substates of a plant with an input delay (delay_s) are not available")
        sub = PlantSim(self.model, self.h)
        sub.x, sub.enabled = self.x, self.enabled
        out = []
        for _ in range(self.n_sub):
            sub.step(u)
            out.append(sub.x)
        return np.array(out)

    def kernel_arrays(self) -> dict[str, Any]:
        """What the compiled sample loop steps (:func:`zoh_step`, :func:`plant_outputs`): this
        plant's matrices and its state z = [x, queued commands] (a copy: :meth:`load_kernel_state`
        puts a run's end state back)."""
        s = self._delayed
        A, B = (self.d.Ad, self.d.Bd) if s is None else (s.A, s.B)
        return {"A": np.ascontiguousarray(np.ravel(A), float), "B": np.ascontiguousarray(np.ravel(B), float),
                "C": np.ascontiguousarray(np.ravel(self.model.C[:, :self.model.n_states]), float),
                "D": np.ascontiguousarray(self.model.D[:, 0], float),
                "z": np.concatenate([self.x, self._past]).astype(float), "nx": self.model.n_states,
                "e0": self._electrical, "enabled": self.enabled, "delayed": s is not None,
                "volts_per_unit": self._volts_per_unit, "has_current": self.model.has_current, "m": self.m,
                "u": self.u}

    def load_kernel_state(self, z: np.ndarray, u: float, steps: int) -> None:
        """The state a compiled run ended in (z = [x, queued commands]), the input held last, and
        the samples it advanced."""
        nx = self.model.n_states
        self.x, self._past = np.array(z[:nx]), np.array(z[nx:])
        self.u = float(u)
        self.k += int(steps)

    def reset(self) -> None:
        self.x = np.zeros(self.model.n_states)
        self.u, self.k = 0.0, 0
        self._past = np.zeros_like(self._past)

    # --- what it measures ------------------------------------------------------
    def outputs(self) -> np.ndarray:
        """y_k = C x_k + D u (accelerations and torque with the input held over the last step):
        :func:`plant_outputs`."""
        if self._lists is None:
            self._lists = self._as_lists()
        C, D = self._lists[2], self._lists[3]
        y = [0.0] * len(D)
        plant_outputs(self.x.tolist(), C, D, self.acting, self.model.n_states, range(len(D)), y)
        return np.array(y)

    def measurement(self) -> Measurement:
        """The plant's signals at sample k (see the module docstring)."""
        y = self.outputs()
        m = self.m
        return Measurement(y[:m], y[m:2 * m], y[2 * m:3 * m],
                           float(y[3 * m]) if self.model.has_current else math.nan,
                           self.acting * self._volts_per_unit, float(y[3 * m + 1]))

    def split(self, y: np.ndarray) -> dict[str, Any]:
        m = self.m
        return {"position": y[:m], "velocity": y[m:2 * m], "acceleration": y[2 * m:3 * m],
                "current": float(y[3 * m]) if self.model.has_current else math.nan,
                "torque": float(y[3 * m + 1])}


# --- the same stepper in the compiled sample loop (torsion.kernel) ------------------------------
def zoh_step(z: Vec, A: Vec, B: Vec, u: float, e0: int, nx: int, enabled: bool, scratch: Vec) -> None:
    """One step of the plant, the one ZOH update: z <- A z + B u on PlantSim's matrices (A flat, row-major)
    (:meth:`PlantSim.kernel_arrays`; z = [x, queued commands] with an input delay); disabled (u is
    then 0), the electrical states z[e0:nx] and the queued commands z[nx:] are held at zero (open
    bridge: nothing queued reaches the plant). :meth:`PlantSim.advance`
    runs it on Python floats per step, the compiled sample loop on float arrays (the same arithmetic
    in the same order, so the same numbers)."""
    nz = len(z)
    for i in range(nz):
        acc = 0.0
        for j in range(nz):
            acc += A[i * nz + j] * z[j]
        scratch[i] = acc + B[i] * u
    for i in range(nz):
        z[i] = scratch[i]
    if not enabled:
        for i in range(e0, nz):
            z[i] = 0.0


def plant_outputs(z: Vec, C: Vec, D: Vec, acting: float, nx: int, rows: range | list[int] | np.ndarray, y: Vec) -> None:
    """The plant's outputs y[i] = C[i] x + D[i] u_acting for the rows i listed (x = z[:nx]; C flat,
    row-major, outputs x nx): :meth:`PlantSim.outputs` (every row) and the compiled sample loop
    (the rows its law and sweep read)."""
    for r in range(len(rows)):
        i = rows[r]
        acc = 0.0
        for j in range(nx):
            acc += C[i * nx + j] * z[j]
        y[i] = acc + D[i] * acting


def signal_getter(name: str) -> Callable[[Measurement], float]:
    """``f(measurement) -> float`` for a model output name (position[i], velocity[i], acceleration[i],
    current, torque): the sweep's measured output."""
    if name in ("current", "torque"):
        return lambda meas: getattr(meas, name)
    base, _, idx = name.partition("[")
    if base not in ("position", "velocity", "acceleration") or not idx.endswith("]") or not idx[:-1].isdigit():
        raise ParameterError(f"unknown signal {name!r}: position[i], velocity[i], acceleration[i], current or torque")
    i = int(idx[:-1])
    return lambda meas: float(getattr(meas, base)[i])


__all__ = ["PlantSim", "signal_getter", "zoh_step", "plant_outputs"]
