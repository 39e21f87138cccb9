"""The response the analyzer measures: sampled command -> sampled output, through the ZOH.

The command answering sample k is held over [t_k + tau, t_{k+1} + tau) (a
zero-order hold behind a pure input delay tau = d dt + f, d whole samples and
0 <= f < dt). Over one period the plant then sees u[k-d-1] for f and u[k-d]
for dt - f, so with the exact ZOH blocks of :meth:`torsion.model.ChainModel.discretize`
(Phi(h) = e^{A h}, Gamma(h) = int_0^h e^{A s} ds B):

    x[k+1] = Phi(dt) x[k] + Phi(dt - f) Gamma(f) u[k-d-1] + Gamma(dt - f) u[k-d]
    G(z)   = c (z I - Phi(dt))^-1 (Gamma(dt - f) + Phi(dt - f) Gamma(f) z^-1) z^-d  (+ feedthrough)

at z = e^{j w dt} (the modified z-transform; f = 0 is the plain ZOH model).
This is exact for any delay, where multiplying the ZOH response by
e^{-j w tau} is only a first-order approximation of a fractional delay.
With ``dt_s=None`` the continuous G(j w) e^{-j w tau}.
"""
from __future__ import annotations

import math

import numpy as np

from torsion.model import ChainModel


def sampled_response(model: ChainModel, w_rad_s, dt_s: float | None, *, output: str | int = "position[0]",
                     delay_s: float = 0.0) -> np.ndarray:
    """Complex response at the frequencies w (rad/s); see the module docstring."""
    w = np.atleast_1d(np.asarray(w_rad_s, float))
    i = model.output_index(output)
    c, dy = model.C[i], float(model.D[i, 0])
    n = model.n_states
    eye = np.eye(n)
    if dt_s is None:
        x = np.linalg.solve(1j * w[:, None, None] * eye - model.A, np.broadcast_to(model.B, (w.size, n, 1)))
        return (x[:, :, 0] @ c + dy) * np.exp(-1j * w * delay_s)
    d = int(math.floor(delay_s / dt_s + 1e-12))
    f = delay_s - d * dt_s
    full = model.discretize(dt_s)
    z = np.exp(1j * w * dt_s)
    if f <= 1e-12 * dt_s:
        b_now, b_prev, feed = full.Bd, np.zeros(n), np.ones_like(z)
    else:
        late, early = model.discretize(dt_s - f), model.discretize(f)
        b_now, b_prev, feed = late.Bd, late.Ad @ early.Bd, 1.0 / z
    rhs = b_now[None, :] + b_prev[None, :] / z[:, None]
    x = np.linalg.solve(z[:, None, None] * eye - full.Ad, rhs[:, :, None])[:, :, 0]
    return (x @ c + dy * feed) * z ** (-d)


__all__ = ["sampled_response"]
