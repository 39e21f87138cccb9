"""The analyzer node's parameters: name -> (default, meaning with unit).

One schema, read by the analyzer node (which declares these) and by ``torsion sweep`` (which checks
a run file's ``sweep:`` section against it without ROS), as torsion.laws.config is the laws'.
"""
from __future__ import annotations

from typing import Any

ANALYZER_KEYS: dict[str, tuple[Any, str]] = {
    "injection": ("plant_input", "plant_input | reference | controller_output"),
    "excitation": ("stepped", "stepped (stepped sine) | chirp (periodic log chirp survey, H1 on the DFT bins)"),
    "chirp_resolution_rad_s": (2.0, "chirp: bin spacing, rad/s (the sweep lasts 2 pi / this s)"),
    "chirp_settle_sweeps": (1, "chirp: sweeps before the measurement (periodic steady state)"),
    "chirp_sweeps": (2, "chirp: measured sweeps (>= 2: the coherence compares them)"),
    "input": ("torque", "command kind the plant takes: torque | voltage | duty (plant_input, controller_output)"),
    "control_period_s": (1e-3, "loop period, s; timebase samples: must equal State.dt_s; stamps: the nominal period"),
    "timebase": ("samples", "samples (uniform, lockstep) | stamps (State header stamps: non-uniform sampling, "
                            "the rig)"),
    "dt_factor": (2.0, "stamps: abort a point whose median sample time is not within this factor of control_period_s"),
    "output": ("position[0]", "measured output: position[i] | velocity[i] | current"),
    "w_min_rad_s": (20.0, "grid start, rad/s"),
    "w_max_rad_s": (1000.0, "grid end, rad/s (below pi / control_period_s)"),
    "points_per_decade": (20.0, "log grid density, points per decade"),
    "frequencies_rad_s": ("", "explicit comma-separated frequencies, rad/s (overrides the grid)"),
    "amplitude": (0.05, "excitation amplitude, in the injection point's unit (torque units, V, duty, rad)"),
    "amplitude_schedule": ("", "w_rad_s:amplitude pairs, comma-separated, interpolated log-log ('' = constant)"),
    "settle_periods": (4.0, "settling before each measurement, periods (the longer of this and settle_s)"),
    "settle_s": (0.5, "settling before each measurement, s"),
    "settle_tol": (1e-3, "adaptive settling: relative change of the response between the last two periods (0 = off)"),
    "max_settle_s": (5.0, "upper bound of adaptive settling, s"),
    "measure_periods": (4, "minimum whole periods integrated per point"),
    "refine": (True, "locate resonance and anti-resonance after the grid"),
    "refine_tol": (1e-3, "relative bracket width where refinement stops (1e-3 = 0.1 %)"),
    "output_limit": (0.0, "guard: |output| limit in its unit (0 = off)"),
    "command_limit": (0.0, "guard: |command| limit in the command's unit (0 = off)"),
    "divergence_growth": (1e3, "guard: abort when an excitation period's output peak exceeds this x the first"),
    "output_target": (0.0, "amplitude scheduling: aim for this output amplitude from the last point's gain (0 = off)"),
    "amplitude_max": (0.0, "upper bound of scheduled amplitude (0 = none)"),
    "params": ("lofaro2008", "parameter set for the weak loop's gains (loop_w_rad_s > 0)"),
    "loop_w_rad_s": (20.0, "plant_input: weak PD loop rigid-body pole frequency, rad/s (0 = use loop_kp/loop_kd)"),
    "loop_zeta": (1.0, "plant_input: weak PD loop damping ratio"),
    "loop_kp": (0.0, "plant_input: weak loop position gain, command units per rad (when loop_w_rad_s = 0)"),
    "loop_kd": (0.0, "plant_input: weak loop velocity gain, command units per rad/s (when loop_w_rad_s = 0)"),
    "result_file": ("", "also write the result as JSON here ('' = no): after every point (status running; "
                        "atomically replaced) and at the end"),
    "wait_subscribers": (0, "before starting, wait (up to 20 s) until excitation, and command or reference when "
                            "this node publishes them, have this many subscribers (1 = a recorder is listening)"),
    "start_delay_s": (0.0, "hold the answer to the first State this long (wall s) and until `state` has "
                           "1 + wait_subscribers subscribers, so a recorder matches the plant first (lockstep: "
                           "nothing is lost)"),
    "linger_s": (0.5, "wall-clock s to keep answering (zero) after the sweep, so results are delivered"),
    "progress_every_s": (10.0, "log a progress line at least this often (wall s) within a long point"),
}

#: what may change while a stepped sweep runs (``ros2 param set``): how each point is excited, settled
#: and guarded (from the next point on; the guards at once), not which points there are
NEXT_POINT = "stepped sweep: from the next point on (the point being measured keeps its own)"
ANALYZER_LIVE: dict[str, str] = {
    **dict.fromkeys(("amplitude", "amplitude_schedule", "output_target", "amplitude_max", "settle_periods",
                     "settle_s", "settle_tol", "max_settle_s"), NEXT_POINT),
    **dict.fromkeys(("output_limit", "command_limit", "divergence_growth"),
                    "stepped sweep: at once (the guard of the point being measured too)"),
    "progress_every_s": "at once", "linger_s": "at once (while the sweep runs)"}

__all__ = ["ANALYZER_KEYS", "ANALYZER_LIVE"]
