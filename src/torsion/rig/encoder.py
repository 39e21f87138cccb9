"""Encoder geometry, 24-bit unwrapping and the velocity/acceleration estimator.

Gearbox convention (the bench's, used by the emulator and the driver alike):
the thesis model's ``th_a`` is the actuator angle in the frame where the
coupler law ``K_c (th_a - th_L)`` holds, i.e. the **gearbox output** (the
motor-side inertia and motor constants are taken as already referred to that
shaft). The motor encoder sits on the armature *before* the 6.75:1 gearbox,
so it turns ``gear_ratio`` times as far::

    motor counts = floor(th_a * gear_ratio * 4 * 1024 / (2 pi))     (mod 2**24)
    load counts  = floor(th_L * 4 * 2500 / (2 pi))                  (mod 2**24)
    State.position[0] = 2 pi * unwrapped_motor_counts / (4 * 1024 * gear_ratio)
    State.position[1] = 2 pi * unwrapped_load_counts / (4 * 2500)

so position[0] - position[1] is the coupler twist. Resolution: 227.3 urad
on the actuator (27648 counts/rad), 628.3 urad on the load (10000 counts/rev).
``gear_ratio = 1`` gives the armature frame instead.
"""
from __future__ import annotations

import dataclasses
import math
from collections import deque

import numpy as np

from torsion.rig.ad4 import COUNTER_MODULUS
from torsion.rig.errors import RigConfigError


@dataclasses.dataclass(frozen=True)
class EncoderGeometry:
    """Counts per radian of the modelled shaft: 4 * cpr * gear_ratio / (2 pi)."""

    cpr: int                  # lines (cycles) per revolution of the encoder
    quadrature: int = 4       # counts per cycle (x4)
    gear_ratio: float = 1.0   # encoder shaft turns per modelled-shaft turn

    def __post_init__(self) -> None:
        if (self.cpr <= 0 or self.quadrature not in (1, 2, 4)
                or not (self.gear_ratio > 0 and math.isfinite(self.gear_ratio))):
            raise RigConfigError(f"bad encoder geometry: cpr={self.cpr!r} (> 0), quadrature={self.quadrature!r} "
                                 f"(1, 2, 4), gear_ratio={self.gear_ratio!r} (> 0)")

    @property
    def counts_per_rad(self) -> float:
        return self.quadrature * self.cpr * self.gear_ratio / (2.0 * math.pi)

    @property
    def rad_per_count(self) -> float:
        return 1.0 / self.counts_per_rad

    def counts(self, angle_rad: float) -> int:
        """The (unwrapped) count an ideal quantizing encoder shows at this angle."""
        return math.floor(angle_rad * self.counts_per_rad)

    def angle_rad(self, counts: float) -> float:
        return counts * self.rad_per_count


@dataclasses.dataclass
class RigGeometry:
    """The rig's encoders as options (the driver's and the emulator's): the one home of the rig's geometry."""

    motor_cpr: int = 1024        # motor encoder lines per revolution (on the armature, before the gearbox)
    load_cpr: int = 2500         # load encoder lines per revolution
    gear_ratio: float = 6.75     # motor encoder turns per actuator (gearbox output) turn

    def geometry(self) -> tuple[EncoderGeometry, EncoderGeometry]:
        """(motor, load), both x4: the motor encoder read at the gearbox output, the load direct."""
        return EncoderGeometry(self.motor_cpr, 4, self.gear_ratio), EncoderGeometry(self.load_cpr, 4, 1.0)


MOTOR_GEOMETRY, LOAD_GEOMETRY = RigGeometry().geometry()
#: the rig's encoder resolution per inertia (actuator, load), rad
RIG_RESOLUTION_RAD = (MOTOR_GEOMETRY.rad_per_count, LOAD_GEOMETRY.rad_per_count)


class Unwrapper:
    """Accumulates signed deltas between 24-bit reads: delta in [-2**23, 2**23).

    This is correct while the counter moves less than 2**23 counts between
    two reads. ``max_delta`` (counts, 0 = off) rejects a read that implies a
    larger step (a corrupted frame) instead of integrating it.
    """

    def __init__(self, modulus: int = COUNTER_MODULUS, max_delta: int = 0) -> None:
        self.modulus, self.half = modulus, modulus // 2
        self.max_delta = int(max_delta)
        self.last_raw: int | None = None
        self.total = 0
        self.rejected = 0

    def reset(self) -> None:
        self.last_raw = None
        self.total = 0

    def rebase(self) -> None:
        """Forget the last raw read but keep the total (after a reconnect: the next read re-anchors)."""
        self.last_raw = None

    def update(self, raw: int) -> int | None:
        """Unwrapped count after this read, or None when the read was rejected."""
        raw = int(raw) % self.modulus
        if self.last_raw is None:
            self.last_raw = raw
            if self.total == 0:
                self.total = raw if raw < self.half else raw - self.modulus
            return self.total
        delta = (raw - self.last_raw + self.half) % self.modulus - self.half
        if self.max_delta and abs(delta) > self.max_delta:
            self.rejected += 1
            return None
        self.last_raw = raw
        self.total += delta
        return self.total


class PolyEstimator:
    """Velocity and acceleration by a least-squares quadratic over the last N samples.

    The fit uses the measured sample times (non-uniform periods are fine) and
    is evaluated at the newest sample, so it is exact for any motion of
    constant acceleration. Its frequency response at a uniform period T
    (computed from the fit's weights, N = 5, the default):

    - velocity: no group delay at low frequency; gain +0.4 %, +1.4 %, +5.4 %
      and phase -0.02, -0.13, -0.96 deg at w T = 0.05, 0.1, 0.2; quantization
      noise gain 1.11 (std = 1.11 q / (T sqrt 12) for a count step q);
    - acceleration: a delay of (N - 1) T / 2 = 2 T (phase -5.7 deg at
      w T = 0.05), gain within 1.5 % up to w T = 0.2; noise gain 0.53 q / T^2.

    With fewer than 3 samples the acceleration is 0 and the velocity a
    backward difference; with 1 sample both are 0. ``window = 2`` gives the
    plain backward difference (velocity delay T/2) and acceleration 0.
    """

    def __init__(self, window: int = 5) -> None:
        if window < 2:
            raise RigConfigError(f"velocity window must be >= 2 samples, got {window!r}")
        self.window = int(window)
        self._t: deque[float] = deque(maxlen=self.window)
        self._x: deque[float] = deque(maxlen=self.window)

    def reset(self) -> None:
        self._t.clear()
        self._x.clear()

    def update(self, t_s: float, x: float) -> tuple[float, float]:
        """Add sample (t_s, x); return (velocity, acceleration) at t_s."""
        self._t.append(float(t_s))
        self._x.append(float(x))
        n = len(self._t)
        if n == 1:
            return 0.0, 0.0
        t = np.asarray(self._t) - self._t[-1]
        xr = np.asarray(self._x) - self._x[-1]
        if n == 2 or self.window == 2:
            dt = -t[-2]
            return (float(-xr[-2] / dt) if dt > 0 else 0.0), 0.0
        # x(t) ~ c0 + c1 t + c2 t^2 around the newest sample (t = 0)
        A = np.column_stack([np.ones(n), t, t * t])
        c, *_ = np.linalg.lstsq(A, xr, rcond=None)
        return float(c[1]), float(2.0 * c[2])


__all__ = ["EncoderGeometry", "RigGeometry", "MOTOR_GEOMETRY", "LOAD_GEOMETRY", "RIG_RESOLUTION_RAD", "Unwrapper",
           "PolyEstimator"]
