"""A sweep of the continuous sliding-mode loop (:mod:`torsion.laws.smc_continuous`, Eq. 56 solved
exactly between switches): the same :class:`torsion.fr.sweep.SweepMachine` as every other sweep, fed
the exact solution at the plan's sample instants, a block of samples at a time up to the point's
next decision (the end of settling, maybe extended; the end of the point).
"""
from __future__ import annotations

from typing import TYPE_CHECKING, cast

from torsion.errors import LawError
from torsion.fr.plan import SweepPlan
from torsion.fr.results import SweepResult
from torsion.fr.sweep import SweepMachine
from torsion.laws.smc import SMCLaw
from torsion.laws.smc_continuous import BLOCK, ContinuousSMC
from torsion.model import ChainModel

if TYPE_CHECKING:
    from torsion.fr.plan import PointSpec


def sweep_continuous(model: ChainModel, law: SMCLaw, plan: SweepPlan, *, substeps: int = 16,
                     max_samples: int = 50_000_000) -> tuple[SweepResult | None, ContinuousSMC]:
    """The plan's reference sweep (injection ``reference``) of the continuous law: the same
    :class:`~torsion.fr.sweep.SweepMachine` (schedule, adaptive settling, lock-in, guards) as
    every other sweep, fed with the exact solution at the plan's sample instants.
    Returns (SweepResult, ContinuousSMC)."""
    if plan.injection != "reference":
        raise LawError("the continuous SMC is swept on its reference (injection 'reference')")
    sim = ContinuousSMC(model, law, plan.dt_s, substeps)
    sweep = SweepMachine(plan, output_name="position[0]", input_name="reference")
    cur, k_start = None, 0
    k = 0
    while not sweep.finished and k < max_samples:
        r = sweep.excitation(k)
        if sweep.finished:
            break
        p = cast("PointSpec", sweep.current)  # a point is current until the sweep is finished
        if p.index != cur:            # a new point (adaptive settling replaces the spec, same index)
            cur, k_start = p.index, k
            sim.start_point(p.w_rad_s, p.amplitude)
        # up to the point's next decision (end of settling: maybe extended; end of the point)
        edge = k_start + (p.settle_samples if k < k_start + p.settle_samples else p.total_samples)
        y, u = sim.block(max(1, min(edge - k, BLOCK)))
        for i in range(y.size):
            if i:
                r = sweep.excitation(k + i)
            sweep.feed(k + i, r, float(y[i]), command=float(u[i]))
            if sweep.aborted:
                break
        k += y.size
    if not sweep.finished:
        sweep.abort(f"sample budget {max_samples} exhausted", k)
    return sweep.result, sim


__all__ = ["sweep_continuous"]
