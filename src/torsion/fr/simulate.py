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
from torsion.fr.session import AnalyzerSession
from torsion.fr.sweep import SweepMachine, SweepResult
from torsion.fr.windows import SampleWindow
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


#: samples of one call of the compiled loop at most (bounds its record arrays: 5 x 8 bytes each)
STRETCH = 1 << 18


def simulate_sweep(model: ChainModel, plan: SweepPlan, *, output: str = "position[0]",
                   loop: StabilizingLoop | None = None, controller: Any = None,
                   record: bool = False, max_samples: int = 50_000_000,
                   on_event: Callable[[str, Any], None] | None = None,
                   compiled: bool = True) -> tuple[SweepResult, Recording | None]:
    """Sweep ``model`` with ``plan``; returns the result (and the raw signals). ``on_event(kind, event)``
    gets the machine's events as they come (progress, point, done; within a point's run of samples
    on the compiled loop, heartbeats come between runs).

    plant_input: u = loop.command(r, th_a, th_a') (loop None = plain open loop), or with a
    controller u = controller.step(meas, Reference(), dt) + r.
    reference: u = controller.step(meas, Reference(r, r', r''), dt); ratio y/r.
    controller_output: c = controller.step(meas, Reference(), dt), u = c + r; ratio -c/u (loop gain).

    The weak loop and a core law (one with ``kernel(dt)``) run on the compiled sample loop
    (:mod:`torsion.kernel`), a run of samples per call; any other callable, or ``compiled=False``,
    sample by sample here (the same functions in the interpreter: the reference the kernel is
    tested against).
    """
    dt = plan.dt_s
    iy = model.output_index(output)
    if model.D[iy, 0] != 0:
        raise ValueError(f"output {output!r} has a direct feedthrough; sweep a position, velocity or current")
    out_of = signal_getter(output)
    inj = injection(plan.injection)
    if inj is not injection("plant_input") and controller is None:
        raise ValueError(f"injection {inj.name!r} needs a controller")
    step: Callable[..., float] | None = None
    if controller is not None:
        step = controller.step if hasattr(controller, "step") else controller
        if hasattr(controller, "reset"):
            controller.reset()
    lp = loop or StabilizingLoop()
    sweep = SweepMachine(plan, output_name=output, input_name=inj.input_name)
    sim = PlantSim(model, dt)
    rec: dict[str, list[Any]] = {n: [] for n in ("k", "excitation", "command", "output", "point_index", "measuring",
                                            "w_rad_s")} if record else {}
    klaw = None
    if compiled and controller is not None:
        from torsion.kernel import kernel_law
        klaw = kernel_law(controller, dt)
    if compiled and (controller is None or klaw is not None) and plan.timebase == "samples":
        _sweep_compiled(sim, sweep, inj, iy, klaw, lp, rec if record else None, max_samples, on_event)
        out = Recording(**{n: np.concatenate(v) if v else np.zeros(0) for n, v in rec.items()}) if record else None
        assert sweep.result is not None, "the compiled loop ends the sweep"
        return sweep.result, out
    ses = AnalyzerSession(sweep, inj.name, output, loop=lp, law=step)    # the analyzer node's per-sample path
    k = 0
    while not sweep.finished and k < max_samples:
        meas = sim.measurement()
        a = ses.state(k, meas, dt, round(k * dt * 1e9) if ses.stamps else None)   # stamps: the ideal sample times
        if a is None or a.idle:
            break
        if record:
            rec["k"].append(k)
            rec["excitation"].append(a.excitation)
            rec["command"].append(a.command)
            rec["output"].append(out_of(meas))
            rec["point_index"].append(a.point.index if a.point else -1)
            rec["measuring"].append(a.measuring)
            rec["w_rad_s"].append(a.point.w_rad_s if a.point else math.nan)
        sim.step(a.command if a.command is not None else 0.0)   # 0 once a guard tripped: the safe state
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
    assert sweep.result is not None, "the sweep has ended (or was aborted at its budget)"
    return sweep.result, out


def _sweep_compiled(sim: PlantSim, sweep: SweepMachine, inj: Any, iy: int, klaw: Any, lp: StabilizingLoop,
                    rec: dict[str, list[Any]] | None, max_samples: int,
                    on_event: Callable[[str, Any], None] | None) -> None:
    """:func:`simulate_sweep`'s loop on the compiled sample loop: per call, the samples of the current
    point up to its next decision (SweepMachine.run_length); a sample that trips a guard is fed one
    by one, so the machine words the abort as it does sample by sample."""
    from torsion.kernel import compiled_loop, loop_arrays
    kind = 0 if klaw is None else klaw.kind
    a = loop_arrays(sim, (lp.kp, lp.kd) if klaw is None else klaw, kind, inj.code, iy)
    plan = sweep.plan
    a["fp"][4:8] = plan.output_limit, plan.command_limit, plan.divergence_growth, plan.settle_tol
    K = compiled_loop()
    k = 0
    while not sweep.finished and k < max_samples:
        sweep.excitation(k)
        if sweep.finished:
            break
        p, win = sweep.current, sweep._win
        assert p is not None and isinstance(win, SampleWindow), "the compiled loop runs sample windows"
        n = min(sweep.run_length(k), max_samples - k, STRETCH)
        ip = a["ip"]
        ip[9] = win.period
        ip[10:14] = win.search_state()
        searching = bool(ip[13])
        a["fp"][1:3] = p.amplitude, p.w_rad_s
        div = sweep.divergence_state()
        buf = np.empty((5, n))
        done = K.sweep_stretch(a["A"], a["B"], a["C"], a["D"], a["z"], a["held"], ip, a["fp"], a["par"],
                               a["state"], a["diag"], a["pick"], a["rows"], div, win._su, win._sy, win._test,
                               k - sweep._k_start, n, buf, a["work"])
        meas_flag, idx, w = sweep.measuring, p.index, p.w_rad_s
        if done:
            sweep.feed_run(k, buf[1, :done], buf[2, :done], div, (int(ip[11]), int(ip[13])) if searching else None)
        if done < n and not (searching and not ip[13]):   # the sample that trips a guard, fed one by one
            kk = k + done
            if done:
                sweep.excitation(kk)
            r, uin, yout, u, _ = buf[:, done]
            sweep.feed(kk, float(uin), float(yout), command=float(u))
            K.step_plant(a["z"], a["A"], a["B"], a["ip"], a["held"], 0.0 if sweep.aborted else float(u),
                              np.zeros(a["z"].size))
            if sweep.aborted:
                buf[3, done] = 0.0
            done += 1
        if rec is not None:
            rec["k"].append(np.arange(k, k + done))
            rec["excitation"].append(buf[0, :done])
            rec["command"].append(buf[3, :done])
            rec["output"].append(buf[4, :done])
            rec["point_index"].append(np.full(done, idx))
            rec["measuring"].append(np.full(done, meas_flag))
            rec["w_rad_s"].append(np.full(done, w))
        k += done
        if on_event is not None and sweep.events:
            for ev in sweep.pop_events():
                on_event(*ev)
    sim.load_kernel_state(a["z"], float(a["held"][0]), k)
    if not sweep.finished:
        sweep.abort(f"sample budget {max_samples} exhausted", k)
    if on_event is not None:
        for ev in sweep.pop_events():
            on_event(*ev)


__all__ = ["simulate_sweep", "Recording", "STRETCH"]
