"""Mode estimation from a sampled signal (test helper): least-squares linear
prediction (Prony) of order n on the first difference (removes a constant offset)."""
from __future__ import annotations

import numpy as np


def dominant_modes(signal: np.ndarray, dt_s: float, order: int = 2) -> np.ndarray:
    """Continuous-time poles s = ln(z)/dt of the order-n linear predictor fitted to diff(signal)."""
    d = np.diff(np.asarray(signal, float))
    rows = np.array([d[i:i + order][::-1] for i in range(len(d) - order)])
    a, *_ = np.linalg.lstsq(rows, d[order:], rcond=None)
    z = np.roots(np.concatenate([[1.0], -a]))
    return np.log(z.astype(complex)) / dt_s
