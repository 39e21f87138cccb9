"""One campaign member: a plant (the nominal set with the varied parameters set), a law with its
gains (built on the *nominal* set: a design does not know the true plant), and its figures
(torsion.figures, the functions ``torsion report thesis`` calls).

:func:`run_member` is pure (same member, same row, on any worker) and never raises: a member that
fails is a row with ``stable`` false (or null when unknown) and its ``reason``:

    unstable: ...   a sampled-loop pole outside the unit circle, or a simulated response diverged
    guard: ...      a sweep stopped by its guards (output or command limit, divergence growth)
    parameter: ...  the sampled parameters are not a valid plant (e.g. a negative inertia drawn)
    nodes: ...      --through-nodes: the composed run gave no result (the container's exit and last error)
    error: ...      anything else (solver error), with its type
"""
from __future__ import annotations

import dataclasses
import math
import os
import socket
import time
from typing import TYPE_CHECKING, Any

from torsion import params as params_mod
from torsion.campaign.columns import FIGURES
from torsion.campaign.spec import FigureSettings, plant_params

if TYPE_CHECKING:
    from torsion.params import DriveParams


@dataclasses.dataclass(frozen=True)
class Member:
    index: int
    law: str                      # the spec entry's name
    law_kind: str
    dt_s: float
    gains: dict[str, Any]         # the given gains of this combination
    plant: dict[str, float]       # varied path -> value, nominal units
    nominal: dict[str, Any]       # params.to_mapping of the nominal set
    nominal_ref: str              # how build_law finds the nominal set (its defaults written as 0)
    figures: FigureSettings
    nodes_dir: str = ""           # --through-nodes: the members' folder (DIR/members); "" = core computation


def command_unit(law_mode: str, units: str) -> str:
    if law_mode == "torque":
        return "oz-in" if units == "oz-in" else "N m"
    return {"voltage": "V", "duty": "duty"}.get(law_mode, law_mode)


def plant_of(m: Member) -> params_mod.DriveParams:
    return plant_params(m.nominal, m.plant, f"member{m.index}")


def _clean(v: Any) -> Any:
    if isinstance(v, float) and math.isnan(v):
        return None
    return v


def compute(m: Member, law: Any, p: DriveParams) -> dict[str, Any]:
    """The figures of member ``m`` (law built, plant valid); raises on a solver error."""
    from torsion import figures as F
    fs = m.figures
    out: dict[str, Any] = {}
    linear = F.is_linear(law)
    method = "nodes" if m.nodes_dir else fs.method if fs.method != "auto" else ("analytic" if linear else "swept")
    out["method"] = method
    ol = F.open_loop_figures(p, fs.open_loop)
    out.update({k: v for k, v in ol.items() if not k.startswith("model_")})
    if linear:
        out.update(F.stability_figures(p, law, m.dt_s))
        if out["stability"] == "unstable":
            s = out["rightmost_pole_re_1_s"]
            out.update(stable=False, reason=f"unstable: largest |pole z| {out['max_abs_pole_z']:.9g} "
                                            f"(rightmost pole real part {s:.6g} 1/s)")
            return out
    if method == "nodes":
        from torsion.campaign.nodes import node_response
        resp = node_response(m, p, law)
    else:
        resp = F.analytic_response(p, law, m.dt_s) if method == "analytic" else \
            F.swept_response(p, law, m.dt_s, fs.sweep)
    try:
        out.update(F.tr_figures(resp, ol, fs.points))
    except F.SweepAborted as err:
        out.update(stable=False, stability="unstable", reason=f"guard: {err}")
        return out
    try:
        out.update(F.step_figures(p, law, m.dt_s, amplitude=fs.step_amplitude_rad,
                                  rate_loop=out.get("stability") == "marginal", duration_s=fs.step_duration_s,
                                  max_duration_s=fs.step_max_duration_s))
    except F.Diverged as err:
        out.update(stable=False, stability="unstable", reason=f"unstable: {err}")
        return out
    if not linear:
        out["stability"] = "bounded"
    out.update(stable=True, reason="")
    return out


def run_member(m: Member, run: int = 1) -> dict[str, Any]:
    """The member's row (see torsion.campaign.columns); never raises."""
    from torsion.errors import TorsionError
    from torsion.laws.config import LAW_KEYS, build_law
    t0 = time.perf_counter()
    row: dict[str, Any] = {"member": m.index, "law": m.law, "law_kind": m.law_kind, "dt_s": m.dt_s, **m.plant}
    cfg = {k: d for k, (d, _) in LAW_KEYS[m.law_kind].items()}
    cfg.update(m.gains)
    row.update(cfg)
    row.update(dict.fromkeys(FIGURES))
    row.update(stable=None, reason="", method=None, command_unit=None)
    try:
        law = build_law({"law": m.law_kind, "params": m.nominal_ref, **m.gains})
        row["command_unit"] = command_unit(law.mode, m.nominal["units"])
    except TorsionError as err:
        row.update(stable=None, reason=f"law: {err}")
        law = None
    if law is not None:
        try:
            p = plant_of(m)
        except TorsionError as err:
            row.update(stable=None, reason=f"parameter: {err}")
        else:
            try:
                row.update(compute(m, law, p))
            except TorsionError as err:    # a node run without a result (nodes: container exited, time-out)
                row.update(stable=None, reason=str(err) if str(err).startswith("nodes:") else
                           f"error: {type(err).__name__}: {' '.join(str(err).split())}")
            except Exception as err:       # a member's failure is its row, not the campaign's crash
                row.update(stable=None, reason=f"error: {type(err).__name__}: {' '.join(str(err).split())}")
    row = {k: _clean(v) for k, v in row.items()}
    row.update(compute_s=time.perf_counter() - t0, worker=f"{socket.gethostname()}:{os.getpid()}", run=run)
    return row
