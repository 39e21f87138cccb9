"""Frequency-response analysis, ROS-free (docs/analyzer.md).

- :mod:`plan`: sweep plans (log grid, amplitude schedule, settle/measure, injection) and their validation
- :mod:`lockin`: the stepped-sine estimator (lock-in over whole periods, quality, THD, coherence)
- :mod:`sweep`: :class:`SweepMachine`, the one sweep orchestrator (the analyzer node, the core and the block
  simulations drive it: sample by sample or by blocks); guards, events, progress
- :mod:`schedule`: which point comes next (base grid, amplitude scheduling, refinement), unwrap, planned total
- :mod:`windows`: one point on each timebase (samples, stamps): excitation, settling, window, estimate
- :mod:`results`: PointResult, Progress, SweepResult
- :mod:`refine`: resonance / anti-resonance location (candidates, golden-section search)
- :mod:`loop`: the weak stabilizing loop that keeps an open-loop estimate of a free plant unbiased
- :mod:`broadband`: multisine + H1 / coherence cross-check (scipy.signal.csd / welch)
- :mod:`compare`: analytic model response, ZOH- and delay-aware (python-control)
- :mod:`session`: :class:`AnalyzerSession`, the analyzer's per-sample work (the node and :mod:`simulate` drive it)
- :mod:`simulate`: a sweep against the core model (no ROS), sample by sample
- :mod:`blocksim`: closed-form sweeps of linear sampled loops, fed to the machine by blocks
- :mod:`offline`: recompute a sweep from recorded raw signals (bags)
"""
from torsion.fr.errors import EstimateError, PlanError, SweepStateError
from torsion.fr.lockin import PointEstimate, estimate_point, estimate_point_t
from torsion.fr.loop import StabilizingLoop, gains_for
from torsion.fr.plan import INJECTIONS, TIMEBASES, PointSpec, SweepPlan, plan_from_mapping
from torsion.fr.results import PointResult, Progress, SweepResult
from torsion.fr.sweep import SweepMachine

__all__ = ["EstimateError", "PlanError", "SweepStateError", "PointEstimate", "estimate_point", "estimate_point_t",
           "StabilizingLoop", "gains_for", "INJECTIONS", "TIMEBASES", "PointSpec", "SweepPlan", "plan_from_mapping",
           "PointResult", "Progress", "SweepMachine", "SweepResult"]
