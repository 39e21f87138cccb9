"""The compiled sample loop: whole stretches of samples of the lockstep loop without the interpreter.

What runs in it is what runs sample by sample elsewhere, the same functions: the plant's exact
ZOH step on :class:`torsion.sim.PlantSim`'s own matrices (delay states, motor electrics, drive
lag, enable), the law's one per-sample function (every linear law:
:func:`torsion.laws.base.lti_update`; SMC: :func:`torsion.laws.smc.smc_update`; the analyzer's
weak loop: :func:`torsion.fr.loop.weak_command`), the injection of
:mod:`torsion.sim.injection` and the sweep's per-sample guards. Callers:
:func:`torsion.fr.simulate.simulate_sweep` (a point's settling and measurement window per call,
the :class:`torsion.fr.sweep.SweepMachine` deciding between them) and
:func:`torsion.laws.simulate.simulate` (a step response).

:mod:`torsion.kernel.jit` owns the compiler switch and the disk cache; :mod:`torsion.kernel.loop`
(numba's, imported on first use) the loops. This module only arranges the arrays and imports
neither.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from torsion.errors import LawError


def signal_index(model: Any, name: str) -> int:
    """Where a law input (a ``needs`` name) sits in the loop's signal vector."""
    ny = len(model.output_names)
    if name == "voltage":
        return ny
    if name.startswith("reference."):
        return ny + 1 + ("position", "velocity", "acceleration").index(name.split(".", 1)[1])
    try:
        return int(model.output_index(name))
    except Exception:
        raise LawError(f"unknown signal {name!r}") from None


def loop_arrays(sim: Any, law: Any, kind: int, injection_code: int = 0, output_index: int = 0) -> dict[str, Any]:
    """The arrays of a PlantSim and a law (a :class:`torsion.laws.base.KernelLaw`, or the weak
    loop's (kp, kd) with kind 0) for :mod:`torsion.kernel.loop`."""
    a = sim.kernel_arrays()
    if kind == 0:
        par, state, diag, pick = np.array(law, float), np.zeros(0), np.zeros(1), np.zeros(0, np.int64)
    else:
        par, state, diag = law.par, law.state, law.diag
        pick = np.array([signal_index(sim.model, n) for n in law.needs], np.int64)
    ny = len(sim.model.output_names)
    m = a["m"]
    used = {int(i) for i in pick if i < ny} | set(range(2 * m)) | {int(output_index)}
    rows = np.array(sorted(used), np.int64)    # the plant outputs read: positions, velocities, the law's, the sweep's
    ip = np.array([a["nx"], a["e0"], int(a["enabled"]), int(a["delayed"]), int(a["has_current"]), a["m"], kind,
                   injection_code, output_index, 1, 0, 0, 0, 0], np.int64)
    fp = np.array([a["volts_per_unit"], 0.0, 0.0, sim.T, 0.0, 0.0, 0.0, 0.0])
    # the loop's signal vector, plant outputs, law inputs and ZOH scratch (held here: the loop borrows them)
    work = (np.zeros(ny + 4), np.zeros(ny), np.zeros(len(pick)), np.zeros(a["z"].size))
    return {"A": a["A"], "B": a["B"], "C": a["C"], "D": a["D"], "z": a["z"], "held": np.array([float(a["u"])]),
            "ip": ip, "fp": fp, "par": np.ascontiguousarray(par, float), "state": state, "diag": diag, "pick": pick,
            "rows": rows, "work": work}


def kernel_law(controller: Any, dt_s: float) -> Any:
    """The controller's :class:`torsion.laws.base.KernelLaw` at dt_s, or None when it has none (any
    callable: it runs sample by sample)."""
    form = getattr(controller, "kernel", None)
    return form(dt_s) if callable(form) else None


def compiled_loop() -> Any:
    """The compiled loops (:mod:`torsion.kernel.loop`): compiled, or loaded from the disk cache, on
    the first call in a process."""
    from torsion.kernel import loop as k
    return k


__all__ = ["signal_index", "loop_arrays", "kernel_law", "compiled_loop"]
