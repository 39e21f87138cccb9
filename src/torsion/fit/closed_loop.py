"""Identification with the controller in place: the plant from a closed-loop sweep (reference injection).

Indirect ("two-stage") identification. The analyzer injects r at the controller's reference; the bag
holds r (Excitation), the plant output y = th_a (State) and the command u (Command). Both are
estimated against the injected r over the same measurement window, with the same estimator as every
sweep (:func:`torsion.fr.offline.recompute`, ``signals``: the lock-in, or the stamp estimator on the
rig), and the plant is their ratio

    P(j w) = S_yr / S_ur = (Y/R) / (U/R)         (rad per command unit: rad/duty on the rig)

r is the one signal the loop does not feed back, so noise and disturbances that the loop returns to
u do not correlate with it (y/u taken directly, against an input the loop shaped from the noise, is
biased towards -1/C). On one stepped-sine bin the ratio is numerically Y/U of that window; what the
two stages add is the coherence of each against r, and the check of the controller below.

**Coherence.** c_y and c_u are the per-period coherences of y and of u with r (P periods, as the
open-loop path has them); the ratio's relative variance is the sum of the two,

    (1 - c) / c = (1 - c_y) / c_y + (1 - c_u) / c_u

and this c (<= min(c_y, c_u)) is the point's coherence: its weight and the floor
(:data:`torsion.fit.data.COHERENCE_FLOOR`) are the open-loop path's. Where a coherence is not defined
(the stamp estimator needs 4 samples a period in each segment: on the rig at 7.5 ms, above ~210 rad/s)
the point is weighted by the qualities instead, their relative variances 10^(-q/10) summed the same way.

**The known controller.** The law that ran (its parameters from ``--controller FILE`` or from the
bag's run recipe, metadata.yaml ``custom_data`` ``torsion.recipe``) is built with
:func:`torsion.laws.build_law`; its LTI (:meth:`torsion.laws.base.LinearLaw.lti`) gives the response
C_j(z) from each of its inputs v_j to the command, at z = e^{j w dt} (dt the State's median
period: the law steps once per State). The command it should have sent is

    (U/R)_pred = sum_j C_j(z) (V_j/R),   V_j/R = 1 (reference.position), j w (reference.velocity),
                 -w^2 (reference.acceleration; the analyzer sends r's exact derivatives), and for a
                 measured input (position[i], velocity[i], current) its State field estimated
                 against r in the same window

i.e. u/r = C_r - C_y (y/r) for a law on th_a alone. The largest mismatch ln((U/R) / (U/R)_pred), in
dB and deg, over the points that are fitted, is reported; past :data:`CHECK_TOLERANCE_DB` or
:data:`CHECK_TOLERANCE_DEG` the bag is refused (the controller given is not the one that ran, or the
command was clipped, or the loop was not in steady state). A static law (P, PD) makes the relation
exact sample by sample, so the right controller leaves rounding only; a dynamic one (a notch)
leaves what the settling leaves of its transient.
"""
from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from torsion import lti
from torsion.errors import TorsionError
from torsion.fit.errors import FitError

#: refuse a closed-loop bag whose command differs from the known controller's by more than this, dB ...
CHECK_TOLERANCE_DB = 1.0
#: ... or by more than this, deg (at any fitted point)
CHECK_TOLERANCE_DEG = 10.0
#: metadata.yaml custom_data key of the run recipe (a JSON string: controller, params, sweep)
RECIPE_KEY = "torsion.recipe"
#: the command's name among a point's ``signals``
COMMAND = "command"
_REFERENCE_INPUTS = ("reference.position", "reference.velocity", "reference.acceleration")


@dataclasses.dataclass(frozen=True)
class Controller:
    """The law that ran, its flat parameters and where they came from."""

    law: Any                      # torsion.laws.base.LinearLaw
    config: dict[str, Any]
    origin: str                   # "--controller FILE" or "the bag's run recipe (metadata.yaml ...)"

    @property
    def measured_inputs(self) -> tuple[str, ...]:
        """The law's inputs that are State fields (estimated against r from the bag)."""
        return tuple(n for n in self.law.needs if not n.startswith("reference."))


def recipe(metadata: Mapping[str, Any] | None) -> dict[str, Any] | None:
    """The run recipe of a bag's metadata (``custom_data`` ``torsion.recipe``, a JSON string), or None."""
    custom = (metadata or {}).get("custom_data") or {}
    text = custom.get(RECIPE_KEY) if isinstance(custom, Mapping) else None
    if text is None:
        return None
    try:
        doc = json.loads(text) if isinstance(text, str) else text
    except json.JSONDecodeError as err:
        raise FitError(f"metadata.yaml custom_data {RECIPE_KEY} is not JSON ({err})") from None
    if not isinstance(doc, dict):
        raise FitError(f"metadata.yaml custom_data {RECIPE_KEY} is not a JSON object")
    return doc


def controller_config(source: str, metadata: Mapping[str, Any] | None, given: str | None) -> tuple[dict[str, Any],
                                                                                                    str]:
    """(the controller's flat ros__parameters, where from): ``given`` (a controller YAML, or a shipped
    config name) first, else the bag's run recipe; neither: a one-line refusal."""
    from torsion.laws import read_node_yaml
    from torsion.runs.spec import shipped_config
    if given:
        path = Path(given)
        if not path.is_file():
            shipped = shipped_config(given[:-5] if given.endswith(".yaml") else given) if "/" not in given else None
            if shipped is None:
                raise FitError(f"--controller {given}: neither a file nor a shipped controller config")
            path = shipped
        try:
            config = read_node_yaml(path)
        except TorsionError as err:
            raise FitError(f"--controller {given}: {err}") from None
        par = config.get("params")
        if isinstance(par, str) and not Path(par).is_absolute() and (path.parent / par).is_file():
            config["params"] = str((path.parent / par).resolve())   # as torsion sweep reads a run's controller
        return config, f"--controller {given}"
    doc = recipe(metadata)
    if doc is None:
        raise FitError(f"{source}: a closed-loop sweep (reference injection) and the bag records no controller: "
                       f"pass --controller FILE (the controller YAML that ran, e.g. the run folder's controller.yaml)")
    ctl = doc.get("controller")
    if ctl is None:
        raise FitError(f"{source}: the bag's run recipe says open loop (controller null) but the sweep injects at "
                       f"the reference: pass --controller FILE")
    params = ctl.get("parameters") if isinstance(ctl, Mapping) else None
    if not isinstance(params, Mapping):
        raise FitError(f"{source}: the bag's run recipe's controller has no 'parameters' mapping: pass --controller "
                       f"FILE")
    return dict(params), f"the bag's run recipe ({ctl.get('node') or 'controller'})"


def load_controller(source: str, metadata: Mapping[str, Any] | None, given: str | None) -> Controller:
    from torsion.laws import build_law
    from torsion.laws.base import LinearLaw
    config, origin = controller_config(source, metadata, given)
    try:
        law = build_law(config)
    except TorsionError as err:
        raise FitError(f"{source}: the controller from {origin}: {err}") from None
    if not isinstance(law, LinearLaw):
        raise FitError(f"{source}: the controller from {origin} is law {law.name!r}, which is not linear: the "
                       f"controller check needs a law with an LTI (p, notch, lowpass, modal, re_digital)")
    return Controller(law, config, origin)


def input_responses(law: Any, w_rad_s: np.ndarray, dt_s: float) -> dict[str, np.ndarray]:
    """C_j(e^{j w dt}) of the law's LTI from each input to the command (see the module docstring)."""
    k = law.lti(dt_s)
    r = lti.response(k.A, k.B, k.C[0], k.D[0], lti.unit_circle(w_rad_s, dt_s))
    return {name: r[:, j] for j, name in enumerate(k.inputs)}


def reference_ratio(name: str, w_rad_s: np.ndarray) -> np.ndarray:
    """A reference input over r (the analyzer sends r's exact rate and acceleration)."""
    w = np.asarray(w_rad_s, float)
    return {"reference.position": np.ones(w.size, complex), "reference.velocity": 1j * w,
            "reference.acceleration": -(w ** 2) + 0j}[name]


def predicted_command(law: Any, w_rad_s: np.ndarray, dt_s: float,
                      measured: Mapping[str, np.ndarray]) -> np.ndarray:
    """(U/R)_pred: the command the law sends for r, given its measured inputs over r."""
    resp = input_responses(law, w_rad_s, dt_s)
    total = np.zeros(np.asarray(w_rad_s).size, complex)
    for name, c in resp.items():
        total += c * (reference_ratio(name, w_rad_s) if name in _REFERENCE_INPUTS else measured[name])
    return total


def combined_quality_db(q_y: np.ndarray, q_u: np.ndarray) -> np.ndarray:
    """The ratio's quality from its two (relative variances 10^(-q/10) summed), dB."""
    qy, qu = (np.clip(np.asarray(q, float), -300, 300) for q in (q_y, q_u))
    out: np.ndarray = -10 * np.log10(10 ** (-qy / 10) + 10 ** (-qu / 10))
    return out


def combined_coherence(c_y: np.ndarray, c_u: np.ndarray) -> np.ndarray:
    """The ratio's coherence from its two (see the module docstring); NaN where either is."""
    cy, cu = (np.clip(np.asarray(c, float), 1e-12, 1.0) for c in (c_y, c_u))
    out: np.ndarray = 1.0 / (1.0 + (1 - cy) / cy + (1 - cu) / cu)
    return out


@dataclasses.dataclass(frozen=True)
class Check:
    """The controller check: the measured command against the known controller's, per point."""

    w_rad_s: np.ndarray
    mismatch_db: np.ndarray       # 20 log10 |measured / predicted|
    mismatch_deg: np.ndarray      # arg(measured / predicted), wrapped to (-180, 180]
    used: np.ndarray              # bool: the point is fitted (below Nyquist, above the coherence floor)

    def worst(self) -> dict[str, float]:
        u = self.used & np.isfinite(self.mismatch_db) & np.isfinite(self.mismatch_deg)
        if not u.any():
            return {"max_gain_db": math.nan, "max_gain_w_rad_s": math.nan, "max_phase_deg": math.nan,
                    "max_phase_w_rad_s": math.nan}
        g, p = np.where(u, np.abs(self.mismatch_db), -1.0), np.where(u, np.abs(self.mismatch_deg), -1.0)
        ig, ip = int(np.argmax(g)), int(np.argmax(p))
        return {"max_gain_db": float(self.mismatch_db[ig]), "max_gain_w_rad_s": float(self.w_rad_s[ig]),
                "max_phase_deg": float(self.mismatch_deg[ip]), "max_phase_w_rad_s": float(self.w_rad_s[ip])}

    @property
    def passed(self) -> bool:
        """Within the tolerance at every fitted point (no fitted point: nothing to refuse here; the fit then
        refuses for want of points)."""
        w = self.worst()
        if math.isnan(w["max_gain_db"]):
            return True
        return bool(abs(w["max_gain_db"]) <= CHECK_TOLERANCE_DB and abs(w["max_phase_deg"]) <= CHECK_TOLERANCE_DEG)


def check_controller(law: Any, w_rad_s: np.ndarray, dt_s: float, u_r: np.ndarray,
                     measured: Mapping[str, np.ndarray], used: np.ndarray) -> Check:
    pred = predicted_command(law, w_rad_s, dt_s, measured)
    e = np.log(np.asarray(u_r, complex) / pred)
    return Check(np.asarray(w_rad_s, float), e.real * 20 / math.log(10), np.degrees(np.angle(np.exp(1j * e.imag))),
                 np.asarray(used, bool))


def plant_points(points: Sequence[Mapping[str, Any]], measured_inputs: Sequence[str]) -> dict[str, np.ndarray]:
    """From recomputed points (:func:`torsion.fr.offline.recompute` with ``signals``: the command and the
    law's measured inputs): w, Y/R, U/R, P = (Y/R)/(U/R), c_y, c_u, the combined coherence, periods,
    and each measured input over r."""
    w = np.array([p["w_rad_s"] for p in points], float)
    y_r = np.array([p["response"] for p in points], complex)
    u_r = np.array([p["signals"][COMMAND]["response"] for p in points], complex)
    c_y = np.array([_num(p.get("coherence")) for p in points], float)
    c_u = np.array([_num(p["signals"][COMMAND]["coherence"]) for p in points], float)
    with np.errstate(divide="ignore", invalid="ignore"):
        plant = y_r / u_r
    out = {"w_rad_s": w, "y_r": y_r, "u_r": u_r, "plant": plant, "coherence_y": c_y, "coherence_u": c_u,
           "coherence": combined_coherence(c_y, c_u),
           "quality_db": combined_quality_db(np.array([_num(p.get("quality_db")) for p in points], float),
                                             np.array([_num(p["signals"][COMMAND].get("quality_db"))
                                                       for p in points], float)),
           "periods": np.array([_num(p.get("periods")) for p in points], float)}
    for name in measured_inputs:
        out[name] = np.array([p["signals"][name]["response"] for p in points], complex)
    return out


def _num(v: Any) -> float:
    try:
        return math.nan if v is None else float(v)
    except (TypeError, ValueError):
        return math.nan


def summary(ctl: Controller, pts: Mapping[str, np.ndarray], check: Check, source: str) -> dict[str, Any]:
    """The closed-loop section of fit.json for one source."""
    worst = check.worst()
    return {"source": source, "injection": "reference", "estimator": "P = (Y/R) / (U/R)",
            "controller": {"law": ctl.law.name, "from": ctl.origin, "mode": ctl.law.mode,
                           "parameters": {k: v for k, v in ctl.config.items() if isinstance(v, (int, float, str))}},
            "check": {**worst, "tolerance_db": CHECK_TOLERANCE_DB, "tolerance_deg": CHECK_TOLERANCE_DEG,
                      "points": int(check.used.sum()), "passed": check.passed},
            "points": [{"w_rad_s": float(w), "coherence_y": float(cy), "coherence_u": float(cu),
                        "command_mismatch_db": float(md), "command_mismatch_deg": float(mp), "fitted": bool(us)}
                       for w, cy, cu, md, mp, us in zip(pts["w_rad_s"], pts["coherence_y"], pts["coherence_u"],
                                                        check.mismatch_db, check.mismatch_deg, check.used)]}


__all__ = ["CHECK_TOLERANCE_DB", "CHECK_TOLERANCE_DEG", "RECIPE_KEY", "COMMAND", "Controller", "Check", "recipe",
           "controller_config", "load_controller", "input_responses", "reference_ratio", "predicted_command",
           "combined_coherence", "combined_quality_db", "check_controller", "plant_points", "summary"]
