"""One linear law on many plants: the sampled-loop figures a campaign computes for each member
(torsion.figures: poles, margins, TR figures, step command), made cheap to ask again and again
for new gains.

What does not depend on the law is computed once per plant: the model and its sampled form, the
open-loop figures (w_ar, w_r, band), and the plant's responses on the margin grid (the one of
:meth:`torsion.laws.closed_loop.SampledLoop.margins`). Per law, the loop broken at the plant input
is then L = -sum_j K_j(z) P_j(z) (K_j the law's response from its input j, P_j the sampled plant's
from the command to the signal j reads: the same rational function SampledLoop.loop_response
evaluates from its state-space form), its margins read by the same
:func:`~torsion.laws.closed_loop.crossings`; the poles and the TR figures come from the sampled
loop itself (:func:`~torsion.laws.closed_loop.sampled_loop`, :func:`torsion.figures.tr_figures`).
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from torsion import figures as F
from torsion import lti
from torsion.laws.base import LawLTI, LinearLaw
from torsion.laws.closed_loop import SampledLoop, _measurement_rows, crossings, margin_grid, margins_of, sampled_loop
from torsion.model import ChainModel
from torsion.params import DriveParams


@dataclasses.dataclass(frozen=True)
class Figures:
    """The figures of one law on one plant (units as torsion.campaign.columns)."""

    max_abs_pole_z: float
    gain_margin_db: float
    phase_margin_deg: float
    tr_mag_change_db: float
    tr_phase_change_deg: float
    max_abs_command: float        # of a reference step (command unit); nan when not asked
    bandwidth_rad_s: float        # -3 dB bandwidth of r -> th_a (torsion.figures.bandwidth_rad_s)

    @property
    def stable(self) -> bool:
        return self.max_abs_pole_z < 1.0 - 1e-9


def _law_response(k: LawLTI, z: np.ndarray) -> np.ndarray:
    """K(z) of every input of the law: (len(z), inputs) complex, from its modes (the law's A is a
    small filter)."""
    return lti.modal_response(k.A, k.B, k.C[0], k.D[0], z)


def step_command_peak(loop: SampledLoop, amplitude: float, max_duration_s: float, head: int = 20000) -> float:
    """max |command| of :func:`torsion.figures.step_samples` (the same samples) from the loop's modes:
    x_k = V diag((1 - lam^k) / (1 - lam)) V^-1 b, so u_k = d a + sum_i g_i (1 - lam_i^k) / (1 - lam_i)
    for all k at once (a stable loop: no lam = 1). A loop whose modes are ill-conditioned (cond V >
    1e8, a defective A) is stepped sample by sample instead."""
    lam, V = np.linalg.eig(loop.A)
    cu, du = loop.command_row
    if np.linalg.cond(V) > 1e8 or np.any(np.abs(1.0 - lam) < 1e-12):
        s = F.step_samples(loop, amplitude, "position[0]", max_duration_s, head)
        return float(np.max(np.abs(s["u"])))
    n = F.step_count(loop, max_duration_s)
    k1 = min(n, head)
    kk = np.arange(k1, dtype=float)
    if n > k1:
        stride = int(math.ceil((n - k1) / head))
        kk = np.concatenate([kk, k1 + stride * np.arange((n - k1) // stride + 1, dtype=float)])
    g = (cu @ V) * np.linalg.solve(V, loop.B[:, 0] * amplitude) / (1.0 - lam)
    u = du * amplitude + ((1.0 - np.power(lam.astype(complex)[None, :], kk[:, None])) @ g).real
    return float(np.max(np.abs(u)))


class PlantLoops:
    """One plant's fixed parts for a law's command ``mode`` at period ``dt_s``."""

    def __init__(self, params: DriveParams, mode: str, dt_s: float, w_margin: np.ndarray) -> None:
        self.params = params
        self.model = ChainModel(params, mode)
        self.sampled = self.model.sampled(dt_s)
        self.dt_s = dt_s
        self.open_loop = F.open_loop_figures(params, "analytic")
        d = self.sampled
        # the sampled plant's state response to the command on the grid and at z = -1
        self._x = lti.state_response(d.A, d.B, lti.unit_circle(w_margin, dt_s))
        self._x_nyq = lti.state_response(d.A, d.B, -1.0)[0]
        self._reads: dict[tuple[str, ...], tuple[np.ndarray, np.ndarray]] = {}

    def reads(self, inputs: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
        """P_j on the margin grid (grid, inputs) and at z = -1: the plant's response from the
        command to each signal the law reads (0 for its reference inputs)."""
        if inputs not in self._reads:
            Ey, _ = _measurement_rows(self.model, inputs, self.sampled.C)
            self._reads[inputs] = (self._x @ Ey.T, Ey @ self._x_nyq)
        return self._reads[inputs]

    def loop_response(self, k: LawLTI, K: np.ndarray, K_nyq: np.ndarray) -> tuple[np.ndarray, complex]:
        """L on the margin grid and at z = -1, from the law's input responses K (grid, inputs)."""
        P, P_nyq = self.reads(k.inputs)
        L = -np.einsum("ij,ij->i", K, P)
        L_nyq = -complex(np.sum(K_nyq * P_nyq))
        return L, L_nyq


class LoopSet:
    """A set of plants and the figures of one linear law on each (see the module docstring).

    ``points``: the TR figures' band points (a campaign spec's ``figures.points``);
    ``step_amplitude_rad`` / ``step_max_duration_s``: the reference step whose largest command
    :meth:`figures` reports when ``command`` is asked (the campaign's ``figures.step``).
    """

    def __init__(self, plants: Sequence[DriveParams], mode: str, dt_s: float, *, points: int = 25,
                 step_amplitude_rad: float = 0.1, step_max_duration_s: float = 30.0) -> None:
        self.mode, self.dt_s, self.points = mode, float(dt_s), int(points)
        self.step_amplitude_rad, self.step_max_duration_s = step_amplitude_rad, step_max_duration_s
        self.w_margin = margin_grid(self.dt_s)
        self.plants = [PlantLoops(p, mode, self.dt_s, self.w_margin) for p in plants]

    def __len__(self) -> int:
        return len(self.plants)

    def figures(self, law: LinearLaw, which: Sequence[int] | None = None, *, command: bool = False) -> list[Figures]:
        """The law's figures on plants ``which`` (default all), in that order."""
        k = law.lti(self.dt_s)
        z = np.exp(1j * self.w_margin * self.dt_s)
        K = _law_response(k, z)
        K_nyq = _law_response(k, np.array([-1.0 + 0j]))[0]
        out = []
        for i in (range(len(self.plants)) if which is None else which):
            pl = self.plants[i]
            loop = sampled_loop(pl.model, law, self.dt_s)
            r = float(np.max(np.abs(loop.poles_z)))
            if not r < 1.0 - 1e-9:
                out.append(Figures(r, -math.inf, -math.inf, math.inf, math.inf, math.inf, 0.0))
                continue
            L, L_nyq = pl.loop_response(k, K, K_nyq)
            m = margins_of(crossings(self.w_margin, L, self.dt_s, L_nyq))
            tr = F.tr_figures(loop.response, pl.open_loop, self.points)
            u = math.nan
            if command:
                u = step_command_peak(loop, self.step_amplitude_rad, self.step_max_duration_s)
            out.append(Figures(r, m["gain_margin_db"], m["phase_margin_deg"], tr["tr_mag_change_db"],
                               tr["tr_phase_change_deg"], u, F.bandwidth_rad_s(loop)))
        return out


def as_dict(f: Figures) -> dict[str, Any]:
    return {**dataclasses.asdict(f), "stable": f.stable}
