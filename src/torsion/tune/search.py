"""The robust tuning: the gains that minimize the worst TR magnitude change over a plant set,
subject to margins on every plant.

    minimize    max_i  tr_mag_change_db(law(x), plant_i)
    subject to  every plant i: sampled loop stable (max |pole z| < 1), gain margin >= GM,
                phase margin >= PM, |command| of a reference step <= the limit (when one is given)

scipy's ``differential_evolution`` searches the box of :mod:`torsion.tune.space` (global, no
gradients: the worst case of a max-minus-min figure is not smooth), its constraints handled by its
own feasibility rules, started from the starting design. The figures are the campaign's
(:mod:`torsion.tune.loops`). The worst case is taken over an active subset of the plants, which
grows: each round's result is checked on every plant, and the plants where it is worst or breaks
a constraint join the subset for the next round (started from the last result, with half the
generations), until the result holds on all of them (an outer loop of scenarios around scipy's
optimizer, not an optimizer of its own).
"""
from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from torsion.laws.base import LinearLaw
from torsion.laws.config import build_law
from torsion.tune.loops import Figures, LoopSet
from torsion.tune.space import Space

#: a margin that is not there (no crossing) counts as this much in the constraints (dB, deg)
_NO_CROSSING = 1e3


CONSTRAINTS = ("stability", "gain_margin", "phase_margin", "command_limit", "bandwidth")


@dataclasses.dataclass(frozen=True)
class Requirements:
    gain_margin_db: float = 6.0
    phase_margin_deg: float = 30.0
    command_limit: float = 0.0      # |command| of the reference step, command unit; 0 = not constrained
    min_bandwidth_rad_s: float = 0.0   # -3 dB bandwidth of r -> th_a on every plant; 0 = not constrained

    def slacks(self, figs: Sequence[Figures]) -> np.ndarray:
        """(plants, 5): stability, gain margin, phase margin, command, bandwidth slack (>= 0 holds;
        the bandwidth's relative, in log10)."""
        out = np.empty((len(figs), len(CONSTRAINTS)))
        for i, f in enumerate(figs):
            out[i, 0] = (1.0 - 1e-9) - f.max_abs_pole_z
            out[i, 1] = min(f.gain_margin_db, _NO_CROSSING) - self.gain_margin_db
            out[i, 2] = min(f.phase_margin_deg, _NO_CROSSING) - self.phase_margin_deg
            out[i, 3] = (self.command_limit - f.max_abs_command) if self.command_limit > 0 else 1.0
            out[i, 4] = (math.log10(max(f.bandwidth_rad_s, 1e-300) / self.min_bandwidth_rad_s)
                         if self.min_bandwidth_rad_s > 0 else 1.0)
        out[~np.isfinite(out)] = -_NO_CROSSING
        return out


@dataclasses.dataclass
class Outcome:
    config: dict[str, Any]          # the tuned controller configuration (build_law keys)
    x: np.ndarray
    figures: list[Figures]          # on every plant
    feasible: bool
    rounds: int
    evaluations: int
    active: list[int]               # the plants the last round's worst case was taken over
    wall_s: float
    message: str


def law_of(space: Space, x: np.ndarray) -> LinearLaw:
    law = build_law(space.config(x))
    assert isinstance(law, LinearLaw)
    return law


def worst(figs: Sequence[Figures]) -> float:
    return float(max(f.tr_mag_change_db for f in figs))


def tune(space: Space, loops: LoopSet, req: Requirements, start: dict[str, Any], *, seed: int = 1,
         maxiter: int = 40, popsize: int = 8, rounds: int = 6, first: int = 8,
         log: Callable[[str], None] | None = None) -> Outcome:
    """Tune ``space`` over ``loops`` (see the module docstring), starting from config ``start``."""
    import scipy.optimize
    t0 = time.perf_counter()
    command = req.command_limit > 0
    x0 = space.coordinates(start)
    base = loops.figures(law_of(space, x0), command=command)
    # the first subset: the starting design's worst plants by TR and by each constraint
    s0 = req.slacks(base)
    order = [int(i) for i in np.argsort([-f.tr_mag_change_db for f in base])[:first]]
    for c in range(len(CONSTRAINTS)):
        order += [int(i) for i in np.argsort(s0[:, c])[:2]]
    active = sorted(set(order))
    evals = 0
    x_best = x0
    cache: dict[bytes, tuple[float, np.ndarray]] = {}

    def evaluate(x: np.ndarray) -> tuple[float, np.ndarray]:
        nonlocal evals
        key = np.asarray(x, float).tobytes()
        if key not in cache:
            evals += 1
            try:
                figs = loops.figures(law_of(space, x), active, command=command)
            except (ValueError, np.linalg.LinAlgError, ArithmeticError):
                cache[key] = (_NO_CROSSING, np.full(len(CONSTRAINTS), -_NO_CROSSING))
            else:
                obj = worst(figs)
                cache[key] = (obj if math.isfinite(obj) else _NO_CROSSING, req.slacks(figs).min(axis=0))
        return cache[key]

    def objective(x: np.ndarray) -> float:
        return evaluate(x)[0]

    def slack(x: np.ndarray) -> np.ndarray:
        return evaluate(x)[1]

    con = scipy.optimize.NonlinearConstraint(slack, 0.0, np.inf)
    figs_all = base
    r = 0
    for r in range(1, rounds + 1):
        cache.clear()
        res = scipy.optimize.differential_evolution(
            objective, scipy.optimize.Bounds(*np.array(space.bounds).T), constraints=con, x0=x_best, seed=seed + r,
            maxiter=maxiter if r == 1 else max(3, maxiter // 2), popsize=popsize, polish=False, tol=1e-3,
            init="latinhypercube")
        x_best = np.asarray(res.x, float)
        figs_all = loops.figures(law_of(space, x_best), command=command)
        sl = req.slacks(figs_all)
        tr = np.array([f.tr_mag_change_db for f in figs_all])
        w_act = max(tr[active])
        new = [i for i in np.argsort(-tr) if tr[i] > w_act + 1e-6 and i not in active][:4]
        new += [int(i) for i in np.flatnonzero(sl.min(axis=1) < 0) if i not in active and i not in new][:4]
        if log:
            log(f"round {r}: worst TR {tr.max():.3f} dB over all {len(loops)} plants "
                f"({w_act:.3f} dB over the {len(active)} in the subset), {evals} evaluations; "
                f"{'adding ' + str(len(new)) + ' plants' if new else 'holds on every plant'}")
        if not new:
            break
        active = sorted(set(active) | {int(i) for i in new})
    feasible = bool(np.all(req.slacks(figs_all) >= 0))
    return Outcome(space.config(x_best), x_best, figs_all, feasible, r, evals, active,
                   time.perf_counter() - t0, str(res.message))
