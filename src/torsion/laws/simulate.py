"""The lockstep loop without ROS: plant (exact ZOH) and law, sample by sample,
exactly as the plant node and a controller node run it (state k -> command k,
held over [t_k, t_k + dt)). For tests and for predicting runs."""
from __future__ import annotations

from typing import Callable

import numpy as np

from torsion.laws.base import Law, Measurement, Reference
from torsion.model import ChainModel


def simulate(model: ChainModel, law: Law, dt_s: float, steps: int,
             reference: Callable[[float], Reference], x0: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Run ``steps`` samples; returns t_s, position (steps x m), velocity, command, reference position."""
    d = model.discretize(dt_s)
    m = model.params.m
    x = np.zeros(model.n_states) if x0 is None else np.asarray(x0, float).copy()
    u_prev = 0.0
    out = {"t_s": np.arange(steps) * dt_s, "position": np.empty((steps, m)), "velocity": np.empty((steps, m)),
           "command": np.empty(steps), "reference": np.empty(steps)}
    for k in range(steps):
        y = model.C @ x + model.D[:, 0] * u_prev
        meas = Measurement(y[:m], y[m:2 * m], y[2 * m:3 * m],
                           float(y[3 * m]) if model.has_current else float("nan"))
        ref = reference(k * dt_s)
        u = law.step(meas, ref, dt_s)
        out["position"][k], out["velocity"][k] = y[:m], y[m:2 * m]
        out["command"][k], out["reference"][k] = u, ref.position
        if not np.isfinite(u):
            out = {kk: v[:k + 1] for kk, v in out.items()}
            break
        x = d.Ad @ x + d.Bd * u
        u_prev = u
    return out
