"""Reference trajectories with their first and second derivatives (what SMC needs).

    step   position = amplitude for t >= start_s (derivatives 0; the jump is the step)
    sine   position = offset + amplitude sin(w (t - start_s)) for t >= start_s, with exact derivatives
"""
from __future__ import annotations

import dataclasses
import math

from torsion.errors import LawError
from torsion.laws.base import Reference

KINDS = ("step", "sine")


@dataclasses.dataclass(frozen=True)
class Trajectory:
    kind: str = "step"
    amplitude: float = 0.1        # rad
    w_rad_s: float = 10.0         # sine only
    offset: float = 0.0           # rad
    start_s: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise LawError(f"trajectory kind must be one of {KINDS}, got {self.kind!r}")
        for name in ("amplitude", "w_rad_s", "offset", "start_s"):
            if not math.isfinite(getattr(self, name)):
                raise LawError(f"trajectory {name} must be finite")
        if self.kind == "sine" and self.w_rad_s <= 0:
            raise LawError(f"sine w_rad_s must be > 0, got {self.w_rad_s!r}")

    def at(self, t_s: float) -> Reference:
        if t_s < self.start_s:
            return Reference(self.offset, 0.0, 0.0)
        if self.kind == "step":
            return Reference(self.offset + self.amplitude, 0.0, 0.0)
        ph = self.w_rad_s * (t_s - self.start_s)
        a, w = self.amplitude, self.w_rad_s
        return Reference(self.offset + a * math.sin(ph), a * w * math.cos(ph), -a * w * w * math.sin(ph))
