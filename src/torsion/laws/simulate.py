"""The lockstep loop without ROS: plant (:class:`torsion.sim.PlantSim`) and law, sample by sample,
exactly as the plant node and a controller node run it (state k -> command k, held over
[t_k, t_k + dt)). For tests and for predicting runs."""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

from torsion.laws.base import Law, Reference
from torsion.model import ChainModel
from torsion.sim import PlantSim


def simulate(model: ChainModel, law: Law, dt_s: float, steps: int,
             reference: Callable[[float], Reference], x0: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Run ``steps`` samples; returns t_s, position (steps x m), velocity, command, reference position."""
    sim = PlantSim(model, dt_s)
    if x0 is not None:
        sim.x = np.asarray(x0, float).copy()
    m = model.params.m
    out = {"t_s": np.arange(steps) * dt_s, "position": np.empty((steps, m)), "velocity": np.empty((steps, m)),
           "command": np.empty(steps), "reference": np.empty(steps)}
    for k in range(steps):
        meas = sim.measurement()
        ref = reference(k * dt_s)
        u = law.step(meas, ref, dt_s)
        out["position"][k], out["velocity"][k] = meas.position, meas.velocity
        out["command"][k], out["reference"][k] = u, ref.position
        if not np.isfinite(u):
            out = {kk: v[:k + 1] for kk, v in out.items()}
            break
        sim.step(u)
    return out
