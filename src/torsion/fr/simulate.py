"""Run a sweep against the core model, without ROS (fast tests, the thesis report).

The loop is the lockstep plant's: :class:`torsion.sim.PlantSim` at the plan's
period, the command answering sample k held over [t_k, t_k + dt) (exact ZOH),
the controller given ``PlantSim.measurement()`` as a controller node is given
State k. The same :class:`SweepMachine` as the analyzer node is driven sample
by sample, and the same :class:`torsion.sim.Injection` forms the command and
the response's pair, so the estimator, the schedule and the guards are the
ones the node runs.

Controllers are core laws (``torsion.laws``: ``step(measurement, reference,
dt_s)``) or any callable ``(Measurement, Reference, dt_s) -> command``.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from torsion.fr.loop import StabilizingLoop
from torsion.fr.plan import SweepPlan
from torsion.fr.sweep import SweepMachine, SweepResult
from torsion.model import ChainModel
from torsion.sim import PlantSim, injection, signal_getter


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


def simulate_sweep(model: ChainModel, plan: SweepPlan, *, output: str = "position[0]",
                   loop: StabilizingLoop | None = None, controller: Any = None,
                   record: bool = False, max_samples: int = 50_000_000,
                   on_event: Callable[[str, Any], None] | None = None) -> tuple[SweepResult, Recording | None]:
    """Sweep ``model`` with ``plan``; returns the result (and the raw signals). ``on_event(kind, event)``
    gets the machine's events as they come (progress, point, done).

    plant_input: u = loop.command(r, th_a, th_a') (loop None = plain open loop), or with a
    controller u = controller.step(meas, Reference(), dt) + r.
    reference: u = controller.step(meas, Reference(r, r', r''), dt); ratio y/r.
    controller_output: c = controller.step(meas, Reference(), dt), u = c + r; ratio -c/u (loop gain).
    """
    dt = plan.dt_s
    iy = model.output_index(output)
    if model.D[iy, 0] != 0:
        raise ValueError(f"output {output!r} has a direct feedthrough; sweep a position, velocity or current")
    out_of = signal_getter(output)
    inj = injection(plan.injection)
    if inj is not injection("plant_input") and controller is None:
        raise ValueError(f"injection {inj.name!r} needs a controller")
    step: Callable | None = None
    if controller is not None:
        step = controller.step if hasattr(controller, "step") else controller
        if hasattr(controller, "reset"):
            controller.reset()
    lp = loop or StabilizingLoop()
    sweep = SweepMachine(plan, output_name=output, input_name=inj.input_name)
    sim = PlantSim(model, dt)
    rec: dict[str, list] = {n: [] for n in ("k", "excitation", "command", "output", "point_index", "measuring",
                                            "w_rad_s")} if record else {}
    k = 0
    while not sweep.finished and k < max_samples:
        meas = sim.measurement()
        y = out_of(meas)
        r = sweep.excitation(k)
        if sweep.finished:
            break
        cur, meas_flag = sweep.current, sweep.measuring
        if step is None:
            c = None
            u = lp.command(r, meas.position[0], meas.velocity[0])
        else:
            c = float(step(meas, inj.reference(r, sweep.rate, sweep.accel), dt))
            u = inj.command(r, c)
        u_in, y_out = inj.pair(r, y, u, c)
        sweep.feed(k, u_in, y_out, command=u)
        if record:
            rec["k"].append(k)
            rec["excitation"].append(r)
            rec["command"].append(0.0 if sweep.aborted else u)
            rec["output"].append(y)
            rec["point_index"].append(cur.index if cur else -1)
            rec["measuring"].append(meas_flag)
            rec["w_rad_s"].append(cur.w_rad_s if cur else math.nan)
        sim.step(0.0 if sweep.aborted else u)   # the guard's safe state: zero command
        k += 1
        if on_event is not None and sweep.events:
            for ev in sweep.pop_events():
                on_event(*ev)
    if not sweep.finished:
        sweep.abort(f"sample budget {max_samples} exhausted", k)
    if on_event is not None:
        for ev in sweep.pop_events():
            on_event(*ev)
    out = Recording(**{n: np.asarray(v) for n, v in rec.items()}) if record else None
    return sweep.result, out


__all__ = ["simulate_sweep", "Recording"]
