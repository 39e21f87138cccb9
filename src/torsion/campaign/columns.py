"""The results table's columns (one row per member): names, Arrow types, units, and which way
is worse (for the summaries' worst case).

    member, law, law_kind, dt_s           which member (law = the spec entry's name)
    <path> for each varied parameter      e.g. inertias[1], couplers[0].stiffness (the nominal set's units)
    <gain> for each gain of each law      every gain the law ran with (given or default, LAW_KEYS' units)
    FIGURES                               torsion.figures' names (``torsion report thesis --json``'s)
    stable, reason                        stable: no sampled-loop pole outside the unit circle (linear
                                          laws) / the simulated responses stayed bounded (others);
                                          reason: "" or why the member failed (unstable, guard, error)
    method, command_unit                  how the TR figures were found; the unit of max_abs_command
    compute_s, worker, run                wall seconds of the member, the worker, the invocation (1, 2, ...
                                          after --resume) that computed it: bookkeeping, not results
"""
from __future__ import annotations

from typing import Any

import pyarrow as pa

#: figure -> (arrow type, unit, worse: "high" | "low" | None)
FIGURES: dict[str, tuple[pa.DataType, str, str | None]] = {
    "stability": (pa.string(), "", None),
    "max_abs_pole_z": (pa.float64(), "", "high"),
    "rightmost_pole_re_1_s": (pa.float64(), "1/s", "high"),
    "gain_margin_db": (pa.float64(), "dB", "low"),
    "gain_margin_w_rad_s": (pa.float64(), "rad/s", None),
    "phase_margin_deg": (pa.float64(), "deg", "low"),
    "phase_margin_w_rad_s": (pa.float64(), "rad/s", None),
    "w_ar_rad_s": (pa.float64(), "rad/s", None),
    "w_r_rad_s": (pa.float64(), "rad/s", None),
    "open_loop_peak_to_dip_db": (pa.float64(), "dB", None),
    "open_loop_db_separation_db": (pa.float64(), "dB", None),
    "tr_mag_change_db": (pa.float64(), "dB", "high"),
    "tr_phase_change_deg": (pa.float64(), "deg", "high"),
    "closed_loop_db_separation_db": (pa.float64(), "dB", None),
    "closed_loop_slope_order": (pa.int64(), "", None),
    "settling_time_s": (pa.float64(), "s", "high"),
    "overshoot_pct": (pa.float64(), "%", "high"),
    "max_abs_command": (pa.float64(), "command unit", "high"),
    "step_duration_s": (pa.float64(), "s", None),
    "measured_points": (pa.int64(), "", None),
}
#: the figures the summaries and report.md tabulate
SUMMARY = ("tr_mag_change_db", "tr_phase_change_deg", "gain_margin_db", "phase_margin_deg", "settling_time_s",
           "overshoot_pct", "max_abs_command")
HEAD = {"member": pa.int64(), "law": pa.string(), "law_kind": pa.string(), "dt_s": pa.float64()}
TAIL = {"stable": pa.bool_(), "reason": pa.string(), "method": pa.string(), "command_unit": pa.string(),
        "compute_s": pa.float64(), "worker": pa.string(), "run": pa.int64()}
BOOKKEEPING = ("compute_s", "worker", "run")


def unit_of(name: str) -> str:
    return FIGURES[name][1] if name in FIGURES else ""


def gain_type(values: list[Any]) -> pa.DataType:
    vals = [v for v in values if v is not None]
    if all(isinstance(v, bool) for v in vals):
        return pa.bool_()
    if all(isinstance(v, str) for v in vals):
        return pa.string()
    if all(isinstance(v, (list, tuple)) for v in vals):
        return pa.list_(pa.float64())
    return pa.float64()


def schema(varied: tuple[str, ...], gains: dict[str, pa.DataType]) -> pa.Schema:
    fields = [pa.field(k, t) for k, t in HEAD.items()]
    fields += [pa.field(p, pa.float64()) for p in varied]
    fields += [pa.field(g, t) for g, t in gains.items()]
    fields += [pa.field(k, t[0]) for k, t in FIGURES.items()]
    fields += [pa.field(k, t) for k, t in TAIL.items()]
    return pa.schema(fields)
