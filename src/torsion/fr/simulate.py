"""Run a sweep against the core model, without ROS (fast tests, the thesis report).

The loop reproduces the lockstep plant exactly: state x_k at t_k = k dt, the
command answering sample k is held over [t_k, t_k + dt) (exact ZOH), and
x_{k+1} = Ad x_k + Bd u_k. The same :class:`SweepMachine` as the analyzer
node is driven sample by sample, so the estimator, the schedule and the
guards are the ones the node runs.

Controllers are core laws (``torsion.laws``: ``step(measurement, reference,
dt_s)``) or any callable ``(Measurement, Reference, dt_s) -> command``.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable

import numpy as np

from torsion.fr.loop import StabilizingLoop
from torsion.fr.plan import SweepPlan
from torsion.fr.sweep import SweepMachine, SweepResult
from torsion.model import ChainModel


@dataclasses.dataclass
class Recording:
    """Raw per-sample signals of a simulated sweep (what a bag would hold)."""

    k: np.ndarray
    excitation: np.ndarray
    command: np.ndarray
    output: np.ndarray
    point_index: np.ndarray
    measuring: np.ndarray
    w_rad_s: np.ndarray


def _measurement(x: np.ndarray, m: int, has_current: bool):
    from torsion.laws.base import Measurement
    return Measurement(position=x[:m], velocity=x[m:2 * m], acceleration=np.zeros(m),
                       current=float(x[2 * m]) if has_current else math.nan)


def simulate_sweep(model: ChainModel, plan: SweepPlan, *, output: str = "position[0]",
                   loop: StabilizingLoop | None = None, controller: Any = None,
                   record: bool = False, max_samples: int = 50_000_000) -> tuple[SweepResult, Recording | None]:
    """Sweep ``model`` with ``plan``; returns the result (and the raw signals).

    plant_input: u = loop.command(r, th_a, th_a') (loop None = plain open loop).
    reference: u = controller.step(meas, Reference(position=r), dt); ratio y/r.
    controller_output: c = controller.step(meas, Reference(), dt), u = c + r; ratio -c/u (loop gain).
    """
    from torsion.laws.base import Reference

    dt = plan.dt_s
    d = model.discretize(dt)
    Ad, Bd = d.Ad, d.Bd
    iy = model.output_index(output)
    cy = model.C[iy]
    if model.D[iy, 0] != 0:
        raise ValueError(f"output {output!r} has a direct feedthrough; sweep a position, velocity or current")
    m = model.params.m
    inj = plan.injection
    if inj != "plant_input" and controller is None:
        raise ValueError(f"injection {inj!r} needs a controller")
    step: Callable | None = None
    if controller is not None:
        step = controller.step if hasattr(controller, "step") else controller
        if hasattr(controller, "reset"):
            controller.reset()
    lp = loop or StabilizingLoop()
    sweep = SweepMachine(plan, output_name=output,
                         input_name={"plant_input": "command", "reference": "reference",
                                     "controller_output": "command"}[inj])
    x = np.zeros(model.n_states)
    rec: dict[str, list] = {n: [] for n in ("k", "excitation", "command", "output", "point_index", "measuring",
                                            "w_rad_s")} if record else {}
    zero_ref = Reference()
    k = 0
    while not sweep.finished and k < max_samples:
        y = float(cy @ x)
        r = sweep.excitation(k)
        if sweep.finished:
            break
        cur, meas_flag = sweep.current, sweep.measuring
        if inj == "plant_input":
            if step is not None:
                u = float(step(_measurement(x, m, model.has_current), zero_ref, dt)) + r
            else:
                u = lp.command(r, float(x[0]), float(x[m]))
            sweep.feed(k, u, y, command=u)
        elif inj == "reference":
            ref = Reference(position=r, velocity=sweep.rate, acceleration=sweep.accel)
            u = float(step(_measurement(x, m, model.has_current), ref, dt))
            sweep.feed(k, r, y, command=u)
        else:
            c = float(step(_measurement(x, m, model.has_current), zero_ref, dt))
            u = c + r
            sweep.feed(k, u, -c, command=u)
        if record:
            rec["k"].append(k)
            rec["excitation"].append(r)
            rec["command"].append(0.0 if sweep.aborted else u)
            rec["output"].append(y)
            rec["point_index"].append(cur.index if cur else -1)
            rec["measuring"].append(meas_flag)
            rec["w_rad_s"].append(cur.w_rad_s if cur else math.nan)
        if sweep.aborted:
            u = 0.0   # the guard's safe state: zero command
        x = Ad @ x + Bd * u
        k += 1
    if not sweep.finished:
        sweep.abort(f"sample budget {max_samples} exhausted", k)
    out = Recording(**{n: np.asarray(v) for n, v in rec.items()}) if record else None
    return sweep.result, out


__all__ = ["simulate_sweep", "Recording"]
