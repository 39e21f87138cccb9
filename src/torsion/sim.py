"""Plant simulation core: the chain model stepped at the control period with
the command held (exact zero-order hold), and the command gate that decides
what reaches it. ROS-free; the plant node only wires these to topics.

Because the model is linear and the command is held over each control
period, one exact ZOH step of length ``control_period_s`` equals any number
of ZOH sub-steps of ``integration_step_s``; the sub-step only sets the
granularity of intermediate states (``substates``), used e.g. for plots.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from torsion.errors import ParameterError
from torsion.model import ChainModel

#: Command.mode values (torsion_msgs/Command), by the plant input they drive.
MODE_OF_INPUT = {"torque": 0, "voltage": 1, "duty": 2}
UNIT_OF_INPUT = {"torque": "torque units", "voltage": "V", "duty": "duty (-1..1)"}


@dataclasses.dataclass
class GateCounters:
    rejected: int = 0
    saturated: int = 0
    stale: int = 0


@dataclasses.dataclass(frozen=True)
class Verdict:
    accepted: bool
    value: float          # what to apply (0.0 when rejected: the safe state)
    reason: str = ""      # empty when applied unchanged
    advance: bool = True  # whether this command answers the pending sample


class CommandGate:
    """Checks every command: finite, right mode, right sample index, within limits.

    ``limit`` <= 0 means no limit (duty is always limited to 1).
    """

    def __init__(self, input: str, limit: float = 0.0) -> None:
        if input not in MODE_OF_INPUT:
            raise ParameterError(f"parameter 'input' must be one of {sorted(MODE_OF_INPUT)}, got {input!r}")
        if not math.isfinite(limit) or limit < 0:
            raise ParameterError(f"parameter 'command_limit' must be >= 0 and finite, got {limit!r}")
        self.input, self.mode = input, MODE_OF_INPUT[input]
        self.limit = min(limit, 1.0) if (input == "duty" and limit > 0) else (1.0 if input == "duty" else limit)
        self.counters = GateCounters()

    def check(self, mode: int, value: float, state_index: int, pending_index: int | None) -> Verdict:
        c = self.counters
        if pending_index is not None and state_index != pending_index:
            if state_index < pending_index:
                c.stale += 1
                return Verdict(False, 0.0, f"stale command for sample {state_index} (plant is at {pending_index})", advance=False)
            c.rejected += 1
            return Verdict(False, 0.0, f"command for future sample {state_index} (plant is at {pending_index})", advance=False)
        if mode != self.mode:
            c.rejected += 1
            return Verdict(False, 0.0, f"command mode {mode} but the plant input is {self.input} (mode {self.mode})", advance=False)
        if not math.isfinite(value):
            c.rejected += 1
            return Verdict(False, 0.0, f"non-finite command {value!r} for sample {state_index}: applying 0 (safe state)")
        if self.limit > 0 and abs(value) > self.limit:
            c.saturated += 1
            v = math.copysign(self.limit, value)
            return Verdict(True, v, f"command {value:.6g} saturated to {v:.6g} {UNIT_OF_INPUT[self.input]}")
        return Verdict(True, float(value))


class PlantSim:
    """The chain at sample k: state x_k, the input held over the last step, time k*T."""

    def __init__(self, model: ChainModel, control_period_s: float, integration_step_s: float | None = None) -> None:
        if not (control_period_s > 0 and math.isfinite(control_period_s)):
            raise ParameterError(f"parameter 'control_period_s' must be > 0, got {control_period_s!r}")
        h = control_period_s if not integration_step_s else integration_step_s
        n = control_period_s / h
        if h <= 0 or abs(n - round(n)) > 1e-9 * n:
            raise ParameterError(f"parameter 'integration_step_s' ({h!r}) must divide control_period_s ({control_period_s!r})")
        self.model, self.T, self.h, self.n_sub = model, float(control_period_s), float(h), int(round(n))
        self.d = model.discretize(self.T)
        self.x = np.zeros(model.n_states)
        self.u = 0.0
        self.k = 0

    @property
    def t_s(self) -> float:
        return self.k * self.T

    @property
    def t_ns(self) -> int:
        return int(round(self.k * self.T * 1e9))

    def step(self, u: float) -> None:
        """Hold u over [t_k, t_k + T) and advance to sample k + 1."""
        self.x = self.d.Ad @ self.x + self.d.Bd * u
        self.u = float(u)
        self.k += 1

    def substates(self, u: float) -> np.ndarray:
        """The states at the integration sub-steps of the next period (not advancing)."""
        dh = self.model.discretize(self.h)
        out, x = [], self.x
        for _ in range(self.n_sub):
            x = dh.Ad @ x + dh.Bd * u
            out.append(x)
        return np.array(out)

    def outputs(self) -> np.ndarray:
        """y_k = C x_k + D u (accelerations and torque with the input held over the last step)."""
        return self.model.C @ self.x + self.model.D[:, 0] * self.u

    def split(self, y: np.ndarray) -> dict:
        m = self.model.params.m
        return {"position": y[:m], "velocity": y[m:2 * m], "acceleration": y[2 * m:3 * m],
                "current": float(y[3 * m]) if self.model.has_current else math.nan,
                "torque": float(y[3 * m + 1])}

    def reset(self) -> None:
        self.x[:] = 0.0
        self.u, self.k = 0.0, 0
