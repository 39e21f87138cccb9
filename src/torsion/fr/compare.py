"""Analytic frequency response to compare a measured sweep against (python-control).

A sampled loop sees the plant through a zero-order hold: the command answering
sample k is held over [t_k, t_k + dt), so the response measured from sampled
command to sampled output is the ZOH discretization G_d(e^{j w dt}), not the
continuous G(j w); ``delay_samples`` adds a pure loop delay e^{-j w d dt}
(a command that answers sample k - d). ``dt_s=None`` gives the continuous G(j w).
"""
from __future__ import annotations

from typing import Any

import control
import numpy as np
from numpy.typing import ArrayLike

from torsion.fr.lockin import wrap_deg
from torsion.model import ChainModel


def predicted_response(loop: Any, injection: str = "reference", output: str = "position[0]") -> Any:
    """The predicted response of a sampled closed loop (torsion.laws.closed_loop.SampledLoop) as the
    nodes run it and the analyzer measures it: ``reference`` drives r with its exact derivatives
    r' = j w r and r'' = -w^2 r (the analyzer's Reference carries them at every sample), ratio
    output / r; ``controller_output``: the loop gain L. One prediction for ``torsion bode --law``,
    ``torsion closed-loop``, ``torsion design`` and ``torsion sweep``."""
    if injection == "controller_output":
        return loop.loop_response
    return lambda w: loop.response(w, output, derivatives=True)


def model_response(model: ChainModel, w_rad_s: ArrayLike, *, output: str = "position[0]", dt_s: float | None = None,
                   delay_samples: int = 0) -> np.ndarray:
    """Complex response of input -> output at w (rad/s); ZOH-discrete when dt_s is given."""
    w = np.atleast_1d(np.asarray(w_rad_s, float))
    sys = model.ss(output)
    if dt_s is None:
        return np.asarray(sys(1j * w)).reshape(-1)
    sysd = control.c2d(sys, dt_s, method="zoh")
    resp = np.asarray(sysd(np.exp(1j * w * dt_s))).reshape(-1)
    if delay_samples:
        resp = resp * np.exp(-1j * w * dt_s * delay_samples)
    return resp


def compare(w_rad_s: ArrayLike, gain_db: ArrayLike, phase_deg: ArrayLike,
            model_resp: np.ndarray) -> dict[str, np.ndarray]:
    """Gain and phase differences (measured minus model), the phase difference wrapped."""
    mg = 20 * np.log10(np.abs(model_resp))
    mp = np.degrees(np.angle(model_resp))
    return {"model_gain_db": mg, "model_phase_deg": mp,
            "gain_error_db": np.asarray(gain_db, float) - mg,
            "phase_error_deg": wrap_deg(np.asarray(phase_deg, float) - mp)}


def model_phase_unwrapped(model_resp: np.ndarray, near_deg: float | None = None) -> np.ndarray:
    """Model phase unwrapped along frequency, first value on the branch nearest ``near_deg``."""
    p = np.degrees(np.unwrap(np.angle(model_resp)))
    if near_deg is not None and p.size:
        p = p + 360.0 * round((near_deg - p[0]) / 360.0)
    out: np.ndarray = p
    return out


__all__ = ["model_response", "compare", "model_phase_unwrapped"]
