"""One parameter schema for the laws, shared by the controller nodes (their
YAML files in torsion_control/config/) and the ``torsion closed-loop`` CLI.

``build_law(config)`` takes a flat mapping (a node's ``ros__parameters``):
``law`` names the law, ``params`` the drive parameter set that fills the
defaults written as 0 (notch centre = w_r, low-pass corner = (w_ar + w_r)/2,
SMC J bounds = [J_a, sum J], modal design from ``gamma``/``decay_1_s``).
Node-only keys (NODE_KEYS) are accepted and ignored here; any other unknown
key is an error that names it.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import yaml

from torsion import params as params_mod
from torsion.errors import LawError
from torsion.laws.base import Law
from torsion.model import ChainModel

#: name -> (default, description); the controller node declares these.
NODE_KEYS: dict[str, tuple[Any, str]] = {
    "law": ("", "law this file configures: p, notch, lowpass, re, smc, modal (must match the executable)"),
    "params": ("lofaro2008", "drive parameter set (built-in name or YAML path) for the defaults written as 0"),
    "enabled": (True, "false: answer every state with a zero command (status DISABLED)"),
    "command_limit": (0.0, "clip |command| to this, in the command's unit (torque units or V); 0 = no limit"),
    "divergence_position_rad": (1000.0, "fault (zero command) when any |position| exceeds this, rad; 0 = off"),
    "divergence_command": (0.0, "fault when the law's unclipped |command| exceeds this (command unit); 0 = off"),
    "reference_lockstep": (False, "answer State k only once a Reference with sample_index >= k is held"),
    "status_every": (100, "publish controller_status every N states (and on every change of state)"),
}

LAW_KEYS: dict[str, dict[str, tuple[Any, str]]] = {
    "p": {
        "kp": (0.3, "position gain, command units per rad"),
        "kd": (0.0, "velocity gain (PD), command units per rad/s; 0 = P"),
        "mode": ("torque", "command: torque | voltage | duty (rig: PWM duty -1..1, gains then in duty per rad)"),
    },
    "notch": {
        "kp": (0.3, "position gain, command units per rad"),
        "kd": (0.0, "velocity gain (PD) ahead of the notch, command units per rad/s"),
        "notch_w_rad_s": (0.0, "notch centre, rad/s; 0 = w_r of params"),
        "notch_width": (0.04, "pole damping ratio = half-width of the -3 dB band as a fraction of the centre"),
        "notch_depth": (0.0, "zero damping ratio; 0 = infinite notch, else 20 log10(depth/width) dB"),
        "mode": ("torque", "command: torque | voltage | duty (rig: PWM duty -1..1, gains then in duty per rad)"),
    },
    "lowpass": {
        "kp": (0.3, "position gain, command units per rad"),
        "kd": (0.0, "velocity gain (PD) ahead of the low-pass, command units per rad/s"),
        "cutoff_w_rad_s": (0.0, "Butterworth -3 dB corner, rad/s; 0 = (w_ar + w_r)/2 of params"),
        "order": (4, "low-pass order"),
        "mode": ("torque", "command: torque | voltage | duty (rig: PWM duty -1..1, gains then in duty per rad)"),
    },
    "re": {
        "velocity_gain": (20.0, "actuator-velocity feedback, V per rad/s"),
        "current_gain": (-0.2, "motor-current feedback, V per A (negative = positive feedback)"),
        "input_gain": (200.0, "gain from the rate-loop input to V (200 reproduces the thesis' Eq. 37)"),
        "kp": (0.0, "outer position gain; 0 = rate loop driven by reference.position directly"),
    },
    "smc": {
        "eta": (0.3, "sliding-condition margin eta, rad/s^2"),
        "lam": (30000.0, "sliding-surface slope lambda, 1/s"),
        "phi": (1.0, "boundary-layer thickness on s, rad/s (floored per period, see torsion.laws.smc)"),
        "j_min": (0.0, "lower inertia bound, inertia units; 0 = J_a of params"),
        "j_max": (0.0, "upper inertia bound, inertia units; 0 = sum of the inertias of params"),
        "damping": (-1.0, "viscous damping B of the reduced model, torque s/rad; < 0 = sum of params damping"),
    },
    "modal": {
        "design": (True, "true: design H from gamma and decay_1_s on params; false: use H, input_gain, drive_damping"),
        "gamma": ([-1.0, -3.0], "target gamma_j = -w_n,j^2 (1/s^2), one per inertia"),
        "decay_1_s": (0.5, "decay rate D = nu w_n of every mode, 1/s"),
        "H": ([2.0, 1.0], "measurement vector (design false), per rad"),
        "input_gain": (100.0, "k_bar (design false), torque units per rad"),
        "drive_damping": (0.0, "velocity feedback on inertia 1 (design false), torque s/rad"),
    },
}

LAWS = tuple(LAW_KEYS)


def build_law(config: Mapping[str, Any], law: str | None = None) -> Law:
    """A law from a flat parameter mapping (see the module docstring)."""
    from torsion.laws.lowpass import LowpassLaw
    from torsion.laws.modal import ModalLaw, design_modal
    from torsion.laws.notch import NotchLaw
    from torsion.laws.p import PLaw
    from torsion.laws.re import RELaw
    from torsion.laws.smc import SMCLaw

    name = law or config.get("law")
    if name not in LAW_KEYS:
        raise LawError(f"law must be one of {LAWS}, got {name!r}")
    if config.get("law") and law and config["law"] != law:
        raise LawError(f"the configuration is for law {config['law']!r}, not {law!r}")
    keys = LAW_KEYS[name]
    unknown = sorted(set(config) - set(keys) - set(NODE_KEYS))
    if unknown:
        raise LawError(f"unknown parameter(s) {unknown} for law {name!r}; known: {sorted(set(keys) | set(NODE_KEYS))}")
    c = {k: config.get(k, d) for k, (d, _) in keys.items()}
    p = params_mod.load(config.get("params", NODE_KEYS["params"][0]))
    if name == "p":
        return PLaw(c["kp"], c["kd"], c["mode"])
    if name == "notch":
        w0 = c["notch_w_rad_s"] or ChainModel(p).w_r_rad_s
        return NotchLaw(c["kp"], w0, c["notch_width"], c["notch_depth"], c["mode"], c["kd"])
    if name == "lowpass":
        mdl = ChainModel(p)
        wc = c["cutoff_w_rad_s"] or 0.5 * (mdl.w_ar_rad_s + mdl.w_r_rad_s)
        return LowpassLaw(c["kp"], wc, c["order"], c["mode"], c["kd"])
    if name == "re":
        return RELaw(c["velocity_gain"], c["current_gain"], c["input_gain"], c["kp"])
    if name == "smc":
        damping = c["damping"] if c["damping"] >= 0 else float(sum(p.damping))
        return SMCLaw(c["j_min"] or p.inertias[0], c["j_max"] or float(sum(p.inertias)), c["eta"], c["lam"],
                      c["phi"], damping)
    if c["design"]:
        return design_modal(p, list(c["gamma"]), c["decay_1_s"]).law()
    return ModalLaw(list(c["H"]), c["input_gain"], c["drive_damping"])


def read_node_yaml(path: str | Path) -> dict[str, Any]:
    """The flat ``ros__parameters`` mapping of a node YAML file (first node in it)."""
    try:
        data = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as err:
        raise LawError(f"cannot read controller file {path}: {err}") from err
    if not isinstance(data, Mapping):
        raise LawError(f"{path}: expected a mapping")
    for node, body in data.items():
        if isinstance(body, Mapping) and "ros__parameters" in body:
            return dict(body["ros__parameters"])
    if "law" in data:
        return dict(data)
    raise LawError(f"{path}: no '<node>: ros__parameters:' section and no top-level 'law' key")
