"""Output-feedback modal control (Whalley & Ebrahimi 2000) for m >= 2 inertias.

Plant J th'' + C th' + K th = e_1 T. With the damping to ground equalized,
c_k / J_k = 2 D for every inertia (D = nu w_n, the decay rate: every mode's
envelope is exp(-D t)), and the drive torque

    T = k_bar (r - H th) - c_drive th_1'          k_bar = J_1 (monic K = e_1)

the closed loop is (xi(s) I + A_2 + e_1 H) th = e_1 r, xi = s^2 + 2 D s,
A_2 = J^-1 K. Eq. 6.4: lambda_j = eig(-A_2), U its eigenvectors,
V = U^-1, g = V e_1, f_k = prod_j (lambda_k - gamma_j) /
(g_k prod_{i != k} (lambda_k - lambda_i)), H = f V. The closed-loop poles are
then the roots of s^2 + 2 D s - gamma_j (gamma_j < 0: -gamma_j is the square
of the j-th natural frequency).

Only the drive torque is a controller output, so the damping on inertias
2..m must be physical (brakes, tachos: the parameter set's ``damping``);
the design returns what it needs (``damping``), what the drive adds on
inertia 1 (``drive_damping``) and any shortfall (``damping_deficit``), and
``closed_loop_eigenvalues`` from the closed-loop matrix of the plant as it
is (its own damping, coupler damping included), not from the gains.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from torsion.errors import LawError
from torsion.laws.base import LawLTI, LinearLaw, check_gain, static_lti
from torsion.model import ChainModel, chain_matrices
from torsion.params import DriveParams


@dataclasses.dataclass(frozen=True)
class ModalDesign:
    H: np.ndarray                  # 1 x m measurement vector (per rad)
    input_gain: float              # k_bar, torque units per rad
    damping: np.ndarray            # required total damping to ground per inertia, torque s/rad
    drive_damping: float           # added by the drive torque on inertia 1 (c_1 - own damping), torque s/rad
    damping_deficit: np.ndarray    # required - available on inertias 2..m (0 when the plant has it)
    decay_1_s: float
    gamma: np.ndarray
    target_eigenvalues: np.ndarray       # roots of s^2 + 2 D s - gamma_j
    closed_loop_eigenvalues: np.ndarray  # eig of the actual closed-loop matrix

    def law(self) -> ModalLaw:
        return ModalLaw(self.H, self.input_gain, self.drive_damping)


def modal_gains(J: np.ndarray, K: np.ndarray, gamma: Sequence[float]) -> np.ndarray:
    """Whalley & Ebrahimi Eq. 6.4: H for the monic input vector e_1."""
    m = J.shape[0]
    gam = np.asarray(gamma, float)
    if gam.shape != (m,):
        raise LawError(f"gamma must list {m} values (one per inertia), got {len(gam)}")
    if not np.all(np.isfinite(gam)) or np.any(gam >= 0):
        raise LawError(f"every gamma must be negative (gamma = -w_n^2), got {gam.tolist()}")
    if len(set(np.round(gam, 12))) != m:
        raise LawError(f"gamma values must be distinct, got {gam.tolist()}")
    lam, U = np.linalg.eig(-np.linalg.solve(J, K))
    if np.max(np.abs(lam.imag)) > 1e-9 * max(1.0, np.max(np.abs(lam))):
        raise LawError("-J^-1 K has complex eigenvalues; the design needs a symmetric-definite chain")
    lam, U = lam.real, U.real
    if len(set(np.round(lam / max(1.0, np.max(np.abs(lam))), 10))) != m:
        raise LawError("-J^-1 K has repeated eigenvalues; Eq. 6.4 needs distinct ones")
    V = np.linalg.inv(U)
    g = V[:, 0]
    if np.any(np.abs(g) < 1e-12 * np.max(np.abs(g))):
        raise LawError("a mode is not excited from inertia 1 (g_k = 0): it cannot be placed")
    f = np.empty(m)
    for k in range(m):
        others = np.delete(lam, k)
        f[k] = np.prod(lam[k] - gam) / (g[k] * np.prod(lam[k] - others))
    return f @ V


def closed_loop_matrix(params: DriveParams, H: np.ndarray, input_gain: float, drive_damping: float) -> np.ndarray:
    """Continuous closed-loop state matrix of the torque-driven chain under the modal law."""
    mdl = ChainModel(params, "torque")
    m = params.m
    Kfb = np.zeros(mdl.n_states)
    Kfb[:m] = input_gain * np.asarray(H, float)
    Kfb[m] = drive_damping
    return mdl.A - np.outer(mdl.B[:, 0], Kfb)


def design_modal(params: DriveParams, gamma: Sequence[float], decay_1_s: float) -> ModalDesign:
    """Gains placing the natural frequencies sqrt(-gamma_j) with decay rate decay_1_s (1/s)."""
    D = check_gain(decay_1_s, "decay_1_s", positive=True)
    J, C, K = chain_matrices(params)
    H = modal_gains(J, K, gamma)
    kbar = float(J[0, 0])
    need = 2.0 * D * np.diag(J)
    own = np.asarray(params.damping, float)
    drive = float(need[0] - own[0])
    deficit = need[1:] - own[1:]
    gam = np.asarray(gamma, float)
    target = np.concatenate([np.roots([1.0, 2 * D, -g]) for g in gam])
    ev = np.linalg.eigvals(closed_loop_matrix(params, H, kbar, drive))
    return ModalDesign(H, kbar, need, drive, deficit, D, gam, target, ev)


class ModalLaw(LinearLaw):
    """T = input_gain (r - H th) - drive_damping th_1' (static)."""

    name = "modal"
    mode = "torque"

    def __init__(self, H: Sequence[float] | np.ndarray, input_gain: float, drive_damping: float = 0.0) -> None:
        super().__init__()
        self.H = np.asarray([check_gain(h, f"H[{i}]") for i, h in enumerate(H)], float)
        if self.H.size < 2:
            raise LawError(f"H must have one entry per inertia (m >= 2), got {self.H.size}")
        self.input_gain = check_gain(input_gain, "input_gain")
        self.drive_damping = check_gain(drive_damping, "drive_damping")
        m = self.H.size
        self.needs = ("reference.position",) + tuple(f"position[{i}]" for i in range(m)) + ("velocity[0]",)

    def _design(self, dt_s: float) -> LawLTI:
        g = {"reference.position": self.input_gain}
        g.update({f"position[{i}]": -self.input_gain * h for i, h in enumerate(self.H)})
        g["velocity[0]"] = -self.drive_damping
        return static_lti(g, dt_s)
