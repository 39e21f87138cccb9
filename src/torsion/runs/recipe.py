"""A run's recipe: what ``torsion sweep`` ran, stored in its bag, enough to run it again anywhere.

``torsion sweep`` (torsion.runs.execute) writes the recipe of every run into the run's folder as
``recipe.json`` and gives it to the recorder (parameter ``recipe_file``), which stores it in the bag
twice: in ``metadata.yaml``'s ``custom_data`` under the key ``torsion.recipe`` (one JSON string) and
as an MCAP metadata record named ``torsion.recipe`` (key ``json``, the same string) at the start of
every ``.mcap`` file (so a killed recorder's files keep it). ``torsion sweep --replay BAG`` rebuilds
the run from it alone (:func:`replay_files`) and runs it through the same code a run file goes through.

The JSON (``recipe_version`` 1; docs/bag-format.md)::

    recipe_version   1
    torsion          {"version": package version, "git_commit": hex or "unknown", "git_dirty": bool or null}
    name, source     the run's name and its run file ("command line" for the --params/--controller form)
    controller_file  the controller YAML's file name (a replay writes the controller under it) or null
    run              the run file as resolved: title, max_wall_s, plant, controller, sweep as
                     checked (torsion.runs.spec), every file inlined as its content: plant.params the
                     parameter set's mapping (torsion.params.to_mapping), controller.config the
                     controller's parameters (its file's with `set` applied; a parameter set the
                     controller names under `params` inlined as its mapping), sweep with --quick and
                     tr_points already applied (frequencies_rad_s); no ``out`` (a replay goes where
                     --out says; the recorded folder is in nodes.recorder.bag)
    params           the plant's parameter set as run (to_mapping form): the sim plant's, the emulator's
                     as emulated (with the run's drive pole), the rig's model if the run names one; or null
    emulated_params  the emulator's set as emulated (emulated_params.yaml) or null
    controller       {"node": "<law>_controller", "parameters": its ros__parameters as run} or null (open loop)
    sweep            the analyzer's parameters as run: every analyzer parameter (torsion.fr.keys), its
                     default where the run did not set it
    plan             the analyzer's base plan: {"excitation": "stepped", "points": [{w_rad_s, w_target_rad_s,
                     amplitude, settle_samples, measure_samples, periods}], "dt_s", "duration_s", "refine"};
                     {"excitation": "chirp"} for a chirp survey (its parameters are in sweep)
    nodes            params.yaml as run: {node: {"ros__parameters": {...}}} (paths are this machine's)
    separate         the nodes ran a process each (torsion sweep --separate; a replay runs them so too)
    driver_config    emulator and rig runs: the rig driver's shipped parameters (driver.yaml) the run's
                     rig_driver section went over, for the record (a replay runs its torsion's); else null

Units are the run's: rad/s, s, the injection point's unit for amplitudes.
"""
from __future__ import annotations

import json
import re
import subprocess
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from torsion.bag.metadata import CUSTOM_DATA_RECORDS
from torsion.errors import TorsionError

#: the bag's metadata.yaml custom_data key and the MCAP metadata record's name
RECIPE_KEY = "torsion.recipe"
#: the MCAP metadata record's key holding the JSON (torsion bag repair restores custom_data from it)
MCAP_FIELD = CUSTOM_DATA_RECORDS[RECIPE_KEY]
#: the recipe layout this torsion writes and reads
RECIPE_VERSION = 1
#: the recipe's file in a run's folder (and what the recorder's recipe_file names)
RECIPE_FILE = "recipe.json"


class RecipeError(TorsionError, ValueError):
    """A recipe that cannot be read or replayed: one line naming the bag or file."""


def project_version() -> dict[str, Any]:
    """torsion's package version and the git commit of its source tree ("unknown" outside a clone)."""
    import torsion
    try:
        from importlib.metadata import version
        pkg = version("torsion-bench")
    except Exception:  # noqa: BLE001 - not installed as a distribution: the module's own
        pkg = torsion.__version__
    root = Path(torsion.__file__).resolve().parents[2]
    commit, dirty = "unknown", None
    try:
        r = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10)
        if r.returncode == 0 and re.fullmatch(r"[0-9a-f]{40}", r.stdout.strip()):
            commit = r.stdout.strip()
            s = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10)
            dirty = bool(s.stdout.strip()) if s.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        pass
    return {"version": pkg, "git_commit": commit, "git_dirty": dirty}


def _set_mapping(spec: str) -> dict[str, Any]:
    from torsion import params as params_mod
    return params_mod.to_mapping(params_mod.load(spec))


def analyzer_parameters(section: Mapping[str, Any]) -> dict[str, Any]:
    """Every analyzer parameter as the node runs with ``section``: the defaults, then the section's."""
    from torsion.fr.keys import ANALYZER_KEYS
    return {**{k: d for k, (d, _) in ANALYZER_KEYS.items()}, **dict(section)}


def plan_of(sweep: Mapping[str, Any]) -> dict[str, Any]:
    """The analyzer's base plan from its parameters as run (see the module docstring)."""
    if sweep.get("excitation") == "chirp":
        return {"excitation": "chirp"}
    from torsion.fr.plan import stepped_plan
    plan = stepped_plan(sweep)
    points = plan.points()
    return {"excitation": "stepped", "dt_s": plan.dt_s, "refine": bool(plan.refine),
            "duration_s": sum(p.total_samples for p in points) * plan.dt_s,
            "points": [{"w_rad_s": p.w_rad_s, "w_target_rad_s": p.w_target_rad_s, "amplitude": p.amplitude,
                        "settle_samples": p.settle_samples, "measure_samples": p.measure_samples,
                        "periods": p.periods} for p in points]}


def resolved_run(spec: Any) -> dict[str, Any]:
    """The run file of ``spec`` (a torsion.runs.spec.RunSpec) as resolved, every file inlined."""
    plant: dict[str, Any] = {"kind": spec.plant_kind, "period_s": spec.period_s}
    if spec.params is not None:
        plant["params"] = _set_mapping(spec.params)
    if spec.plant_kind == "sim":
        plant["input"] = spec.input
        if spec.plant_set:
            plant["set"] = dict(spec.plant_set)
    else:
        plant.update(encoder_baud=spec.encoder_baud, drive_baud=spec.drive_baud, driver=dict(spec.driver))
        if spec.plant_kind == "emulator" and spec.drive_pole_rad_s is not None:
            plant["drive_pole_rad_s"] = spec.drive_pole_rad_s
        if spec.plant_kind == "emulator" and spec.delay_s is not None:
            plant["delay_s"] = spec.delay_s
        if spec.plant_kind == "emulator" and spec.emulator_faults:
            plant["faults"] = dict(spec.emulator_faults)
        if spec.plant_kind == "rig":
            plant["ports"] = list(spec.ports)
    sweep = dict(spec.sweep)
    if isinstance(sweep.get("params"), str):          # the analyzer's own set (its weak loop's gains)
        sweep["params"] = _set_mapping(sweep["params"])
    run: dict[str, Any] = {"title": spec.title, "max_wall_s": spec.max_wall_s, "plant": plant,
                           "sweep": sweep}
    if spec.controller_node is not None:
        ctl = dict(spec.controller)
        if isinstance(ctl.get("params"), str):
            ctl["params"] = _set_mapping(ctl["params"])
        run["controller"] = {"config": ctl}
    return run


def build(spec: Any, nodes: Mapping[str, Mapping[str, Any]], *, emulated: str | None = None,
          separate: bool = False) -> dict[str, Any]:
    """The recipe of ``spec`` run with ``nodes`` (node -> its ros__parameters, params.yaml's sections);
    ``emulated``: the emulator's parameter set as emulated (a file), if the run has one; ``separate``:
    the nodes ran as a process each (else composed)."""
    emu = _set_mapping(emulated) if emulated is not None else None
    params: dict[str, Any] | None
    if spec.plant_kind == "emulator":
        params = emu if emu is not None else _set_mapping(spec.params)
    else:
        params = _set_mapping(spec.params) if spec.params is not None else None
    sweep = analyzer_parameters(nodes["analyzer"])
    ctl = None
    if spec.controller_node is not None:
        ctl = {"node": spec.controller_node, "parameters": dict(nodes[spec.controller_node])}
    from torsion.fr.errors import PlanError
    try:
        plan = plan_of(sweep)
    except (PlanError, ValueError, KeyError) as err:   # the analyzer refuses it in its own words
        plan = {"error": str(err)}
    ctl_file = None if spec.controller_file is None else Path(spec.controller_file).name
    return {"recipe_version": RECIPE_VERSION, "torsion": project_version(), "name": spec.name, "source": spec.source,
            "run": resolved_run(spec), "controller_file": ctl_file, "params": params, "emulated_params": emu,
            "controller": ctl, "sweep": sweep, "plan": plan,
            "nodes": {n: {"ros__parameters": dict(p)} for n, p in nodes.items()}, "separate": bool(separate),
            "driver_config": _driver_config() if spec.plant_kind != "sim" else None}


def _driver_config() -> Any:
    """The rig driver's shipped parameters (the run's rig_driver section goes over them)."""
    from torsion.runs.spec import shipped_driver_config
    try:
        return yaml.safe_load(shipped_driver_config().read_text())
    except (OSError, yaml.YAMLError):
        return None


def dumps(recipe: Mapping[str, Any]) -> str:
    """The recipe as the bag holds it: plain JSON (floats exact: repr; no NaN, which is not JSON)."""
    return json.dumps(recipe, sort_keys=False, allow_nan=False, separators=(",", ":"))


def write(recipe: Mapping[str, Any], path: str | Path) -> Path:
    """Write ``recipe`` to ``path`` (JSON); returns the path."""
    p = Path(path)
    p.write_text(dumps(recipe))
    return p


def parse(text: str, where: str) -> dict[str, Any]:
    """A recipe from its JSON text; RecipeError (one line naming ``where``) if it is not one this reads."""
    try:
        data = json.loads(text)
    except ValueError as err:
        raise RecipeError(f"{where}: {RECIPE_KEY} is not JSON ({err})") from None
    if not isinstance(data, dict):
        raise RecipeError(f"{where}: {RECIPE_KEY} is not a JSON object")
    v = data.get("recipe_version")
    if v != RECIPE_VERSION or isinstance(v, bool):
        raise RecipeError(f"{where}: {RECIPE_KEY} has recipe_version {v!r}; this torsion reads version "
                          f"{RECIPE_VERSION} (a newer torsion wrote it?)")
    return data


def read_file(path: str | Path) -> str:
    """The JSON text of a recipe file, checked (the recorder's ``recipe_file``); RecipeError in one line."""
    try:
        text = Path(path).read_text()
    except (OSError, UnicodeDecodeError) as err:
        raise RecipeError(f"recipe file {path}: cannot read: {getattr(err, 'strerror', None) or err}") from None
    parse(text, f"recipe file {path}")
    return text


def _mcap_text(files: list[Path]) -> str | None:
    from mcap.reader import make_reader
    for f in files:
        try:
            with open(f, "rb") as fh:
                for rec in make_reader(fh).iter_metadata():
                    if rec.name == RECIPE_KEY and MCAP_FIELD in rec.metadata:
                        return str(rec.metadata[MCAP_FIELD])
        except Exception:  # noqa: BLE001 - an unreadable file: the next, then none
            continue
    return None


def read_recipe(bag_path: str | Path) -> dict[str, Any] | None:
    """The recipe of a bag (a folder with metadata.yaml, or a lone .mcap), None when it has none.

    metadata.yaml's custom_data ``torsion.recipe`` first, else the MCAP metadata record of that name
    (a repaired or lone file). RecipeError (one line naming the bag): not JSON, an unknown recipe_version.
    """
    bag = Path(bag_path)
    text: str | None = None
    files: list[Path] = []
    if bag.is_dir():
        meta_file = bag / "metadata.yaml"
        try:
            meta = yaml.safe_load(meta_file.read_text())
        except (OSError, yaml.YAMLError) as err:
            raise RecipeError(f"bag {bag}: cannot read metadata.yaml ({str(err).splitlines()[0]})") from None
        info = meta.get("rosbag2_bagfile_information") if isinstance(meta, dict) else None
        if not isinstance(info, dict):
            raise RecipeError(f"bag {bag}: metadata.yaml has no rosbag2_bagfile_information")
        custom = info.get("custom_data") or {}
        if isinstance(custom, dict) and RECIPE_KEY in custom:
            text = str(custom[RECIPE_KEY])
        files = [bag / str(p) for p in info.get("relative_file_paths") or []]
    elif bag.is_file():
        files = [bag]
    else:
        raise RecipeError(f"bag {bag} does not exist")
    if text is None:
        text = _mcap_text(files)
    return None if text is None else parse(text, f"bag {bag}")


def require_recipe(bag_path: str | Path) -> dict[str, Any]:
    """:func:`read_recipe`, a bag without one a RecipeError."""
    r = read_recipe(bag_path)
    if r is None:
        raise RecipeError(f"bag {bag_path} holds no run recipe (metadata.yaml custom_data {RECIPE_KEY}): it was not "
                          "recorded by torsion sweep, or by one before recipes")
    return r


def _yaml(data: Any) -> str:
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=False)


def _file_name(mapping: Mapping[str, Any], fallback: str) -> str:
    """A parameter set's file name: its name (the set's name is its file's stem), made safe."""
    name = re.sub(r"[^A-Za-z0-9_.+-]", "_", str(mapping.get("name") or fallback)).strip(".") or fallback
    return f"{name}.yaml"


def replay_files(recipe: Mapping[str, Any], folder: Path, *, ports: tuple[str, str, str] | None = None,
                 where: str = "recipe") -> Path:
    """Write the recipe's run into ``folder`` (created) as files: the run file ``run.yaml`` naming the
    inlined parameter set(s) (``<set name>.yaml``) and the controller YAML (under its file's name)
    beside it; returns the run file (the run's name is the recipe's ``name``). A rig run needs ``ports``
    (this machine's serial ports; the recorded ones are another bench's), an emulator or sim run
    takes none."""
    run = recipe.get("run")
    if not isinstance(run, Mapping) or not isinstance(run.get("plant"), Mapping):
        raise RecipeError(f"{where}: the recipe has no run")
    run = json.loads(json.dumps(run))        # a deep copy
    plant = run["plant"]
    kind = plant.get("kind", "sim")
    if kind == "rig" and ports is None:
        raise RecipeError(f"{where}: a rig run (recorded on ports {', '.join(plant.get('ports') or [])}) replays "
                          "only on ports given: --ports MOTOR,LOAD,DRIVE")
    if kind != "rig" and ports is not None:
        raise RecipeError(f"{where}: --ports is for a rig run; this one ran on plant kind {kind}")
    if ports is not None:
        plant["ports"] = list(ports)
    folder.mkdir(parents=True, exist_ok=True)
    run_file = "run.yaml"
    ctl_file = _file_name({"name": Path(str(recipe.get("controller_file") or "controller.yaml")).stem}, "controller")
    if ctl_file == run_file:
        ctl_file = "controller.yaml"
    taken = {run_file, ctl_file}
    for body in (plant, run.get("sweep") or {}):       # the plant's set; the analyzer's, if the sweep named one
        if isinstance(body.get("params"), Mapping):
            body["params"] = _write_set(folder, body["params"], "plant", taken)
    ctl = run.get("controller")
    if isinstance(ctl, Mapping):
        cfg = dict(ctl["config"])
        if isinstance(cfg.get("params"), Mapping):
            cfg["params"] = _write_set(folder, cfg["params"], "controller_params", taken)
        node = f"{cfg.get('law', 'law')}_controller"
        (folder / ctl_file).write_text(_yaml({node: {"ros__parameters": cfg}}))
        run["controller"] = {"config": ctl_file}
    out = folder / run_file
    out.write_text(_yaml(run))
    return out


def _write_set(folder: Path, mapping: Mapping[str, Any], fallback: str, taken: set[str]) -> str:
    """A parameter set into ``folder`` as ``<its name>.yaml`` (the name a set takes from its file's stem);
    the same set again is the same file, another of the same name gets a numbered one."""
    f = _file_name(mapping, fallback)
    stem, i = f[:-5], 1
    while (folder / f).is_file() and yaml.safe_load((folder / f).read_text()) != dict(mapping) or f in taken:
        f, i = f"{stem}_{i}.yaml", i + 1
    (folder / f).write_text(_yaml(dict(mapping)))
    return f


__all__ = ["MCAP_FIELD", "RECIPE_FILE", "RECIPE_KEY", "RECIPE_VERSION", "RecipeError", "analyzer_parameters",
           "build", "dumps", "parse", "plan_of", "project_version", "read_file", "read_recipe", "replay_files",
           "require_recipe", "resolved_run", "write"]
