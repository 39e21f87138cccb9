"""One parameter schema for the laws, shared by the controller nodes (their
YAML files in torsion_control/config/) and the ``torsion closed-loop`` CLI.

``build_law(config)`` takes a flat mapping (a node's ``ros__parameters``):
``law`` names the law, ``params`` the drive parameter set that fills the
defaults written as 0 (notch centre = w_r, low-pass corner = (w_ar + w_r)/2,
SMC J bounds = [J_a, sum J], modal design from ``gamma``/``decay_1_s``).
Node-only keys (NODE_KEYS) are accepted and ignored here; any other unknown
key is an error that names it. A key whose default is a float (or a list of
floats) takes any number: ``kp: 1`` is 1.0, and a float literal that YAML 1.1
reads as a string (``23e-4``) is the number (:func:`torsion.checks.number`).

The laws are held in a registry (``REGISTRY``: name -> keys and builder; in
the order registered, which is the order of ``LAWS``). A new law:

1. write it in its own module, ``torsion/laws/<name>.py`` (the class, its
   equations and gains in the docstring, ROS-free; ``step(measurement,
   reference, dt_s)``, ``reset()``; see :mod:`torsion.laws.base`);
2. import it here and register it with one call at the end of this module::

       register_law("mylaw", {
           "kp": (0.3, "position gain, command units per rad"),   # key: (default, meaning with unit)
           "mode": ("torque", "command: torque | voltage | duty"),
       }, lambda c, p: MyLaw(c["kp"], c["mode"]))

   The builder gets ``c``, every key of the law with the configuration's
   value or its default (float keys already checked numbers), and ``p``, the
   drive parameter set (:class:`torsion.params.DriveParams`) named by
   ``params``, for defaults taken from the plant. Keys must not reuse a
   NODE_KEYS name.

``torsion closed-loop`` and ``build_law`` then know the law, and the
controller node declares its keys; to run it on the bench it also needs an
executable ``<name>_controller`` and ``torsion_control/config/<name>.yaml``.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import yaml

from torsion import params as params_mod
from torsion.checks import number
from torsion.errors import LawError
from torsion.laws.base import Law
from torsion.laws.lowpass import LowpassLaw
from torsion.laws.modal import ModalLaw, design_modal
from torsion.laws.notch import NotchLaw
from torsion.laws.p import PLaw
from torsion.laws.re import RELaw
from torsion.laws.re_digital import REDigitalLaw
from torsion.laws.smc import SMCLaw
from torsion.model import ChainModel
from torsion.params import DriveParams
from torsion.rig.encoder import RIG_RESOLUTION_RAD

#: name -> (default, description); the controller node declares these.
NODE_KEYS: dict[str, tuple[Any, str]] = {
    "law": ("", "law this file configures (must match the executable)"),  # the list: end of module
    "params": ("lofaro2008", "drive parameter set (built-in name or YAML path) for the defaults written as 0"),
    "enabled": (True, "false: answer every state with a zero command (status DISABLED)"),
    "command_limit": (0.0, "clip |command| to this, in the command's unit (torque units or V); 0 = no limit"),
    "divergence_position_rad": (1000.0, "fault (zero command) when any |position| exceeds this, rad; 0 = off"),
    "divergence_command": (0.0, "fault when the law's unclipped |command| exceeds this (command unit); 0 = off"),
    "reference_lockstep": (False, "answer State k only once a Reference with sample_index >= k is held"),
    "status_every": (100, "publish controller_status every N states (and on every change of state)"),
}

Keys = dict[str, tuple[Any, str]]
Builder = Callable[[dict[str, Any], DriveParams], Law]


@dataclasses.dataclass(frozen=True)
class LawEntry:
    """A registered law: its keys (name -> (default, description)) and its builder."""

    keys: Keys
    build: Builder


#: law name -> entry, in the order registered
REGISTRY: dict[str, LawEntry] = {}
#: law name -> its keys (the same dicts as REGISTRY's; the controller node declares these)
LAW_KEYS: dict[str, Keys] = {}


def register_law(name: str, keys: Keys, build: Builder) -> None:
    """Add a law to the registry (see the module docstring)."""
    if name in REGISTRY:
        raise LawError(f"law {name!r} is registered twice")
    clash = sorted(set(keys) & set(NODE_KEYS))
    if clash:
        raise LawError(f"law {name!r}: key(s) {clash} are node keys (NODE_KEYS)")
    REGISTRY[name] = LawEntry(dict(keys), build)
    LAW_KEYS[name] = REGISTRY[name].keys


def _value(key: str, default: Any, value: Any) -> Any:
    """A configured value typed by its default: float keys (and lists of floats) as checked numbers."""
    if isinstance(default, float):
        return number(value, key, error=LawError)
    if isinstance(default, list) and default and isinstance(default[0], float):
        if not isinstance(value, (list, tuple)):
            raise LawError(f"parameter '{key}' must be a list of numbers, got {value!r}")
        return [number(v, f"{key}[{i}]", error=LawError) for i, v in enumerate(value)]
    return value


def build_law(config: Mapping[str, Any], law: str | None = None) -> Law:
    """A law from a flat parameter mapping (see the module docstring)."""
    name = law or config.get("law")
    if name not in REGISTRY:
        raise LawError(f"law must be one of {LAWS}, got {name!r}")
    if config.get("law") and law and config["law"] != law:
        raise LawError(f"the configuration is for law {config['law']!r}, not {law!r}")
    entry = REGISTRY[name]
    unknown = sorted(set(config) - set(entry.keys) - set(NODE_KEYS))
    if unknown:
        raise LawError(f"unknown parameter(s) {unknown} for law {name!r}; "
                       f"known: {sorted(set(entry.keys) | set(NODE_KEYS))}")
    c = {k: _value(k, d, config.get(k, d)) for k, (d, _) in entry.keys.items()}
    return entry.build(c, params_mod.load(config.get("params", NODE_KEYS["params"][0])))


def read_node_yaml(path: str | Path) -> dict[str, Any]:
    """The flat ``ros__parameters`` mapping of a node YAML file (first node in it)."""
    try:
        data = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as err:
        raise LawError(f"cannot read controller file {path}: {err}") from err
    if not isinstance(data, Mapping):
        raise LawError(f"{path}: expected a mapping")
    for body in data.values():
        if isinstance(body, Mapping) and "ros__parameters" in body:
            return dict(body["ros__parameters"])
    if "law" in data:
        return dict(data)
    raise LawError(f"{path}: no '<node>: ros__parameters:' section and no top-level 'law' key")


def write_controller_file(path: str | Path, config: Mapping[str, Any], head: str = "") -> Path:
    """Write a controller config as its node's section (``<law>_controller: ros__parameters:``, every
    NODE_KEYS default filled in), so that a run file's controller or a node's --params-file passes
    it to that node only (not to the plant, whose ``mode`` is lockstep | realtime); ``head``:
    comment lines put first. The file ``torsion design`` and ``torsion tune`` write."""
    keys = {k: v for k, (v, _) in NODE_KEYS.items()}
    keys.update(config)
    node = "p_controller" if keys["law"] == "p" else f"{keys['law']}_controller"
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(head + yaml.safe_dump({node: {"ros__parameters": keys}}, sort_keys=False))
    return out


# --- the laws ------------------------------------------------------------------------------------------
def _notch(c: dict[str, Any], p: DriveParams) -> Law:
    w0 = c["notch_w_rad_s"] or ChainModel(p).w_r_rad_s
    return NotchLaw(c["kp"], w0, c["notch_width"], c["notch_depth"], c["mode"], c["kd"], c["period_s"])


def _lowpass(c: dict[str, Any], p: DriveParams) -> Law:
    mdl = ChainModel(p)
    wc = c["cutoff_w_rad_s"] or 0.5 * (mdl.w_ar_rad_s + mdl.w_r_rad_s)
    return LowpassLaw(c["kp"], wc, c["order"], c["mode"], c["kd"])


def _smc(c: dict[str, Any], p: DriveParams) -> Law:
    damping = c["damping"] if c["damping"] >= 0 else float(sum(p.damping))
    return SMCLaw(c["j_min"] or p.inertias[0], c["j_max"] or float(sum(p.inertias)), c["eta"], c["lam"],
                  c["phi"], damping)


def _modal(c: dict[str, Any], p: DriveParams) -> Law:
    if c["design"]:
        return design_modal(p, list(c["gamma"]), c["decay_1_s"]).law()
    return ModalLaw(list(c["H"]), c["input_gain"], c["drive_damping"])


register_law("p", {
    "kp": (0.3, "position gain, command units per rad"),
    "kd": (0.0, "velocity gain (PD), command units per rad/s; 0 = P"),
    "mode": ("torque", "command: torque | voltage | duty (rig: PWM duty -1..1, gains then in duty per rad)"),
}, lambda c, p: PLaw(c["kp"], c["kd"], c["mode"]))
register_law("notch", {
    "kp": (0.3, "position gain, command units per rad"),
    "kd": (0.0, "velocity gain (PD) ahead of the notch, command units per rad/s"),
    "notch_w_rad_s": (0.0, "notch centre, rad/s; 0 = w_r of params"),
    "notch_width": (0.04, "pole damping ratio = half-width of the -3 dB band as a fraction of the centre"),
    "notch_depth": (0.0, "zero damping ratio; 0 = infinite notch, else 20 log10(depth/width) dB"),
    "mode": ("torque", "command: torque | voltage | duty (rig: PWM duty -1..1, gains then in duty per rad)"),
    "period_s": (0.0, "design period, s; 0 = the period of each State (dt_s); the rig: its nominal cycle"),
}, _notch)
register_law("lowpass", {
    "kp": (0.3, "position gain, command units per rad"),
    "kd": (0.0, "velocity gain (PD) ahead of the low-pass, command units per rad/s"),
    "cutoff_w_rad_s": (0.0, "Butterworth -3 dB corner, rad/s; 0 = (w_ar + w_r)/2 of params"),
    "order": (4, "low-pass order"),
    "mode": ("torque", "command: torque | voltage | duty (rig: PWM duty -1..1, gains then in duty per rad)"),
}, _lowpass)
register_law("re", {
    "velocity_gain": (20.0, "actuator-velocity feedback, V per rad/s"),
    "current_gain": (-0.2, "motor-current feedback, V per A (negative = positive feedback)"),
    "input_gain": (200.0, "gain from the rate-loop input to V (200 reproduces the thesis' Eq. 37)"),
    "kp": (0.0, "outer position gain; 0 = rate loop driven by reference.position directly"),
}, lambda c, p: RELaw(c["velocity_gain"], c["current_gain"], c["input_gain"], c["kp"]))
register_law("re_digital", {
    "mode": ("voltage", "command: voltage | duty (the rig's PWM duty, -1..1)"),
    "period_s": (0.0, "design period, s; 0 = the period of each State (dt_s); the rig: its nominal cycle"),
    "delay_s": (0.0, "the command acts this long after its State (computation + transport), s; designed for; "
                     "0 = the params' delay_s"),
    "observer": ("auto", "auto: estimate current and velocities from the encoder angles when the State has no "
                         "current (current_measured false); on: always; off: never"),
    "velocity_gain": (20.0, "the continuous RE matched: actuator-velocity gain, V per rad/s"),
    "current_gain": (-0.2, "the continuous RE matched: motor-current gain, V per A"),
    "input_gain": (200.0, "the continuous RE matched: rate-loop input gain, V per unit of v_in"),
    "kp": (0.0, "outer position gain; 0 = rate loop driven by reference.position directly"),
    "drive_pole_rad_s": (0.0, "drive lag pole of the design model, rad/s; 0 = the params' (if any)"),
    "encoder_resolution_rad": (list(RIG_RESOLUTION_RAD), "observer: encoder resolution per inertia, rad (the rig: "
                                                  "1024 CPR x4 x 6.75 gear, 2500 CPR x4)"),
    "observer_input_noise": (0.01, "observer: rms command noise per sample, command units"),
    "observer_torque_noise": (0.01, "observer: rms torque disturbance per sample on each inertia, torque units"),
    "min_damping": (0.0, "floor on the damping ratio of the matched poles; 0 = the continuous RE's (slow "
                         "jittery loops: e.g. 0.1, robust but shallower equalization)"),
}, lambda c, p: REDigitalLaw(p, mode=c["mode"], delay_s=c["delay_s"], period_s=c["period_s"],
                             observer=c["observer"], velocity_gain=c["velocity_gain"],
                             current_gain=c["current_gain"], input_gain=c["input_gain"], kp=c["kp"],
                             encoder_resolution_rad=tuple(c["encoder_resolution_rad"]),
                             observer_input_noise=c["observer_input_noise"],
                             observer_torque_noise=c["observer_torque_noise"],
                             drive_pole_rad_s=c["drive_pole_rad_s"], min_damping=c["min_damping"]))
register_law("smc", {
    "eta": (0.3, "sliding-condition margin eta, rad/s^2"),
    "lam": (30000.0, "sliding-surface slope lambda, 1/s"),
    "phi": (1.0, "boundary-layer thickness on s, rad/s (floored per period, see torsion.laws.smc)"),
    "j_min": (0.0, "lower inertia bound, inertia units; 0 = J_a of params"),
    "j_max": (0.0, "upper inertia bound, inertia units; 0 = sum of the inertias of params"),
    "damping": (-1.0, "viscous damping B of the reduced model, torque s/rad; < 0 = sum of params damping"),
}, _smc)
register_law("modal", {
    "design": (True, "true: design H from gamma and decay_1_s on params; false: use H, input_gain, drive_damping"),
    "gamma": ([-1.0, -3.0], "target gamma_j = -w_n,j^2 (1/s^2), one per inertia"),
    "decay_1_s": (0.5, "decay rate D = nu w_n of every mode, 1/s"),
    "H": ([2.0, 1.0], "measurement vector (design false), per rad"),
    "input_gain": (100.0, "k_bar (design false), torque units per rad"),
    "drive_damping": (0.0, "velocity feedback on inertia 1 (design false), torque s/rad"),
}, _modal)

#: the registered law names, in order
LAWS = tuple(REGISTRY)
NODE_KEYS["law"] = ("", f"law this file configures: {', '.join(LAWS)} (must match the executable)")
