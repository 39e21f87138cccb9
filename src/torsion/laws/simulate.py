"""The lockstep loop without ROS: plant (:class:`torsion.sim.PlantSim`) and law, sample by sample,
exactly as the plant node and a controller node run it (state k -> command k, held over
[t_k, t_k + dt)). For tests and for predicting runs.

A core law (one with ``kernel(dt)``) runs on the compiled sample loop (:mod:`torsion.kernel`: the
same plant step and the same law function, compiled), the reference samples taken from
``reference`` first; any other law, or ``compiled=False``, sample by sample here."""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

from torsion.laws.base import Law, Reference
from torsion.model import ChainModel
from torsion.sim import PlantSim


def simulate(model: ChainModel, law: Law, dt_s: float, steps: int,
             reference: Callable[[float], Reference], x0: np.ndarray | None = None,
             compiled: bool = True) -> dict[str, np.ndarray]:
    """Run ``steps`` samples; returns t_s, position (steps x m), velocity, command, reference position
    (cut after the first non-finite command)."""
    sim = PlantSim(model, dt_s)
    if x0 is not None:
        sim.x = np.asarray(x0, float).copy()
    m = model.params.m
    out = {"t_s": np.arange(steps) * dt_s, "position": np.empty((steps, m)), "velocity": np.empty((steps, m)),
           "command": np.empty(steps), "reference": np.empty(steps)}
    klaw = None
    if compiled:
        from torsion.kernel import kernel_law
        klaw = kernel_law(law, dt_s)
    if klaw is not None:
        from torsion.kernel import compiled_loop, loop_arrays
        refs = [reference(k * dt_s) for k in range(steps)]
        ref = np.array([(r.position, r.velocity, r.acceleration) for r in refs], float).reshape(steps, 3)
        out["reference"][:] = ref[:, 0]
        a = loop_arrays(sim, klaw, klaw.kind)
        n = compiled_loop().series(a["A"], a["B"], a["C"], a["D"], a["z"], a["held"], a["ip"], a["fp"], a["par"],
                                   a["state"], a["diag"], a["pick"], a["rows"], ref, out["position"], out["velocity"],
                                   out["command"], a["work"])
        sim.load_kernel_state(a["z"], float(a["held"][0]), n)
        return out if n == steps else {kk: v[:n] for kk, v in out.items()}
    for k in range(steps):
        meas = sim.measurement()
        ref_k = reference(k * dt_s)
        u = law.step(meas, ref_k, dt_s)
        out["position"][k], out["velocity"][k] = meas.position, meas.velocity
        out["command"][k], out["reference"][k] = u, ref_k.position
        if not np.isfinite(u):
            out = {kk: v[:k + 1] for kk, v in out.items()}
            break
        sim.step(u)
    return out
