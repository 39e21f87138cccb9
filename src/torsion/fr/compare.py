"""Analytic frequency response to compare a measured sweep against (python-control).

A sampled loop sees the plant through a zero-order hold: the command answering
sample k is held over [t_k, t_k + dt), so the response measured from sampled
command to sampled output is the ZOH discretization G_d(e^{j w dt}), not the
continuous G(j w); ``delay_samples`` adds a pure loop delay e^{-j w d dt}
(a command that answers sample k - d). ``dt_s=None`` gives the continuous G(j w).
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from numpy.typing import ArrayLike

if TYPE_CHECKING:
    pass  # imported where used: python-control's import is ~2 s of CPU, the nodes' start-up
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
    import control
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


#: frequencies (rad/s) -> complex response
Response = Callable[[Any], Any]


@dataclass(frozen=True)
class Prediction:
    """What a sweep's points are compared with (``torsion bode --model/--law`` and the live view)."""
    response: Response | None    # the predicted response of the swept transfer; None: none (note says why)
    plant: Response              # the ZOH plant's, for reference
    name: str                    # "lofaro2008 + re law (re.yaml)"
    how: str | None              # "ZOH plant", "sampled closed loop", ...; None with no response
    input: str                   # the plant input the model takes
    closed_loop: bool            # the response is a predicted closed loop
    note: str | None             # why there is no prediction
    model: ChainModel
    base: Response | None = None         # the loop without the remedy (a filter law's P/PD alone)
    without_remedy: str | None = None    # what ``base`` is; "the open-loop plant" for other laws


#: laws whose remedy is a filter on a P/PD loop: law -> the filter (the base loop is the P/PD alone)
REMEDY_BASE = {"notch": "notch", "lowpass": "low-pass filter"}


def prediction(model_name: str, *, injection: str, dt_s: float, input: str = "torque",
               output: str = "position[0]", law: str | None = None, delay_samples: int = 0,
               delay_s: float = 0.0) -> Prediction:
    """The response a sweep at ``injection`` measures, predicted: the ZOH plant (``plant_input``), or
    the sampled closed loop of ``law`` (a controller YAML; SMC: linearized in its boundary layer)
    around the ``model_name`` plant (``reference`` / ``controller_output``); the law's mode is then the
    plant input. ``delay_samples`` (of dt_s) and ``delay_s``: a pure delay on every response."""
    from torsion.params import load
    params = load(model_name)
    pred: Any = None
    law_name, note = None, None
    base: Response | None = None
    without: str | None = None
    how: str | None = "ZOH plant"
    if law:
        from torsion.laws import LinearLaw, build_law, read_node_yaml
        cfg = read_node_yaml(law)
        cfg["params"] = model_name
        built = build_law(cfg)
        input, law_name = built.mode, built.name
        if isinstance(built, LinearLaw):
            pred, how = built, "sampled closed loop"
        elif hasattr(built, "linearized"):
            pred, how = built.linearized(), "sampled closed loop, the law linearized in its boundary layer"
        else:
            note = f"law {law_name} ({Path(law).name}) is nonlinear with no linearization: no prediction"
    model = ChainModel(params, input)
    delay: Response = lambda ww: np.exp(-1j * np.asarray(ww, float) * (dt_s * delay_samples + delay_s))  # noqa: E731

    def plant_fn(ww: Any) -> Any:
        return model_response(model, ww, output=output, dt_s=dt_s) * delay(ww)
    closed = injection != "plant_input"
    resp_fn: Response | None
    if closed and pred is not None:
        from torsion.laws.closed_loop import sampled_loop
        loop_fn = predicted_response(sampled_loop(model, pred, dt_s, injection=injection), injection, output)
        resp_fn = lambda ww: loop_fn(ww) * delay(ww)  # noqa: E731
        if law_name in REMEDY_BASE:
            # without the remedy: the law's base loop (P/PD with the law's own gains, no filter)
            kp, kd = float(pred.kp), float(pred.kd)
            base_law = cast(LinearLaw, build_law({"law": "p", "kp": kp, "kd": kd, "mode": input, "params": model_name}))
            bl = predicted_response(sampled_loop(model, base_law, dt_s, injection=injection), injection, output)
            base = lambda ww: bl(ww) * delay(ww)  # noqa: E731
            without = (f"{'PD' if kd else 'P'} alone (kp {kp:.4g}{f', kd {kd:.4g}' if kd else ''}: the {law_name} "
                       f"law without its {REMEDY_BASE[law_name]})")
    elif not closed:
        resp_fn = plant_fn
    else:
        resp_fn, how = None, None
        note = note or ("a closed-loop run without --law: no predicted closed loop to compare with; "
                        "the open-loop plant is drawn in its own panel, for reference")
    name = params.name + (f" + {law_name} law ({Path(law).name})" if law and law_name else "")
    if closed and law_name and without is None:
        without = "the open-loop plant"
    return Prediction(resp_fn, plant_fn, name, how if resp_fn is not None else None, input,
                      closed and resp_fn is not None, note, model, base, without)


def dense(resp_fn: Response, w_lo_rad_s: float, w_hi_rad_s: float, w_rad_s: ArrayLike = (),
          n: int = 600, phase_at_deg: tuple[float, float] | None = None) -> dict[str, np.ndarray]:
    """``resp_fn`` on a log grid of ``n`` points over [lo, hi] (and at ``w_rad_s``): w, gain dB, phase
    deg unwrapped along w; ``phase_at_deg`` = (w, phase): the branch of that phase at that w (the
    measured branch at a measured point)."""
    wd = np.union1d(np.logspace(math.log10(w_lo_rad_s), math.log10(w_hi_rad_s), n), np.asarray(w_rad_s, float))
    mr = np.asarray(resp_fn(wd))
    ph = np.degrees(np.unwrap(np.angle(mr)))
    if phase_at_deg is not None:
        i0 = int(np.argmin(np.abs(wd - phase_at_deg[0])))
        ph += 360.0 * round((phase_at_deg[1] - ph[i0]) / 360.0)
    return {"w_rad_s": wd, "gain_db": 20 * np.log10(np.abs(mr)), "phase_deg": ph}


__all__ = ["predicted_response", "model_response", "compare", "model_phase_unwrapped", "Prediction", "REMEDY_BASE",
           "prediction", "dense", "Response"]
