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

import numpy as np

from torsion.checks import number
from torsion.errors import ParameterError
from torsion.model import ChainModel
from torsion.sim.signals import Measurement


class PlantSim:
    """The chain at sample k: state x_k, the input held over the last step, time t0 + k T."""

    def __init__(self, model: ChainModel, control_period_s: float, integration_step_s: float | None = None,
                 *, t0_s: float = 0.0) -> None:
        control_period_s = number(control_period_s, "control_period_s", positive=True)
        h = control_period_s if not integration_step_s else integration_step_s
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
        self._volts_per_unit = (math.nan if model.input == "torque"
                                else (mot.supply_voltage if model.input == "duty" else 1.0))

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
        """n steps with the held input (see the module docstring)."""
        if self._delayed is not None:
            self._advance_delayed(n)
            return
        Ad, Bd, x, u = self.d.Ad, self.d.Bd, self.x, self.u
        if self.enabled:
            for _ in range(n):
                x = Ad @ x + Bd * u
        else:
            e = self._electrical
            for _ in range(n):
                x = Ad @ x
                x[e:] = 0.0
        self.x = x
        self.k += n

    def _advance_delayed(self, n: int) -> None:
        s, nx = self._delayed, self.model.n_states
        z = np.concatenate([self.x, self._past])
        u = self.u if self.enabled else 0.0
        for _ in range(n):
            z = s.A @ z + s.B * u
            if not self.enabled:           # open bridge: nothing queued reaches the plant
                z[self._electrical:nx] = 0.0
                z[nx:] = 0.0
        self.x, self._past = z[:nx], z[nx:]
        self.k += n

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

    def reset(self) -> None:
        self.x = np.zeros(self.model.n_states)
        self.u, self.k = 0.0, 0
        self._past = np.zeros_like(self._past)

    # --- what it measures ------------------------------------------------------
    def outputs(self) -> np.ndarray:
        """y_k = C x_k + D u (accelerations and torque with the input held over the last step)."""
        return self.model.C @ self.x + self.model.D[:, 0] * self.acting

    def measurement(self) -> Measurement:
        """The plant's signals at sample k (see the module docstring)."""
        y = self.outputs()
        m = self.m
        return Measurement(y[:m], y[m:2 * m], y[2 * m:3 * m],
                           float(y[3 * m]) if self.model.has_current else math.nan,
                           self.acting * self._volts_per_unit, float(y[3 * m + 1]))

    def split(self, y: np.ndarray) -> dict:
        m = self.m
        return {"position": y[:m], "velocity": y[m:2 * m], "acceleration": y[2 * m:3 * m],
                "current": float(y[3 * m]) if self.model.has_current else math.nan,
                "torque": float(y[3 * m + 1])}


def signal_getter(name: str):
    """``f(measurement) -> float`` for a model output name (position[i], velocity[i], acceleration[i],
    current, torque): the sweep's measured output."""
    if name in ("current", "torque"):
        return lambda meas: getattr(meas, name)
    base, _, idx = name.partition("[")
    if base not in ("position", "velocity", "acceleration") or not idx.endswith("]") or not idx[:-1].isdigit():
        raise ParameterError(f"unknown signal {name!r}: position[i], velocity[i], acceleration[i], current or torque")
    i = int(idx[:-1])
    return lambda meas: float(getattr(meas, base)[i])


__all__ = ["PlantSim", "signal_getter"]
