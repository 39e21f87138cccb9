"""Frequency-response analysis, ROS-free (docs/analyzer.md).

- :mod:`plan`: sweep plans (log grid, amplitude schedule, settle/measure, injection) and their validation
- :mod:`lockin`: the stepped-sine estimator (lock-in over whole periods, quality, THD, coherence)
- :mod:`sweep`: the sample-driven sweep state machine the analyzer node wires (guards, refinement, progress)
- :mod:`refine`: resonance / anti-resonance location
- :mod:`loop`: the weak stabilizing loop that keeps an open-loop estimate of a free plant unbiased
- :mod:`broadband`: multisine + H1 / coherence cross-check (scipy.signal.csd / welch)
- :mod:`compare`: analytic model response, ZOH- and delay-aware (python-control)
- :mod:`simulate`: a sweep against the core model (no ROS)
- :mod:`offline`: recompute a sweep from recorded raw signals (bags)
"""
from torsion.fr.errors import EstimateError, PlanError, SweepStateError
from torsion.fr.lockin import PointEstimate, estimate_point, estimate_point_t
from torsion.fr.loop import StabilizingLoop, gains_for
from torsion.fr.plan import INJECTIONS, TIMEBASES, PointSpec, SweepPlan, plan_from_mapping
from torsion.fr.sweep import PointResult, Progress, SweepMachine, SweepResult

__all__ = ["EstimateError", "PlanError", "SweepStateError", "PointEstimate", "estimate_point", "estimate_point_t", "StabilizingLoop",
           "gains_for", "INJECTIONS", "TIMEBASES", "PointSpec", "SweepPlan", "plan_from_mapping", "PointResult", "Progress",
           "SweepMachine", "SweepResult"]
