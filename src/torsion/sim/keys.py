"""The plant node's parameters: name -> (default, meaning with unit), what may change while it runs,
and their checks. One schema, read by the plant node (which declares these) and by the tools that
write its parameters, as torsion.fr.keys is the analyzer's.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

PLANT_KEYS: dict[str, tuple[Any, str]] = {
    "params": ("lofaro2008", "parameter set: built-in name or YAML file (see `torsion model --help`)"),
    "input": ("torque", "plant input: torque (torque units) | voltage (V) | duty (-1..1)"),
    "mode": ("lockstep", "lockstep | realtime"),
    "control_period_s": (1e-3, "command update and State period, s"),
    "integration_step_s": (0.0, "ZOH sub-step, s; must divide control_period_s (0 = the period; exact either way)"),
    "command_timeout_s": (2.0, "wall-clock s without a valid command: lockstep pauses and says so, realtime holds 0"),
    "command_limit": (0.0, "saturation of |command| in the input's unit (0 = none; duty is always limited to 1)"),
    "joint_states_every": (10, "publish sensor_msgs/JointState every N samples (0 = never); it is for "
                               "visualization tools and costs the lockstep loop a DDS write on its critical path"),
    "duration_s": (0.0, "stop (exit 0) after this much simulated time, s (0 = run forever)"),
    "publish_clock": (True, "publish /clock (simulated time) for use_sim_time nodes"),
    "wait_for_subscribers": (1, "start once `state` has this many subscribers (matched readers), e.g. 2 for "
                                "controller + recorder, so a recorder misses nothing: lockstep publishes State 0 "
                                "(and waits for a command publisher too), realtime starts its clock (0: at once)"),
    "rt_priority": (0, "realtime: SCHED_FIFO priority of the tick (0 = normal scheduling); when refused "
                       "the plant says so and runs at normal priority"),
    "stats_file": ("", "write the run's figures to this JSON file when duration_s is reached (samples, t_s, "
                       "wall_s, steps_per_s, commands rejected/saturated/stale; realtime also the tick figures: "
                       "period jitter p50/p99/max in us, missed periods, scheduling; '' = only the log lines)"),
}

#: what may change while the plant runs (``ros2 param set``), and from when
PLANT_LIVE: dict[str, str] = {
    "joint_states_every": "from the next sample (0 stops JointState)",
    "command_limit": "from the next command (the saturation and rejection counters go on)",
    "command_timeout_s": "at once (the next watchdog look)",
    "duration_s": "from the next sample (a duration already passed ends the run at the next step)",
}


def check_plant_params(p: Mapping[str, Any], error: Callable[[str, str], Exception]) -> None:
    """The plant's checks of its parameter values, at start-up and before a change at run time;
    ``error(name, text)`` makes the exception."""
    if p["mode"] not in ("lockstep", "realtime"):
        raise error("mode", f"must be lockstep or realtime, got {p['mode']!r}")
    for name in ("joint_states_every", "duration_s", "command_limit", "wait_for_subscribers"):
        if not p[name] >= 0:
            raise error(name, f"must be >= 0, got {p[name]!r}")
    if not p["command_timeout_s"] > 0:
        raise error("command_timeout_s", f"must be > 0 s, got {p['command_timeout_s']!r}")


__all__ = ["PLANT_KEYS", "PLANT_LIVE", "check_plant_params"]
