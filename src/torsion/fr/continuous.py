"""A sweep of the continuous sliding-mode loop (:mod:`torsion.laws.smc_continuous`, Eq. 56 solved
exactly between switches): the same :class:`torsion.fr.sweep.SweepMachine` as every other sweep,
asking for the blocks of samples it needs (``seekable``: a settled test's two periods, the
measurement window, as for the closed-form sweeps of :mod:`torsion.fr.blocksim`); the exact
solution runs compiled through every sample of the point up to each block's end, in one call.

The solution is sequential: it goes through every sample of a point, and the next point starts
from the state the last one ended in (as a sample-by-sample sweep). The machine's settled tests
step forward period by period at these plans' lengths (up to ``max_settle_s``; a test before the
solution's position restarts the point from its first sample). As in the closed-form sweeps, the
guards see the samples the machine reads (each settled test's, the measurement window) and the
divergence guard is not evaluated.
"""
from __future__ import annotations

import numpy as np
from threadpoolctl import threadpool_limits

from torsion.errors import LawError
from torsion.fr.plan import SweepPlan
from torsion.fr.results import SweepResult
from torsion.fr.sweep import SweepMachine
from torsion.laws.smc import SMCLaw
from torsion.laws.smc_continuous import ContinuousSMC
from torsion.model import ChainModel


def sweep_continuous(model: ChainModel, law: SMCLaw, plan: SweepPlan, *, substeps: int = 16,
                     max_samples: int = 50_000_000,
                     record_switches: int = 0) -> tuple[SweepResult | None, ContinuousSMC]:
    """The plan's reference sweep (injection ``reference``) of the continuous law: the same
    :class:`~torsion.fr.sweep.SweepMachine` (schedule, adaptive settling, lock-in, guards) as
    every other sweep, fed with the exact solution at the plan's sample instants.
    Returns (SweepResult, ContinuousSMC)."""
    if plan.injection != "reference":
        raise LawError("the continuous SMC is swept on its reference (injection 'reference')")
    sim = ContinuousSMC(model, law, plan.dt_s, substeps, record_switches)
    sweep = SweepMachine(plan, output_name="position[0]", input_name="reference", seekable=True)
    with threadpool_limits(1):        # small matrices (7 x 7, the settled tests' fits): BLAS threads only wait
        _run(sweep, sim, max_samples)
    return sweep.result, sim


def _run(sweep: SweepMachine, sim: ContinuousSMC, max_samples: int) -> None:
    point: int | None = None
    z0 = sim.z.copy()
    j = base = 0                      # the solution is at sample j of the point; y, u hold samples base..j-1
    y = u = np.empty(0)
    simulated = 0
    while (b := sweep.want()) is not None:
        if b.k0 != point or b.start < base:
            if b.k0 != point:         # a new point starts where the last one ended
                if point is not None and b.k0 - point != j:
                    raise LawError(f"continuous SMC: point at sample {b.k0}, the solution is at {point + j}")
                point, z0 = b.k0, sim.z.copy()
            else:                     # a block before what is kept: the point again from its start
                sim.z[:] = z0
            sim.start_point(b.spec.w_rad_s, b.spec.amplitude)
            j = base = 0
            y = u = np.empty(0)
        n_new = max(0, b.stop - j)
        if simulated + n_new > max_samples:
            sweep.abort(f"sample budget {max_samples} exhausted", b.k0 + j)
            break
        yn, un = sim.block(n_new)
        simulated += n_new
        if b.start < j:               # keep what the block needs of the samples already there
            y, u = np.concatenate([y[b.start - base:], yn]), np.concatenate([u[b.start - base:], un])
            base = b.start
        else:
            y, u, base = yn, un, j
        j += n_new
        i = b.index - base
        s = b.spec
        sweep.feed_block(b, s.amplitude * np.sin(s.w_rad_s * b.index * s.dt_s), y[i], command=u[i])


__all__ = ["sweep_continuous"]
