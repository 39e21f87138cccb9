"""Parameter sets of a coupled drive: YAML files with an explicit unit system.

A file has the keys::

    name: lofaro2008                 # optional
    units: oz-in | SI                # required
    inertias: [J_1, ..., J_m]        # actuator first, m >= 2, all > 0
    couplers: [{stiffness, damping}, ...]   # m - 1 of them, adjacent pairs
    damping: [b_1, ..., b_m]         # to ground (bearing, brake, tacho)
    motor: {resistance, inductance, back_emf, torque_constant[, supply_voltage, drive_pole_rad_s]}  # optional
    delay_s: 0.0                     # optional pure input delay, s (e.g. fitted to a rig sweep by torsion fit)
    torque_lag_rad_s: 2000.0         # optional: a torque-commanded drive applies its torque through the
                                     # first-order lag p/(s + p) of its current loop (bandwidth p, rad/s)
    description / source: free text  # optional

Every number is checked by :func:`torsion.checks.number` (ints, floats and
float literals such as ``23e-4``, which YAML 1.1 reads as a string; errors
name the key). ``load(name_or_path)`` accepts a built-in name (``lofaro2008``,
``lofaro2008-damped``, ``whalley2000``, and the Table 3 sweep
``lofaro2008-jl<J_L>`` such as ``lofaro2008-jl0.23``) or a file path.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from torsion.checks import number
from torsion.errors import ParameterError

#: Torque of 1 oz-in in N m (avoirdupois ounce-force times inch).
OZ_IN_TO_N_M = 0.00706155181422604
UNIT_SYSTEMS = {
    "SI": "torque N m, inertia kg m^2, stiffness N m/rad, damping N m s/rad, current A, voltage V",
    "oz-in": "torque oz-in, inertia oz-in-s^2, stiffness oz-in/rad, damping oz-in-s/rad, current A, voltage V",
}
#: Lofaro (2008) Table 3: the J_L values swept with J_a = 0.0023 and K_c = 55 fixed.
TABLE3_JL = (0.23, 0.023, 0.0046, 0.0033, 0.00115, 0.00023, 0.000023)

_TOP_KEYS = {"name", "units", "inertias", "couplers", "damping", "motor", "delay_s", "torque_lag_rad_s", "description",
             "source"}
_REQUIRED = ("units", "inertias", "couplers", "damping")
_COUPLER_KEYS = {"stiffness", "damping"}
_MOTOR_REQUIRED = ("resistance", "inductance", "back_emf", "torque_constant")
_MOTOR_KEYS = set(_MOTOR_REQUIRED) | {"supply_voltage", "drive_pole_rad_s"}


@dataclasses.dataclass(frozen=True)
class Motor:
    """DC-motor electrics: L di/dt = V - K_e w - R i, T = K_t i."""

    resistance: float          # ohm
    inductance: float          # H
    back_emf: float            # V s/rad
    torque_constant: float     # torque units per A
    supply_voltage: float = 24.0   # V, for duty-cycle input
    drive_pole_rad_s: float | None = None  # optional first-order lag of the drive, rad/s


@dataclasses.dataclass(frozen=True)
class DriveParams:
    """A validated m-inertia chain; see the module docstring for the keys."""

    inertias: tuple[float, ...]
    stiffness: tuple[float, ...]
    coupler_damping: tuple[float, ...]
    damping: tuple[float, ...]
    units: str
    motor: Motor | None = None
    name: str = "custom"
    delay_s: float = 0.0       # pure input delay, s: the command acts on the plant this much later
    torque_lag_rad_s: float | None = None  # torque input: the drive's current-loop lag p/(s + p), rad/s

    @property
    def m(self) -> int:
        """Number of inertias."""
        return len(self.inertias)

    def with_motor(self, motor: Motor | None) -> DriveParams:
        return dataclasses.replace(self, motor=motor)

    def replace(self, **changes: Any) -> DriveParams:
        """A copy with fields changed, validated again."""
        return from_mapping(to_mapping(dataclasses.replace(self, **changes)))

    def to_si(self) -> DriveParams:
        """The same drive in SI units (oz-in sets converted; SI returned as is)."""
        if self.units == "SI":
            return self
        f = OZ_IN_TO_N_M
        motor = self.motor and dataclasses.replace(self.motor, torque_constant=self.motor.torque_constant * f)
        return dataclasses.replace(
            self, units="SI", motor=motor,
            inertias=tuple(v * f for v in self.inertias),
            stiffness=tuple(v * f for v in self.stiffness),
            coupler_damping=tuple(v * f for v in self.coupler_damping),
            damping=tuple(v * f for v in self.damping),
        )


def _check_keys(mapping: Mapping[str, Any], allowed: set[str], where: str) -> None:
    unknown = sorted((k for k in mapping if k not in allowed), key=repr)  # keys may be any YAML scalar
    if unknown:
        raise ParameterError(f"unknown parameter key(s) {unknown} in {where}; allowed: {sorted(allowed)}")


def from_mapping(data: Mapping[str, Any], *, name: str = "custom") -> DriveParams:
    """Validate a parsed parameter mapping; errors name the offending key."""
    if not isinstance(data, Mapping):
        raise ParameterError(f"a parameter file must be a mapping, got {type(data).__name__}")
    _check_keys(data, _TOP_KEYS, "the parameter file")
    for key in _REQUIRED:
        if key not in data:
            raise ParameterError(f"missing parameter key '{key}'")
    units = data["units"]
    if not isinstance(units, str) or units not in UNIT_SYSTEMS:
        raise ParameterError(f"parameter 'units' must be one of {sorted(UNIT_SYSTEMS)}, got {units!r}")
    inertias = data["inertias"]
    if not isinstance(inertias, (list, tuple)) or len(inertias) < 2:
        raise ParameterError("parameter 'inertias' must be a list of at least 2 inertias (actuator first)")
    J = tuple(number(v, f"inertias[{i}]", positive=True) for i, v in enumerate(inertias))
    m = len(J)
    couplers = data["couplers"]
    if not isinstance(couplers, (list, tuple)) or len(couplers) != m - 1:
        raise ParameterError(f"parameter 'couplers' must list {m - 1} coupler(s) for {m} inertias")
    k, c = [], []
    for i, cpl in enumerate(couplers):
        if not isinstance(cpl, Mapping):
            raise ParameterError(f"parameter 'couplers[{i}]' must be a mapping with stiffness and damping")
        _check_keys(cpl, _COUPLER_KEYS, f"couplers[{i}]")
        for key in _COUPLER_KEYS:
            if key not in cpl:
                raise ParameterError(f"missing parameter key 'couplers[{i}].{key}'")
        k.append(number(cpl["stiffness"], f"couplers[{i}].stiffness", positive=True))
        c.append(number(cpl["damping"], f"couplers[{i}].damping", nonneg=True))
    damping = data["damping"]
    if not isinstance(damping, (list, tuple)) or len(damping) != m:
        raise ParameterError(f"parameter 'damping' must list {m} values (one per inertia, to ground)")
    b = tuple(number(v, f"damping[{i}]", nonneg=True) for i, v in enumerate(damping))
    motor = None
    if data.get("motor") is not None:
        md = data["motor"]
        if not isinstance(md, Mapping):
            raise ParameterError("parameter 'motor' must be a mapping")
        _check_keys(md, _MOTOR_KEYS, "motor")
        for key in _MOTOR_REQUIRED:
            if key not in md:
                raise ParameterError(f"missing parameter key 'motor.{key}'")
        pole = md.get("drive_pole_rad_s")
        motor = Motor(
            resistance=number(md["resistance"], "motor.resistance", positive=True),
            inductance=number(md["inductance"], "motor.inductance", positive=True),
            back_emf=number(md["back_emf"], "motor.back_emf", nonneg=True),
            torque_constant=number(md["torque_constant"], "motor.torque_constant", positive=True),
            supply_voltage=number(md.get("supply_voltage", 24.0), "motor.supply_voltage", positive=True),
            drive_pole_rad_s=None if pole is None else number(pole, "motor.drive_pole_rad_s", positive=True),
        )
    delay = number(data.get("delay_s", 0.0), "delay_s", nonneg=True)
    lag = data.get("torque_lag_rad_s")
    lag = None if lag is None else number(lag, "torque_lag_rad_s", positive=True)
    return DriveParams(J, tuple(k), tuple(c), b, units, motor, str(data.get("name", name)), delay, lag)


def to_mapping(p: DriveParams) -> dict[str, Any]:
    """The YAML mapping of a parameter set (inverse of ``from_mapping``)."""
    out: dict[str, Any] = {
        "name": p.name, "units": p.units, "inertias": list(p.inertias),
        "couplers": [{"stiffness": k, "damping": c} for k, c in zip(p.stiffness, p.coupler_damping)],
        "damping": list(p.damping),
    }
    if p.motor is not None:
        out["motor"] = {k: v for k, v in dataclasses.asdict(p.motor).items() if v is not None}
    if p.delay_s:
        out["delay_s"] = p.delay_s
    if p.torque_lag_rad_s is not None:
        out["torque_lag_rad_s"] = p.torque_lag_rad_s
    return out


def builtin_names() -> list[str]:
    files = resources.files("torsion") / "data" / "params"
    names = sorted(f.name[:-5] for f in files.iterdir() if f.name.endswith(".yaml"))
    return names + [f"lofaro2008-jl{jl:g}" for jl in TABLE3_JL]


def load(spec: str | Path) -> DriveParams:
    """Load a built-in set by name or a YAML file by path."""
    text_name = str(spec)
    if text_name.startswith("lofaro2008-jl"):
        try:
            jl = float(text_name[len("lofaro2008-jl"):])
        except ValueError:
            raise ParameterError(f"bad Table 3 set name {text_name!r}; "
                                 "use lofaro2008-jl<J_L>, e.g. lofaro2008-jl0.23") from None
        base = load("lofaro2008")
        return base.replace(inertias=(base.inertias[0], jl), name=text_name)
    res = resources.files("torsion") / "data" / "params" / f"{text_name}.yaml"
    if res.is_file():
        return from_mapping(yaml.safe_load(res.read_text()), name=text_name)
    path = Path(spec)
    if not path.is_file():
        raise ParameterError(f"no parameter set named {text_name!r} and no such file; "
                             f"built-in: {', '.join(builtin_names())}")
    try:
        data = yaml.safe_load(path.read_bytes().decode("utf-8"))
    except UnicodeDecodeError as err:
        raise ParameterError(f"{path}: not a UTF-8 text file ({err.reason} at byte {err.start})") from None
    except (yaml.YAMLError, ValueError, RecursionError) as err:  # ValueError: e.g. a date 2001-02-30
        raise ParameterError(f"{path}: not valid YAML: {' '.join(str(err).split())}") from None
    return from_mapping(data, name=path.stem)
