"""Discrete state observer of the drive: steady-state Kalman filter in current-estimator form.

For the ZOH model x+ = Ad x + Bd u (exact at the loop period T) with measured
encoder angles y = C x (C picks positions of the inertias):

    x^_k   = x-_k + M (y_k - C x-_k)          correct with the sample just read
    x-_k+1 = Ad x^_k + Bd u_k                 predict with the command applied over [t_k, t_k+1)

so the estimate used at sample k already contains y_k (no extra delay in the
loop). M = P C' (C P C' + R)^-1 with P the a-priori covariance of the
stationary filter, the discrete Riccati solution returned by python-control's
``dlqe``. Noise model (what the gain trades off, all per sample):

* input noise ``input_noise`` (command units, rms): what is applied differs from
  what was commanded (duty resolution, drive ripple);
* torque noise ``torque_noise`` (torque units, rms) on every inertia: unmodelled
  friction and load torque;
* measurement noise ``resolution / sqrt(12)`` per encoder (quantization).

Its error e = x - x- obeys e+ = Ad (I - M C) e: independent of the command, so
a linear law on the estimate has the same reference-to-output response as on
the true state (separation); only transients and disturbances differ.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    pass  # imported where used: python-control's import is ~2 s of CPU, the nodes' start-up
from torsion.errors import LawError
from torsion.model import ChainModel
from torsion.rig.encoder import RIG_RESOLUTION_RAD


@dataclasses.dataclass(frozen=True)
class CurrentEstimator:
    """x^ = x- + M (y - C x-),  x-+ = Ad x^ + Bd u (see the module docstring)."""

    Ad: np.ndarray
    Bd: np.ndarray
    C: np.ndarray
    M: np.ndarray
    dt_s: float

    @property
    def error_poles_z(self) -> np.ndarray:
        """Eigenvalues of the estimation error dynamics Ad (I - M C)."""
        n = self.Ad.shape[0]
        return np.linalg.eigvals(self.Ad @ (np.eye(n) - self.M @ self.C))


def position_rows(model: ChainModel, measured: Sequence[int]) -> np.ndarray:
    """C picking the angles of the listed inertias from the model state."""
    C = np.zeros((len(measured), model.n_states))
    for r, i in enumerate(measured):
        C[r, model.output_index(f"position[{int(i)}]")] = 1.0
    return C


def kalman_estimator(model: ChainModel, dt_s: float, *, measured: Sequence[int] = (0, 1),
                     resolution_rad: Sequence[float] = RIG_RESOLUTION_RAD, input_noise: float = 0.01,
                     torque_noise: float = 0.01) -> CurrentEstimator:
    """Stationary Kalman current estimator for ``model`` at period dt_s (python-control ``dlqe``)."""
    import control
    if len(resolution_rad) != len(measured):
        raise LawError(f"observer: {len(measured)} encoders but {len(resolution_rad)} resolutions")
    for name, v in (("input_noise", input_noise), ("torque_noise", torque_noise)):
        if not (math.isfinite(v) and v >= 0):
            raise LawError(f"observer: '{name}' must be >= 0 and finite, got {v!r}")
    if not all(math.isfinite(r) and r > 0 for r in resolution_rad):
        raise LawError(f"observer: encoder resolutions must be > 0, got {list(resolution_rad)}")
    if input_noise == 0 and torque_noise == 0:
        raise LawError("observer: input_noise and torque_noise are both 0: nothing to estimate against")
    m = model.params.m
    # process noise inputs: the command, and a torque on each inertia (held over the sample)
    Bw = np.zeros((model.n_states, 1 + m))
    Bw[:, 0] = model.B[:, 0]
    Bw[m:2 * m, 1:] = np.linalg.inv(model.J)
    sysd = control.c2d(control.ss(model.A, Bw, np.eye(model.n_states), 0), dt_s, method="zoh")
    Ad, G = np.asarray(sysd.A), np.asarray(sysd.B)
    C = position_rows(model, measured)
    Qn = np.diag([input_noise ** 2] + [torque_noise ** 2] * m)
    Rn = np.diag([r * r / 12.0 for r in resolution_rad])
    keep = np.diag(Qn) > 0
    _, P, _ = control.dlqe(Ad, G[:, keep], C, Qn[np.ix_(keep, keep)], Rn)
    P = np.asarray(P)
    M = P @ C.T @ np.linalg.inv(C @ P @ C.T + Rn)
    est = CurrentEstimator(Ad, G[:, 0].copy(), C, M, float(dt_s))
    if np.max(np.abs(est.error_poles_z)) >= 1.0:
        raise LawError("observer: the estimator is not stable (is every mode seen by the encoders?)")
    return est


__all__ = ["CurrentEstimator", "kalman_estimator", "position_rows"]
