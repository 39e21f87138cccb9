"""Synthetic measured responses for the fit tests: the exact sampled model plus seeded noise."""
from __future__ import annotations

import numpy as np

from torsion.fit import from_points
from torsion.fit.response import sampled_response
from torsion.model import ChainModel
from torsion.params import from_mapping

#: Three two-inertia drives unlike lofaro2008 (oz-in, J_L/J_a = 1.4, 1 % modal damping, nothing to
#: ground): SI and oz-in, load 4x / 0.3x / 0.25x the actuator, w_r/w_ar from 2.2 down to 1.1, modal
#: damping 1.4-4 %, damping to ground on both inertias. Each band starts below the rigid-body
#: corner (B_a + B_L) / J_t, where the damping to ground shows, and ends above w_r.
SETS = {
    "servo-si": ({"units": "SI", "inertias": [2.0e-4, 8.0e-4], "couplers": [{"stiffness": 12.0, "damping": 2.0e-3}],
                  "damping": [1.0e-3, 4.0e-3]}, (2.0, 1000.0), 1e-3),
    "heavy-si": ({"units": "SI", "inertias": [0.5, 0.15], "couplers": [{"stiffness": 3.0e4, "damping": 5.0}],
                  "damping": [3.0, 1.5]}, (1.0, 2000.0), 2e-4),
    "light-ozin": ({"units": "oz-in", "inertias": [8.0e-4, 2.0e-4], "couplers": [{"stiffness": 120.0, "damping": 4.0e-3}],
                    "damping": [3.0e-3, 2.0e-3]}, (0.5, 3000.0), 1e-4),
}


def refined_grid(mdl: ChainModel, band, grid: int = 40, per_feature: int = 10, span: float = 0.07) -> np.ndarray:
    """A swept grid as the analyzer measures it: ``grid`` log-spaced points over the band plus
    ``per_feature`` points within +-span of each antiresonance and resonance (its refinement)."""
    feats = [mdl.w_ar_rad_s, mdl.w_r_rad_s] if mdl.params.m == 2 else list(_chain_features(mdl))
    near = [np.linspace(1 - span, 1 + span, per_feature) * f for f in feats]
    return np.union1d(np.logspace(np.log10(band[0]), np.log10(band[1]), grid), np.concatenate(near))


def _chain_features(mdl: ChainModel):
    lam = np.linalg.eigvals(np.linalg.solve(mdl.J[1:, 1:], mdl.K[1:, 1:])).real
    return np.concatenate([np.sqrt(np.sort(lam)), mdl.modal_frequencies_rad_s()[1:]])


def noisy(G, rng, gain_db=0.1, phase_deg=1.0):
    return (20 * np.log10(np.abs(G)) + rng.normal(0, gain_db, G.size),
            np.degrees(np.angle(G)) + rng.normal(0, phase_deg, G.size))


def synthetic(mapping, band, dt_s, *, w=None, seed=0, input="torque", delay_s=0.0, gain_db=0.1, phase_deg=1.0,
              **grid):
    """(truth, FrequencyData): the exact ZOH response at ``w`` (default: :func:`refined_grid`) with
    seeded Gaussian noise of ``gain_db`` dB and ``phase_deg`` deg."""
    p = from_mapping({**mapping, "delay_s": delay_s})
    w = refined_grid(ChainModel(p), band, **grid) if w is None else np.asarray(w, float)
    G = sampled_response(ChainModel(p, input), w, dt_s)
    g, ph = noisy(G, np.random.default_rng(seed), gain_db, phase_deg)
    return p, from_points(w, g, ph, dt_s=dt_s, input=input, units=p.units, source=f"synthetic seed {seed}")
