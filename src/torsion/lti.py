"""The frequency response of a state-space system, evaluated in one place.

``c (p I - A)^-1 b + d`` at complex points ``p``: ``z = exp(j w dt)`` on the
unit circle for a sampled system (:func:`unit_circle`), ``s = j w`` for a
continuous one. Every model, law design, loop check and fit that predicts a
response calls :func:`state_response` or :func:`response`; the points are
solved in batches (one LAPACK solve per point, no explicit inverse).
"""
from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

BLOCK = 4096   # points solved at once (bounds the (points, n, n) work array)


def unit_circle(w_rad_s: ArrayLike, dt_s: float) -> np.ndarray:
    """z = exp(j w dt) for frequencies in rad/s at the period dt_s in s."""
    return np.exp(1j * np.atleast_1d(np.asarray(w_rad_s, float)) * dt_s)


def state_response(A: ArrayLike, B: ArrayLike, points: ArrayLike) -> np.ndarray:
    """(p I - A)^-1 B at each point: (points, n) for a 1-D B, (points, n, inputs) for a 2-D one."""
    A, B = np.asarray(A, float), np.asarray(B)
    p = np.atleast_1d(np.asarray(points, complex))
    n = A.shape[0]
    Bm = (B[:, None] if B.ndim == 1 else B).astype(complex)
    out = np.zeros((p.size, n, Bm.shape[1]), complex)
    if n:
        eye = np.eye(n)
        for k in range(0, p.size, BLOCK):
            pk = p[k:k + BLOCK]
            out[k:k + BLOCK] = np.linalg.solve(pk[:, None, None] * eye - A, np.broadcast_to(Bm, (pk.size, *Bm.shape)))
    return out[..., 0] if B.ndim == 1 else out


def response(A: ArrayLike, B: ArrayLike, c: ArrayLike, d: ArrayLike, points: ArrayLike) -> np.ndarray:
    """c (p I - A)^-1 B + d at each point, for one output row ``c``: (points,) for a 1-D B,
    (points, inputs) for a 2-D one (``d`` a scalar or one per input)."""
    X = state_response(A, B, points)
    out: np.ndarray = np.einsum("j,pj...->p...", np.asarray(c, float), X) + np.asarray(d, float)
    return out


def modal_response(A: ArrayLike, B: ArrayLike, c: ArrayLike, d: ArrayLike, points: ArrayLike) -> np.ndarray:
    """:func:`response` from the modes, for a small A and many points (a law's filter on a fine grid):
    c V diag(1 / (p - lam)) V^-1 B + d, no solve per point; solved as :func:`response` when the
    eigenvectors are ill-conditioned (cond V >= 1e8)."""
    A, B = np.asarray(A, float), np.asarray(B)
    if A.shape[0]:
        lam, V = np.linalg.eig(A)
        if np.linalg.cond(V) < 1e8:
            p = np.atleast_1d(np.asarray(points, complex))
            left, right = np.asarray(c, float) @ V, np.linalg.solve(V, B.astype(complex))
            out: np.ndarray = (left / (p[:, None] - lam[None, :])) @ right + np.asarray(d, float)
            return out
    return response(A, B, c, d, points)


__all__ = ["BLOCK", "unit_circle", "state_response", "response", "modal_response"]
