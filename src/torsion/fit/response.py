"""The response the analyzer measures: sampled command -> sampled output, through the ZOH.

The command answering sample k is held over [t_k + tau, t_{k+1} + tau): a zero-order
hold behind the parameter set's pure input delay tau (``delay_s``). The sampled model
is :meth:`torsion.model.ChainModel.sampled` (the exact ZOH of ``discretize``, the delay
by the modified z-transform, exact for any tau, where multiplying the ZOH response by
e^{-j w tau} is only a first-order approximation of a fractional delay), evaluated at
z = e^{j w dt}. With ``dt_s=None`` the continuous G(j w) e^{-j w tau}.
"""
from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from torsion.model import ChainModel


def sampled_response(model: ChainModel, w_rad_s: ArrayLike, dt_s: float | None, *,
                     output: str | int = "position[0]") -> np.ndarray:
    """Complex response at the frequencies w (rad/s); see the module docstring."""
    w = np.atleast_1d(np.asarray(w_rad_s, float))
    if dt_s is None:
        return model.frequency_response(w, output) * np.exp(-1j * w * model.delay_s)
    return model.sampled(dt_s).response(w, model.output_index(output))


__all__ = ["sampled_response"]
