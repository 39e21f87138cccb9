"""What a tuning varies: the gains of one law kind, as a vector x within bounds, and back.

Gains vary on log scales (kp, kd: +-``decades`` around the starting design's; the notch width),
the notch centre as a ratio to the nominal w_r, the notch depth as a ratio to its width (0 =
infinite notch), the low-pass corner as a ratio to the nominal (w_ar + w_r)/2. Every candidate is
a controller configuration (``torsion.laws.config`` keys) that ``build_law`` builds as the
controller node does.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from torsion.errors import LawError
from torsion.model import ChainModel
from torsion.params import DriveParams

#: the law kinds ``torsion tune`` tunes -> the controller node section it writes
KINDS = {"notch": "notch_controller", "pd": "p_controller", "lowpass": "lowpass_controller"}


@dataclasses.dataclass(frozen=True)
class Axis:
    key: str            # the controller config key
    lo: float           # bounds of x
    hi: float
    scale: str          # log: value = 10**x | ratio: value = x * ref | plain: value = x
    ref: float = 1.0
    unit: str = ""

    def value(self, x: float) -> float:
        return float(10.0 ** x if self.scale == "log" else x * self.ref if self.scale == "ratio" else x)

    def coordinate(self, v: float) -> float:
        c = math.log10(v) if self.scale == "log" else v / self.ref if self.scale == "ratio" else v
        return float(min(max(c, self.lo), self.hi))


@dataclasses.dataclass(frozen=True)
class Space:
    kind: str
    law: str                      # build_law's law name
    axes: tuple[Axis, ...]
    fixed: dict[str, Any]         # the config's other keys (law, params, mode, period_s, ...)

    @property
    def bounds(self) -> list[tuple[float, float]]:
        return [(a.lo, a.hi) for a in self.axes]

    def config(self, x: np.ndarray) -> dict[str, Any]:
        cfg = dict(self.fixed)
        for a, xi in zip(self.axes, x):
            cfg[a.key] = a.value(float(xi))
        if "notch_depth" in cfg:                  # depth is a ratio of the width
            cfg["notch_depth"] = cfg["notch_depth"] * cfg["notch_width"]
        return cfg

    def coordinates(self, cfg: dict[str, Any]) -> np.ndarray:
        c = dict(cfg)
        if "notch_depth" in c:
            c["notch_depth"] = c["notch_depth"] / c["notch_width"]
        return np.array([a.coordinate(float(c[a.key])) for a in self.axes])


def space(kind: str, nominal: DriveParams, params_ref: str, start: dict[str, Any], *, mode: str, dt_s: float,
          decades: float = 1.5) -> Space:
    """The search space of ``kind`` around the starting configuration ``start`` (its kp and kd)."""
    if kind not in KINDS:
        raise LawError(f"torsion tune tunes {', '.join(KINDS)}; got {kind!r}")
    kp, kd = float(start["kp"]), float(start.get("kd", 0.0))
    if kp <= 0 or kd <= 0:
        raise LawError(f"the starting design needs kp > 0 and kd > 0 (PD: a torque-driven plant is a double "
                       f"integrator), got kp {kp:g}, kd {kd:g}")
    mdl = ChainModel(nominal, mode)
    gains = (Axis("kp", math.log10(kp) - decades, math.log10(kp) + decades, "log", unit="command units per rad"),
             Axis("kd", math.log10(kd) - decades, math.log10(kd) + decades, "log", unit="command units per rad/s"))
    fixed: dict[str, Any] = {"params": params_ref, "mode": mode}
    if kind == "pd":
        return Space(kind, "p", gains, {"law": "p", **fixed})
    axes: tuple[Axis, ...]
    if kind == "notch":
        axes = gains + (Axis("notch_w_rad_s", 0.6, 1.6, "ratio", mdl.w_r_rad_s, "rad/s"),
                        Axis("notch_width", math.log10(0.01), math.log10(0.7), "log"),
                        Axis("notch_depth", 0.0, 0.9, "plain"))
        return Space(kind, "notch", axes, {"law": "notch", **fixed, "period_s": float(dt_s)})
    wc = 0.5 * (mdl.w_ar_rad_s + mdl.w_r_rad_s)
    axes = gains + (Axis("cutoff_w_rad_s", 0.3, 4.0, "ratio", wc, "rad/s"),)
    return Space(kind, "lowpass", axes, {"law": "lowpass", **fixed, "order": int(start.get("order", 4))})
