"""Campaign specs: which plants, which laws with which gains, which figures (YAML, validated once).

::

    campaign: robustness                 # name (optional)
    seed: 1                              # required when a parameter is sampled (uniform / normal)
    params: lofaro2008                   # the nominal plant: built-in name or YAML path (relative to the spec)
    samples: 200                         # draws of the sampled parameters
    parameters:                          # uncertain parameters, by their path in the parameter YAML
      inertias[1]:           {distribution: uniform, low: -20, high: 20, unit: "%"}
      couplers[0].stiffness: {distribution: normal, mean: 55, std: 5, unit: oz-in/rad}
      couplers[0].damping:   {distribution: grid, values: [0.004, 0.005, 0.006], unit: oz-in-s/rad}
    laws:                                # each law on every plant, for every combination of its gains
      - law: notch                       # p | notch | lowpass | re | smc | modal (torsion.laws.config)
        name: notch                      # row label (optional; default the law)
        dt_s: 1.0e-3                     # loop period, s
        gains: {kp: 0.3, kd: [0.005, 0.01]}   # a list is a grid (list-valued gains: a list of lists)
    figures:
      method: auto                       # closed loop: analytic | swept | auto (analytic for linear laws)
      open_loop: analytic                # w_ar, w_r, open-loop peak-to-dip, dB separation: analytic | swept
      points: 25                         # log-spaced band points of the TR figures (plus 40 at each of w_ar, w_r)
      step: {amplitude_rad: 0.1, duration_s: 1.0, max_duration_s: 30.0}
    sweep: {amplitude: 0.01, settle_s: 0.2, measure_periods: 2}   # swept members: torsion.figures.SweepSettings
    maps: {x: "inertias[1]", y: "couplers[0].stiffness", metric: tr_mag_change_db}

Plants from an identification (``fit`` instead of, or beside, ``parameters``)::

    fit: {result: out/fit/fit.json, confidence: 0.95}   # a torsion fit result (relative to the spec)
    seed: 1
    samples: 100

draws the fit's free parameters jointly from the normal distribution of its values and covariance
(fit.json ``params``, ``free``, ``covariance``), keeping the draws inside the ``confidence``
ellipsoid (Mahalanobis distance below the chi-squared quantile) and physical (> 0; dampings >= 0).
``params`` then defaults to the ``fit.yaml`` beside fit.json (the fitted set, the nominal plant the
laws are designed on); ``parameters`` may vary other paths as well.

Units: a distribution's numbers are in its ``unit``: the nominal set's unit for that quantity (or
the other system's: oz-in and SI both accepted and converted), or ``%`` of the nominal value.
Members: for each law, for each gain combination, for each plant (the grid's combinations times
the ``samples`` draws); the draws depend only on the seed and the parameter's path, so the same
spec gives the same plants member for member, on any number of workers.

Every error is one line naming the key (:class:`SpecError`).
"""
from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import re
import zlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal, cast, overload

import numpy as np
import yaml
from numpy.typing import ArrayLike

from torsion import params as params_mod
from torsion.checks import number
from torsion.errors import TorsionError
from torsion.figures import SweepSettings


class SpecError(TorsionError, ValueError):
    """A campaign spec is wrong; the message names the key."""


_TOP = {"campaign", "seed", "params", "samples", "parameters", "fit", "laws", "figures", "sweep", "maps", "description"}
_FIT_KEYS = {"result", "confidence"}
_DIST_KEYS = {"uniform": {"low", "high"}, "normal": {"mean", "std"}, "grid": {"values"}}
_LAW_KEYS = {"law", "name", "dt_s", "gains"}
_FIG_KEYS = {"method", "open_loop", "points", "step"}
_STEP_KEYS = {"amplitude_rad", "duration_s", "max_duration_s"}
_MAP_KEYS = {"x", "y", "metric"}
METHODS = ("auto", "analytic", "swept")
_PATH = re.compile(r"^(inertias|damping)\[(\d+)\]$|^couplers\[(\d+)\]\.(stiffness|damping)$|^motor\.(\w+)$"
                   r"|^(delay_s|torque_lag_rad_s)$")

#: quantity of each parameter path -> unit per unit system (SI, oz-in); the oz-in numbers are
#: torque-based, so every oz-in quantity converts to SI by the same OZ_IN_TO_N_M factor.
_UNITS = {
    "inertia": ("kg m^2", "oz-in-s^2"), "stiffness": ("N m/rad", "oz-in/rad"),
    "damping": ("N m s/rad", "oz-in-s/rad"), "torque_constant": ("N m/A", "oz-in/A"),
    "resistance": ("ohm", "ohm"), "inductance": ("H", "H"), "back_emf": ("V s/rad", "V s/rad"),
    "supply_voltage": ("V", "V"), "drive_pole_rad_s": ("rad/s", "rad/s"),
    "delay_s": ("s", "s"), "torque_lag_rad_s": ("rad/s", "rad/s"),
}


def quantity(path: str) -> str:
    m = _PATH.match(path)
    if not m:
        raise SpecError(f"parameters: unknown parameter path {path!r}; use inertias[i], damping[i], "
                        "couplers[i].stiffness, couplers[i].damping or motor.<field>")
    if m.group(1):
        return "inertia" if m.group(1) == "inertias" else "damping"
    if m.group(4):
        return m.group(4)
    if m.group(6):
        return m.group(6)
    field = m.group(5)
    if field not in _UNITS:
        raise SpecError(f"parameters: unknown motor field in {path!r}; motor fields: "
                        f"{sorted(k for k in _UNITS if k not in ('inertia', 'stiffness', 'damping'))}")
    return field


def get_path(mapping: Mapping[str, Any], path: str) -> Any:
    """The value at ``path`` in a parameter mapping (params.to_mapping), or None if absent."""
    q = quantity(path)
    m = _PATH.match(path)
    assert m
    try:
        if m.group(1):
            return mapping[m.group(1)][int(m.group(2))]
        if m.group(4):
            return mapping["couplers"][int(m.group(3))][m.group(4)]
        if m.group(6):
            return mapping.get(q, 0.0 if q == "delay_s" else None)
        return (mapping.get("motor") or {}).get(q)
    except (IndexError, KeyError):
        return None


def set_path(mapping: dict[str, Any], path: str, value: float) -> None:
    m = _PATH.match(path)
    assert m
    if m.group(1):
        mapping[m.group(1)][int(m.group(2))] = value
    elif m.group(4):
        mapping["couplers"][int(m.group(3))][m.group(4)] = value
    elif m.group(6):
        mapping[m.group(6)] = value
    else:
        if mapping.get("motor") is None:
            raise SpecError(f"parameters: {path!r}: the nominal set has no motor")
        mapping["motor"][m.group(5)] = value


@dataclasses.dataclass(frozen=True)
class Distribution:
    path: str
    kind: str                      # uniform | normal | grid
    numbers: tuple[float, ...]     # (low, high) | (mean, std) | grid values, in the spec's unit
    unit: str
    nominal: float | None          # the nominal set's value (base units)
    factor: float                  # spec unit -> base unit (1 for %)

    def to_base(self, v: ArrayLike) -> np.ndarray:
        if self.unit == "%":
            return cast(float, self.nominal) * (1.0 + np.asarray(v, float) / 100.0)  # % needs a nominal value
        return np.asarray(v, float) * self.factor

    def draw(self, seed: int, n: int) -> np.ndarray:
        """n draws in base units; the stream depends only on (seed, path)."""
        rng = np.random.default_rng([seed, zlib.crc32(self.path.encode())])
        a, b = self.numbers
        raw = rng.uniform(a, b, n) if self.kind == "uniform" else rng.normal(a, b, n)
        return self.to_base(raw)


@dataclasses.dataclass(frozen=True)
class FitDraws:
    """Plants drawn jointly from a ``torsion fit`` result (module docstring: ``fit``)."""

    source: str                              # the fit.json, as given
    paths: tuple[str, ...]                   # its free parameters
    mean: tuple[float, ...]                  # their fitted values (the fit's units)
    cov: tuple[tuple[float, ...], ...]       # their covariance
    confidence: float                        # draws kept inside this ellipsoid

    def draw(self, seed: int, n: int) -> np.ndarray:
        """(n, len(paths)) draws; the stream depends only on the seed and the paths."""
        import scipy.stats
        mean, cov = np.array(self.mean), np.array(self.cov)
        rng = np.random.default_rng([seed, zlib.crc32(("fit:" + ",".join(self.paths)).encode())])
        limit = float(scipy.stats.chi2.ppf(self.confidence, len(self.paths)))
        icov = np.linalg.pinv(cov)
        floor = np.array([0.0 if quantity(p) == "damping" or p == "delay_s" else np.finfo(float).tiny
                          for p in self.paths])
        out: list[np.ndarray] = []
        for _ in range(1000):
            x = rng.multivariate_normal(mean, cov, size=max(n, 64), method="eigh")
            d = x - mean
            keep = (np.einsum("ij,jk,ik->i", d, icov, d) <= limit) & np.all(x >= floor, axis=1)
            out.extend(x[keep])
            if len(out) >= n:
                return np.array(out[:n])
        raise SpecError(f"fit: {self.source}: fewer than {n} physical draws within the {self.confidence:g} "
                        f"ellipsoid in 1000 batches (the covariance reaches zero or below)")


def load_fit(ref: str, confidence: float, where: str = "fit") -> tuple[dict[str, Any], FitDraws]:
    """(the fitted parameter mapping, its draws) of a torsion fit result ``fit.json``."""
    try:
        doc = json.loads(Path(ref).read_text())
    except (OSError, ValueError) as err:
        raise SpecError(f"{where}.result: cannot read the torsion fit result {ref}: "
                        f"{getattr(err, 'strerror', None) or err}") from None
    if not isinstance(doc, Mapping) or not all(k in doc for k in ("params", "free", "covariance")):
        raise SpecError(f"{where}.result: {ref} is not a torsion fit result with a covariance "
                        f"(fit.json with params, free, covariance: rerun torsion fit)")
    if doc["covariance"] is None:
        raise SpecError(f"{where}.result: {ref} has no covariance (the fit did not converge to one)")
    if not 0.0 < confidence < 1.0:
        raise SpecError(f"{where}.confidence: must be in (0, 1), got {confidence!r}")
    mapping = dict(doc["params"])
    paths = tuple(str(p) for p in doc["free"])
    for p in paths:
        quantity(p)
    mean = tuple(float(get_path(mapping, p) or 0.0) for p in paths)
    cov = tuple(tuple(float(v) for v in row) for row in doc["covariance"])
    if len(cov) != len(paths) or any(len(r) != len(paths) for r in cov):
        raise SpecError(f"{where}.result: {ref}: covariance is not {len(paths)} x {len(paths)} (free: {list(paths)})")
    return mapping, FitDraws(ref, paths, mean, cov, float(confidence))


@dataclasses.dataclass(frozen=True)
class LawEntry:
    name: str
    law: str
    dt_s: float
    gains: dict[str, list[Any]]        # gain -> grid values (given ones only)

    def combinations(self) -> list[dict[str, Any]]:
        keys = sorted(self.gains)
        return [dict(zip(keys, vals)) for vals in itertools.product(*(self.gains[k] for k in keys))]


@dataclasses.dataclass(frozen=True)
class FigureSettings:
    method: str = "auto"
    open_loop: str = "analytic"
    points: int = 25
    step_amplitude_rad: float = 0.1
    step_duration_s: float = 1.0
    step_max_duration_s: float = 30.0
    sweep: SweepSettings = SweepSettings()


@dataclasses.dataclass(frozen=True)
class Spec:
    name: str
    params_ref: str                    # built-in name or resolved path
    nominal: params_mod.DriveParams
    seed: int | None
    samples: int
    distributions: tuple[Distribution, ...]
    laws: tuple[LawEntry, ...]
    figures: FigureSettings
    maps: dict[str, str]
    text: str                          # the spec's YAML text, as read
    fit: FitDraws | None = None        # plants drawn from a torsion fit result

    @property
    def varied(self) -> tuple[str, ...]:
        return tuple(d.path for d in self.distributions) + (self.fit.paths if self.fit else ())

    def digest(self) -> str:
        """A hash of what the members depend on (the parsed spec, not its formatting)."""
        doc = {"params": params_mod.to_mapping(self.nominal), "seed": self.seed, "samples": self.samples,
               "distributions": [dataclasses.asdict(d) for d in self.distributions],
               "laws": [dataclasses.asdict(le) for le in self.laws], "figures": dataclasses.asdict(self.figures),
               **({"fit": dataclasses.asdict(self.fit)} if self.fit else {})}
        return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()[:16]

    def plants(self) -> list[dict[str, float]]:
        """Every plant as {path: value in base units}: grid combinations x sampled draws."""
        grid = [d for d in self.distributions if d.kind == "grid"]
        sampled = [d for d in self.distributions if d.kind != "grid"]
        draws = {d.path: d.draw(self.seed or 0, self.samples) for d in sampled}
        if self.fit:
            joint = self.fit.draw(self.seed or 0, self.samples)
            draws.update({p: joint[:, j] for j, p in enumerate(self.fit.paths)})
        out = []
        for combo in itertools.product(*(list(d.to_base(d.numbers)) for d in grid)):
            for s in range(self.samples if draws else 1):
                plant = {d.path: float(v) for d, v in zip(grid, combo)}
                plant.update({p: float(v[s]) for p, v in draws.items()})
                out.append({p: plant[p] for p in self.varied})
        return out

    def drive_params(self) -> list[params_mod.DriveParams]:
        """Every plant of :meth:`plants` as a parameter set (the nominal set with the values put in)."""
        nominal = params_mod.to_mapping(self.nominal)
        return [plant_params(nominal, v, f"{self.name}-plant{i}") for i, v in enumerate(self.plants())]


def plant_params(nominal: Mapping[str, Any], values: Mapping[str, float], name: str) -> params_mod.DriveParams:
    """The parameter set ``nominal`` (params.to_mapping) with the values at their paths."""
    import copy
    mapping = copy.deepcopy(dict(nominal))
    for path, v in values.items():
        set_path(mapping, path, v)
    return params_mod.from_mapping(mapping, name=name)


@overload
def _number(v: Any, key: str, *, positive: bool = False, integer: Literal[True]) -> int: ...
@overload
def _number(v: Any, key: str, *, positive: bool = False, integer: bool = False) -> float: ...
def _number(v: Any, key: str, *, positive: bool = False, integer: bool = False) -> float:
    """torsion.checks.number, the core's one number check (YAML strings like 1e-3 are numbers)."""
    x = number(v, key, kind="key", error=SpecError, positive=positive)
    if integer:
        if x != int(x):
            raise SpecError(f"key '{key}' must be an integer, got {v!r}")
        return int(x)
    return x


def _keys(m: Any, allowed: set[str], where: str) -> Mapping[str, Any]:
    if not isinstance(m, Mapping):
        raise SpecError(f"{where}: must be a mapping, got {type(m).__name__}")
    unknown = sorted(set(m) - allowed)
    if unknown:
        raise SpecError(f"{where}: unknown key {unknown[0]!r}; allowed: {sorted(allowed)}")
    return m


def _distribution(path: str, d: Any, nominal: params_mod.DriveParams) -> Distribution:
    where = f"parameters.{path}"
    q = quantity(path)
    if not isinstance(d, Mapping):
        raise SpecError(f"{where}: must be a mapping with distribution and unit")
    kind = d.get("distribution")
    if kind not in _DIST_KEYS:
        raise SpecError(f"{where}.distribution: must be uniform, normal or grid, got {kind!r}")
    _keys(d, _DIST_KEYS[kind] | {"distribution", "unit"}, where)
    for k in sorted(_DIST_KEYS[kind]):
        if k not in d:
            raise SpecError(f"{where}.{k}: missing (a {kind} distribution needs {sorted(_DIST_KEYS[kind])})")
    unit = d.get("unit")
    si, oz = _UNITS[q]
    if unit is None:
        raise SpecError(f"{where}.unit: missing; use {oz if nominal.units == 'oz-in' else si!r} or '%'")
    base_mapping = params_mod.to_mapping(nominal)
    nom = get_path(base_mapping, path)
    if nom is None and not (path == "motor.drive_pole_rad_s" and base_mapping.get("motor")):
        raise SpecError(f"{where}: the nominal set {nominal.name!r} has no such parameter")
    if unit == "%":
        if nom is None or nom == 0:
            raise SpecError(f"{where}.unit: '%' needs a nonzero nominal value, {nominal.name!r} has {nom!r}")
        factor = 1.0
    elif unit in (si, oz):
        here = oz if nominal.units == "oz-in" else si
        factor = 1.0 if unit == here else (params_mod.OZ_IN_TO_N_M if unit == oz else 1.0 / params_mod.OZ_IN_TO_N_M)
    else:
        raise SpecError(f"{where}.unit: must be {oz!r} (oz-in), {si!r} (SI) or '%', got {unit!r}")
    if kind == "grid":
        vals = d["values"]
        if not isinstance(vals, list) or not vals:
            raise SpecError(f"{where}.values: must be a non-empty list")
        numbers = tuple(_number(v, f"{where}.values[{i}]") for i, v in enumerate(vals))
    elif kind == "uniform":
        numbers = (_number(d["low"], f"{where}.low"), _number(d["high"], f"{where}.high"))
        if not numbers[0] < numbers[1]:
            raise SpecError(f"{where}: uniform needs low < high, got low {numbers[0]!r}, high {numbers[1]!r}")
    else:
        numbers = (_number(d["mean"], f"{where}.mean"), _number(d["std"], f"{where}.std", positive=True))
    return Distribution(path, kind, numbers, unit, None if nom is None else float(nom), factor)


def _law(i: int, e: Any, nominal_ref: str) -> LawEntry:
    from torsion.laws.config import LAW_KEYS, build_law
    where = f"laws[{i}]"
    _keys(e, _LAW_KEYS, where)
    law = e.get("law")
    if law not in LAW_KEYS:
        raise SpecError(f"{where}.law: must be one of {sorted(LAW_KEYS)}, got {law!r}")
    if "dt_s" not in e:
        raise SpecError(f"{where}.dt_s: missing (the loop period, s)")
    dt = _number(e["dt_s"], f"{where}.dt_s", positive=True)
    gains_in = _keys(e.get("gains") or {}, set(LAW_KEYS[law]), f"{where}.gains")
    gains: dict[str, list[Any]] = {}
    for k, v in gains_in.items():
        listy = isinstance(LAW_KEYS[law][k][0], list)
        if isinstance(v, list) and (not listy or (v and isinstance(v[0], list))):
            if not v:
                raise SpecError(f"{where}.gains.{k}: an empty grid")
            gains[k] = list(v)
        else:
            gains[k] = [v]
    entry = LawEntry(str(e.get("name") or law), law, dt, gains)
    for combo in entry.combinations():     # every combination must build: errors now, not per member
        try:
            build_law({"law": law, "params": nominal_ref, **combo})
        except TorsionError as err:
            raise SpecError(f"{where}.gains {combo}: {err}") from None
    return entry


def loads(text: str, base_dir: Path = Path(".")) -> Spec:
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise SpecError(f"not valid YAML: {' '.join(str(err).split())}") from None
    doc = _keys(doc, _TOP, "the spec")
    fit_doc = _keys(doc["fit"], _FIT_KEYS, "fit") if doc.get("fit") is not None else None
    fit_ref = ""
    if fit_doc is not None:
        if "result" not in fit_doc:
            raise SpecError("fit.result: missing (a torsion fit result, fit.json)")
        fit_ref = str(base_dir / str(fit_doc["result"]))
        if "params" not in doc:
            beside = Path(fit_ref).parent / "fit.yaml"
            if not beside.is_file():
                raise SpecError(f"params: missing, and there is no fit.yaml beside {fit_ref} to design on")
            doc = {**doc, "params": str(beside)}
    for k in ("params", "laws"):
        if k not in doc:
            raise SpecError(f"{k}: missing")
    ref = str(doc["params"])
    if ref not in params_mod.builtin_names() and not ref.startswith("lofaro2008-jl"):
        path = (base_dir / ref)
        ref = str(path if path.is_file() else ref)
    try:
        nominal = params_mod.load(ref)
    except TorsionError as err:
        raise SpecError(f"params: {err}") from None
    if nominal.m != 2:
        raise SpecError(f"params: the TR figures are defined for two inertias; {nominal.name!r} has {nominal.m}")
    dists = tuple(_distribution(str(p), d, nominal) for p, d in (_keys(doc.get("parameters") or {}, set(
        map(str, (doc.get("parameters") or {}).keys())), "parameters")).items())
    fit = None
    if fit_doc is not None:
        mapping, fit = load_fit(fit_ref, _number(fit_doc.get("confidence", 0.95), "fit.confidence"))
        if mapping.get("units") != nominal.units:
            raise SpecError(f"fit.result: {fit_ref} is in {mapping.get('units')!r} units, the nominal set "
                            f"{nominal.name!r} in {nominal.units!r}")
        both = sorted(set(fit.paths) & {d.path for d in dists})
        if both:
            raise SpecError(f"parameters.{both[0]}: also drawn from the fit ({fit_ref}); vary it in one place")
    sampled = any(d.kind != "grid" for d in dists) or fit is not None
    seed = doc.get("seed")
    if seed is not None:
        seed = _number(seed, "seed", integer=True)
        if seed < 0:
            raise SpecError(f"seed: must be >= 0, got {seed!r}")
    elif sampled:
        raise SpecError("seed: missing; a campaign with uniform, normal or fit-drawn parameters needs a seed "
                        "(so that it is reproducible member for member)")
    samples = _number(doc.get("samples", 1), "samples", positive=True, integer=True)
    if doc.get("samples") is not None and not sampled:
        raise SpecError("samples: given, but no parameter is sampled (uniform, normal or fit)")
    laws_doc = doc["laws"]
    if not isinstance(laws_doc, list) or not laws_doc:
        raise SpecError("laws: must be a non-empty list")
    laws = tuple(_law(i, e, ref) for i, e in enumerate(laws_doc))
    names = [le.name for le in laws]
    if len(set(names)) != len(names):
        raise SpecError(f"laws: names must be unique (set 'name'), got {names}")
    f = _keys(doc.get("figures") or {}, _FIG_KEYS, "figures")
    if f.get("method", "auto") not in METHODS:
        raise SpecError(f"figures.method: must be one of {list(METHODS)}, got {f.get('method')!r}")
    if f.get("open_loop", "analytic") not in ("analytic", "swept"):
        raise SpecError(f"figures.open_loop: must be analytic or swept, got {f.get('open_loop')!r}")
    st = _keys(f.get("step") or {}, _STEP_KEYS, "figures.step")
    sw = _keys(doc.get("sweep") or {}, {fl.name for fl in dataclasses.fields(SweepSettings)}, "sweep")
    sweep_keys: dict[str, Any] = {k: (_number(v, f"sweep.{k}", integer=True) if k == "measure_periods"
                                      else _number(v, f"sweep.{k}")) for k, v in sw.items()}
    sweep = SweepSettings(**sweep_keys)
    fig = FigureSettings(
        method=f.get("method", "auto"), open_loop=f.get("open_loop", "analytic"),
        points=_number(f.get("points", 25), "figures.points", positive=True, integer=True),
        step_amplitude_rad=_number(st.get("amplitude_rad", 0.1), "figures.step.amplitude_rad", positive=True),
        step_duration_s=_number(st.get("duration_s", 1.0), "figures.step.duration_s", positive=True),
        step_max_duration_s=_number(st.get("max_duration_s", 30.0), "figures.step.max_duration_s", positive=True),
        sweep=sweep)
    from torsion.figures import is_linear
    from torsion.laws.config import build_law
    if fig.method == "analytic":
        for i, le in enumerate(laws):
            if not is_linear(build_law({"law": le.law, "params": ref})):
                raise SpecError(f"figures.method: analytic covers linear laws; laws[{i}] ({le.law}) is nonlinear: "
                                "use auto or swept")
    maps = dict(_keys(doc.get("maps") or {}, _MAP_KEYS, "maps"))
    for k in ("x", "y"):
        varied = [d.path for d in dists] + list(fit.paths if fit else ())
        if k in maps and maps[k] not in varied:
            raise SpecError(f"maps.{k}: {maps[k]!r} is not a varied parameter; varied: {varied}")
    if "metric" in maps:
        from torsion.campaign.columns import FIGURES
        if maps["metric"] not in FIGURES:
            raise SpecError(f"maps.metric: unknown figure {maps['metric']!r}; figures: {sorted(FIGURES)}")
    return Spec(str(doc.get("campaign") or "campaign"), ref, nominal, seed, int(samples), dists, laws, fig, maps, text,
                fit)


def load(path: str | Path) -> Spec:
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as err:
        raise SpecError(f"cannot read campaign spec {path}: {err.strerror}") from None
    try:
        return loads(text, p.parent)
    except SpecError as err:
        raise SpecError(f"{p.name}: {err}") from None
