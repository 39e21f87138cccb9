"""A sweep run file: what ``torsion sweep RUN.yaml`` runs, read and checked strictly.

One YAML file names the plant, the controller, the sweep and the output folder::

    title: lofaro2008 + sliding-mode control (thesis Figure 35)
    out: bags/smc                       # the run's folder (relative to the working directory)
    plant:                              # kind sim (default): the simulated plant in lockstep
      params: lofaro2008                # parameter set: built-in name or YAML (relative to this file)
      input: torque                     # torque | voltage | duty (default: the controller's mode)
      period_s: 1.0e-4                  # control period, s
    controller:                         # absent: open loop (the analyzer at the plant input)
      config: smc                       # a shipped law config (torsion_control/config/smc.yaml) or a
                                        # YAML file (a `torsion design` output, as written)
      set: {eta: 0.3}                   # parameters over the file's (optional)
    sweep:                              # the analyzer's parameters (torsion.fr.keys.ANALYZER_KEYS)
      injection: reference
      w_min_rad_s: 20.0
      w_max_rad_s: 1000.0
      points_per_decade: 20
      tr_points: [0.93, 0.965, 1.0, 1.035, 1.07]   # + these multiples of the plant's w_ar and w_r
      amplitude: 0.01

``plant.kind`` ``emulator``: the rig emulator on pseudo-terminals with ``params`` (and
``drive_pole_rad_s``: its drive lag, default the set's; ``delay_s``: the drive's delay, s, default the
set's; with either, the set as emulated is then the run's
``emulated_params.yaml``, which the measured loop is compared with) behind the rig driver; ``rig``: the
physical rig's serial ``ports: [motor, load, drive]`` behind the rig driver (``params``, if given,
is the model the result is compared with). Both take ``period_s`` (the driver's minimum cycle),
``encoder_baud``, ``drive_baud`` and ``driver: {...}`` (rig driver parameters); the emulator also
``faults: {garbage_rate, drop_rate, stall_rate, stall_s, seed}`` (the emulator's random link faults on
every port: junk bytes before a reply, a reply byte lost, a reply held ``stall_s``; per reply, byte,
request; docs/faults.md), to try a loop against a noisy link; their sweeps run
with ``timebase: stamps`` and ``input: duty`` unless the sweep says otherwise. ``plant.set``:
plant node parameters (kind sim). ``max_wall_s``: stop a run that takes longer (0: no limit).

Every key is checked: an unknown key, a value of the wrong kind or a missing file is a one-line
:class:`RunFileError` naming the file and the key.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from torsion.checks import number
from torsion.errors import TorsionError
from torsion.model import INPUTS

PLANT_KINDS = ("sim", "emulator", "rig")
TOP_KEYS = {"title", "out", "plant", "controller", "sweep", "max_wall_s"}
PLANT_KEYS = {
    "sim": {"kind", "params", "input", "period_s", "set"},
    "emulator": {"kind", "params", "drive_pole_rad_s", "delay_s", "period_s", "encoder_baud", "drive_baud", "driver",
                 "faults"},
    "rig": {"kind", "params", "ports", "period_s", "encoder_baud", "drive_baud", "driver"},
}
CONTROLLER_KEYS = {"config", "set"}
#: analyzer parameters torsion sweep sets itself (from the plant, and for its own files)
SET_BY_RUN = {"control_period_s", "result_file", "wait_subscribers", "start_delay_s"}
#: the run file's own sweep key: multiples of the plant's w_ar and w_r added to the grid
TR_POINTS = "tr_points"


class RunFileError(TorsionError, ValueError):
    """A run file (or a flag standing for one) that cannot be run: says which file and key."""


@dataclasses.dataclass
class RunSpec:
    """A checked run file."""

    source: str                       # the file (or "command line")
    name: str                         # the run's name (the file's stem)
    title: str
    out: Path
    plant_kind: str
    params: str | None                # parameter set: spec as torsion.params.load takes it
    input: str
    period_s: float
    plant_set: dict[str, Any]
    drive_pole_rad_s: float | None
    ports: tuple[str, str, str] | None
    encoder_baud: int
    drive_baud: int
    driver: dict[str, Any]
    controller_file: str | None       # the controller's YAML as written
    controller_node: str | None       # <law>_controller
    controller: dict[str, Any]        # its parameters (the file's, then `set`)
    controller_file_changed: bool     # `set` changed the file's parameters (the prediction then reads the run's)
    sweep: dict[str, Any]             # analyzer parameters
    max_wall_s: float
    emulator_faults: dict[str, Any] = dataclasses.field(default_factory=dict)   # plant.faults (emulator)
    delay_s: float | None = None      # plant.delay_s (emulator): the drive's delay, s; None: the set's

    @property
    def law(self) -> str | None:
        return None if self.controller_node is None else str(self.controller["law"])

    @property
    def injection(self) -> str:
        return str(self.sweep.get("injection", "plant_input" if self.controller_node is None else "reference"))


def _err(src: str, key: str, text: str) -> RunFileError:
    return RunFileError(f"{src}: {key}: {text}")


def _mapping(src: str, key: str, value: Any) -> dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise _err(src, key, f"must be a mapping, got {value!r}")
    return dict(value)


def _unknown(src: str, where: str, got: Mapping[str, Any], known: set[str]) -> None:
    bad = sorted(set(got) - known)
    if bad:
        pre = f"{where}." if where else ""
        raise _err(src, pre + str(bad[0]), f"unknown key (known: {', '.join(sorted(known))})")


def _num(src: str, key: str, value: Any, *, positive: bool = False, nonneg: bool = False) -> float:
    try:
        v = number(value, key, error=RunFileError)
    except RunFileError as err:
        raise _err(src, key, "must" + str(err).split(" must", 1)[-1]) from None
    if positive and not v > 0:
        raise _err(src, key, f"must be > 0, got {value!r}")
    if nonneg and v < 0:
        raise _err(src, key, f"must be >= 0, got {value!r}")
    return v


def _path(base: Path | None, value: str) -> str:
    """A file named in a run file: relative to the run file's folder when it is there."""
    p = Path(value).expanduser()
    if not p.is_absolute() and base is not None and (base / p).exists():
        return str((base / p).resolve())
    return str(p.resolve()) if p.exists() else value


def shipped_config(name: str) -> Path | None:
    """torsion_control/config/<name>.yaml: the installed package's share, else the source tree's."""
    try:
        from ament_index_python.packages import get_package_share_directory
        p = Path(get_package_share_directory("torsion_control")) / "config" / f"{name}.yaml"
        if p.is_file():
            return p
    except Exception:  # noqa: BLE001 - no ament index: the source tree's copy
        pass
    p = Path(__file__).resolve().parents[3] / "torsion_control" / "config" / f"{name}.yaml"
    return p if p.is_file() else None


def shipped_driver_config() -> Path:
    """torsion_rig_driver/config/driver.yaml (the rig driver's shipped parameters), installed or in the source."""
    try:
        from ament_index_python.packages import get_package_share_directory
        p = Path(get_package_share_directory("torsion_rig_driver")) / "config" / "driver.yaml"
        if p.is_file():
            return p
    except Exception:  # noqa: BLE001 - no ament index: the source tree's copy
        pass
    return Path(__file__).resolve().parents[3] / "torsion_rig_driver" / "config" / "driver.yaml"


def _controller(src: str, base: Path | None, value: Any) -> tuple[str | None, str | None, dict[str, Any], bool]:
    from torsion.laws import build_law, read_node_yaml
    from torsion.laws.config import LAWS
    if value is None:
        return None, None, {}, False
    body = {"config": value} if isinstance(value, str) else _mapping(src, "controller", value)
    _unknown(src, "controller", body, CONTROLLER_KEYS)
    cfg = body.get("config")
    if not isinstance(cfg, str) or not cfg:
        raise _err(src, "controller.config", "name a shipped law config (" + ", ".join(LAWS)
                   + ") or a controller YAML file")
    path: str | Path | None = _path(base, cfg)
    if not Path(str(path)).is_file():
        path = shipped_config(cfg[:-5] if cfg.endswith(".yaml") else cfg) if "/" not in cfg else None
    if path is None:
        raise _err(src, "controller.config", f"{cfg!r} is neither a file nor a shipped law config ("
                       + ", ".join(LAWS) + ")")
    try:
        params = read_node_yaml(path)
    except TorsionError as err:
        raise _err(src, "controller.config", str(err)) from None
    overrides = _mapping(src, "controller.set", body.get("set"))
    params.update(overrides)
    if "params" in params and isinstance(params["params"], str):
        params["params"] = _path(Path(str(path)).parent, params["params"])
    try:
        law = build_law(params)
    except TorsionError as err:
        raise _err(src, "controller", f"{path}: {err}") from None
    changed = bool(overrides) or "law" not in params
    params["law"] = law.name
    return str(path), f"{law.name}_controller", params, changed


def _frequencies(src: str, value: Any) -> str:
    if isinstance(value, str):
        items: list[Any] = [v for v in value.replace(" ", "").split(",") if v]
    elif isinstance(value, (list, tuple)):
        items = list(value)
    else:
        raise _err(src, "sweep.frequencies_rad_s", f"must be a list of numbers, got {value!r}")
    return ",".join(f"{_num(src, 'sweep.frequencies_rad_s', v, positive=True):.6g}" for v in items)


def _sweep(src: str, value: Any, kind: str, params: str | None, quick: bool) -> dict[str, Any]:
    from torsion.fr.keys import ANALYZER_KEYS
    body = _mapping(src, "sweep", value)
    known = (set(ANALYZER_KEYS) - SET_BY_RUN) | {TR_POINTS}
    _unknown(src, "sweep", body, known)
    out: dict[str, Any] = {}
    for k, v in body.items():
        if k == TR_POINTS:
            continue
        d = ANALYZER_KEYS[k][0]
        key = f"sweep.{k}"
        if k == "frequencies_rad_s":
            out[k] = _frequencies(src, v)
        elif isinstance(d, bool):
            if not isinstance(v, bool):
                raise _err(src, key, f"must be true or false, got {v!r}")
            out[k] = v
        elif isinstance(d, float):
            out[k] = _num(src, key, v)
        elif isinstance(d, int):
            if isinstance(v, bool) or not isinstance(v, int):
                raise _err(src, key, f"must be an integer, got {v!r}")
            out[k] = v
        else:
            if not isinstance(v, str):
                raise _err(src, key, f"must be a string, got {v!r}")
            out[k] = v
    if kind != "sim":
        out.setdefault("timebase", "stamps")
        out.setdefault("input", "duty")
    if quick:
        ppd = out.get("points_per_decade", ANALYZER_KEYS["points_per_decade"][0])
        out["points_per_decade"] = float(max(3, round(ppd * 0.3)))
        out["refine"] = False
    tr = body.get(TR_POINTS)
    if tr is not None:
        if not isinstance(tr, (list, tuple)) or not tr:
            raise _err(src, f"sweep.{TR_POINTS}", f"must be a list of multiples of w_ar and w_r, got {tr!r}")
        factors = [_num(src, f"sweep.{TR_POINTS}", f, positive=True) for f in tr]
        if "frequencies_rad_s" in out:
            raise _err(src, f"sweep.{TR_POINTS}", "adds to the grid: give the band (w_min_rad_s, w_max_rad_s, "
                       "points_per_decade), not frequencies_rad_s")
        if params is None:
            raise _err(src, f"sweep.{TR_POINTS}", "needs plant.params (the plant's w_ar and w_r)")
        out["frequencies_rad_s"] = tr_grid(params, out, [1.0] if quick else factors)
    return out


def tr_grid(params: str, sweep: Mapping[str, Any], factors: list[float]) -> str:
    """The band's log grid plus ``factors`` x the plant's w_ar and w_r, comma-separated rad/s."""
    from torsion.fr.keys import ANALYZER_KEYS
    from torsion.model import ChainModel
    from torsion.params import load
    lo = float(sweep.get("w_min_rad_s", ANALYZER_KEYS["w_min_rad_s"][0]))
    hi = float(sweep.get("w_max_rad_s", ANALYZER_KEYS["w_max_rad_s"][0]))
    ppd = float(sweep.get("points_per_decade", ANALYZER_KEYS["points_per_decade"][0]))
    m = ChainModel(load(params))
    grid = np.geomspace(lo, hi, int(round(np.log10(hi / lo) * ppd)) + 1)
    tr = [w * f for w in (m.w_ar_rad_s, m.w_r_rad_s) for f in factors]
    return ",".join(f"{w:.6g}" for w in sorted(set(np.round(np.concatenate([grid, tr]), 6))))


def load_run(path: str | Path, *, quick: bool = False, name: str | None = None) -> RunSpec:
    """A run file, checked (see the module docstring); the run's name is the file's stem unless ``name``."""
    src = str(path)
    try:
        data = yaml.safe_load(Path(path).read_text())
    except OSError as err:
        raise RunFileError(f"{src}: cannot read: {err.strerror or err}") from None
    except yaml.YAMLError as err:
        raise RunFileError(f"{src}: not YAML: {str(err).splitlines()[0]}") from None
    if not isinstance(data, Mapping):
        raise RunFileError(f"{src}: a run file is a mapping (title, out, plant, controller, sweep)")
    return build_run(dict(data), src=src, base=Path(path).resolve().parent, name=name or Path(path).stem,
                     quick=quick)


def build_run(data: dict[str, Any], *, src: str, base: Path | None, name: str, quick: bool = False) -> RunSpec:
    """A run from its mapping (a run file's, or the flags' of ``torsion sweep --params ...``)."""
    from torsion import params as params_mod
    _unknown(src, "", data, TOP_KEYS)
    plant = _mapping(src, "plant", data.get("plant"))
    kind = plant.get("kind", "sim")
    if kind not in PLANT_KINDS:
        raise _err(src, "plant.kind", f"must be one of {', '.join(PLANT_KINDS)}, got {kind!r}")
    _unknown(src, "plant", plant, PLANT_KEYS[kind])
    params = plant.get("params")
    if params is None and kind != "rig":
        params = "lofaro2008"
    if params is not None:
        if not isinstance(params, str):
            raise _err(src, "plant.params", f"must be a parameter set name or YAML file, got {params!r}")
        params = _path(base, params)
        try:
            params_mod.load(params)
        except TorsionError as err:
            raise _err(src, "plant.params", str(err)) from None
    ctl_file, ctl_node, ctl, changed = _controller(src, base, data.get("controller"))
    law_mode = None
    if ctl_node is not None:
        from torsion.laws import build_law
        law_mode = build_law(ctl).mode
    default_input = "duty" if kind != "sim" else (law_mode or "torque")
    inp = plant.get("input", default_input)
    if inp not in INPUTS:
        raise _err(src, "plant.input", f"must be one of {', '.join(INPUTS)}, got {inp!r}")
    if law_mode is not None and law_mode != inp:
        raise _err(src, "plant.input", f"is {inp} but the controller ({ctl_file}) commands {law_mode}")
    period = _num(src, "plant.period_s", plant.get("period_s", 0.007 if kind != "sim" else 1e-3), positive=True)
    ports = None
    if kind == "rig":
        p = plant.get("ports")
        if not (isinstance(p, (list, tuple)) and len(p) == 3 and all(isinstance(x, str) and x for x in p)):
            raise _err(src, "plant.ports", f"must be [motor_encoder, load_encoder, drive] serial ports, got {p!r}")
        ports = (str(p[0]), str(p[1]), str(p[2]))
    pole = plant.get("drive_pole_rad_s")
    bauds = {}
    for k, d in (("encoder_baud", 9600), ("drive_baud", 38400)):
        v = plant.get(k, d)
        if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
            raise _err(src, f"plant.{k}", f"must be a positive integer, got {v!r}")
        bauds[k] = v
    faults = _emulator_faults(src, plant.get("faults"))
    out = data.get("out", f"out/{name}")
    if not isinstance(out, str) or not out:
        raise _err(src, "out", f"must be a folder, got {out!r}")
    title = data.get("title", "")
    if not isinstance(title, str):
        raise _err(src, "title", f"must be a string, got {title!r}")
    wall = _num(src, "max_wall_s", data.get("max_wall_s", 0.0))
    sweep = _sweep(src, data.get("sweep"), kind, params, quick)
    sweep.setdefault("injection", "plant_input" if ctl_node is None else "reference")
    if ctl_node is not None:
        sweep.setdefault("refine", False)     # a closed loop has no w_ar / w_r of its own to refine
    if ctl_node is None and sweep["injection"] != "plant_input":
        raise _err(src, "sweep.injection", f"{sweep['injection']} needs a controller")
    if ctl_node is not None and sweep.get("injection") == "plant_input":
        raise _err(src, "sweep.injection", "plant_input sweeps the open loop: no controller then")
    if "input" in sweep and sweep["input"] != inp and (ctl_node is None or sweep.get("injection") ==
                                                        "controller_output"):
        raise _err(src, "sweep.input", f"is {sweep['input']} but the plant takes {inp}")
    w_max = max((float(w) for w in sweep.get("frequencies_rad_s", "").split(",") if w),
                default=float(sweep.get("w_max_rad_s", 1000.0)))
    if w_max >= math.pi / period:
        raise _err(src, "sweep", f"its highest frequency {w_max:.6g} rad/s is at or above the Nyquist frequency "
                   f"pi / plant.period_s = {math.pi / period:.6g} rad/s")
    return RunSpec(
        source=src, name=name, title=title, out=Path(out), plant_kind=kind, params=params, input=inp,
        period_s=period, plant_set=_mapping(src, "plant.set", plant.get("set")),
        drive_pole_rad_s=None if pole is None else _num(src, "plant.drive_pole_rad_s", pole),
        ports=ports, encoder_baud=bauds["encoder_baud"], drive_baud=bauds["drive_baud"],
        driver=_mapping(src, "plant.driver", plant.get("driver")), controller_file=ctl_file,
        controller_node=ctl_node, controller=ctl, controller_file_changed=changed, sweep=sweep, max_wall_s=wall,
        emulator_faults=faults, delay_s=None if plant.get("delay_s") is None else _num(src, "plant.delay_s",
                                                                                       plant["delay_s"], nonneg=True))


#: plant.faults (emulator): the emulator's random link faults (torsion.rig.emulator.EmulatorConfig)
EMULATOR_FAULTS = ("garbage_rate", "drop_rate", "stall_rate", "stall_s", "seed")


def _emulator_faults(src: str, value: Any) -> dict[str, Any]:
    faults = _mapping(src, "plant.faults", value)
    _unknown(src, "plant.faults", faults, set(EMULATOR_FAULTS))
    for k, v in faults.items():
        if k == "seed":
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise _err(src, "plant.faults.seed", f"must be an integer >= 0, got {v!r}")
            continue
        x = _num(src, f"plant.faults.{k}", v, positive=k == "stall_s")
        if k.endswith("_rate") and not 0.0 <= x <= 1.0:
            raise _err(src, f"plant.faults.{k}", f"is a probability: 0..1, got {v!r}")
        faults[k] = x
    return faults


__all__ = ["RunFileError", "RunSpec", "build_run", "load_run", "shipped_config", "shipped_driver_config", "tr_grid"]
