"""Figures of one loop around the torsional resonance (TR): the one computation that a row of
``torsion report thesis`` and a member of ``torsion campaign`` share.

A loop is a plant (a :class:`~torsion.params.DriveParams`, m = 2) and a law (torsion.laws) at a
period dt_s. Its figures, under the names ``torsion report thesis --json`` uses:

* open loop of the plant (:func:`open_loop_figures`): ``w_ar_rad_s``, ``w_r_rad_s`` (located
  extrema of th_a/T), ``open_loop_peak_to_dip_db`` (gain at w_r minus gain at w_ar) and
  ``open_loop_db_separation_db``; ``method="swept"`` measures them with refined stepped-sine
  sweeps through the weak PD loop (dt 1e-5 s, as the report), ``"analytic"`` takes them from the
  continuous model (extrema by bounded scalar search, :meth:`ChainModel.peak_dip`).
* closed loop r -> th_a (:func:`tr_figures` on :func:`swept_response` or :func:`analytic_response`):
  ``tr_mag_change_db``, ``tr_phase_change_deg``, ``closed_loop_db_separation_db``,
  ``closed_loop_slope_order`` (torsion.laws.closed_loop.resonance_metrics, band [w_ar/2, 2 w_r]
  of the model's undamped w_ar, w_r), evaluated at ``points`` log-spaced band frequencies plus 40
  within +-7 % of each of w_ar and w_r; ``measured_points`` counts the stepped-sine points.
* stability of the sampled loop (:func:`stability_figures`, linear laws): ``stability``
  (stable | marginal | unstable), ``max_abs_pole_z``, ``rightmost_pole_re_1_s`` and the margins of
  the loop broken at the plant input (``gain_margin_db``, ``gain_margin_w_rad_s``,
  ``phase_margin_deg``, ``phase_margin_w_rad_s``).
* step response (:func:`step_figures`): a reference step of ``amplitude`` rad;
  ``settling_time_s`` (2 % band, python-control's step_info) of th_a, or of th_a' for a rate
  loop (a sampled pole at z = 1), ``overshoot_pct``, ``max_abs_command`` (in the law's
  command unit) and ``step_duration_s``.

The law is built on the *nominal* plant (its defaults written as 0: notch centre, SMC bounds,
modal design) by the caller; the plant passed here is the one the loop runs on.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable

import numpy as np

from torsion.model import ChainModel
from torsion.params import DriveParams

#: Open-loop sweeps: the weak PD loop's sample period, s (the hold's droop at 10 w_r stays
#: < 0.01 dB for every Table 3 ratio).
OL_DT_S = 1e-5


@dataclasses.dataclass(frozen=True)
class SweepSettings:
    """Stepped-sine settings of a closed-loop sweep (torsion.fr.SweepPlan fields, same units:
    amplitude in rad of reference, times in s); ``None`` = the law kind's default
    (:func:`sweep_defaults`)."""

    amplitude: float | None = None
    settle_s: float | None = None
    settle_periods: float | None = None
    measure_periods: int | None = None
    max_settle_s: float | None = None
    output_limit: float | None = None


#: Defaults per law kind. Linear laws: the closed-form sampled simulation (torsion.fr.blocksim),
#: so long settling costs nothing; nonlinear laws: sample by sample (torsion.fr.simulate), with
#: the reference and its derivatives, guarded by an output limit (rad).
SWEEP_DEFAULTS = {
    "linear": {"amplitude": 0.01, "settle_s": 0.2, "settle_periods": 4.0, "measure_periods": 2,
               "max_settle_s": 1e9, "output_limit": 0.0},
    "nonlinear": {"amplitude": 0.01, "settle_s": 0.02, "settle_periods": 2.0, "measure_periods": 3,
                  "max_settle_s": 5.0, "output_limit": 100.0},
}


def is_linear(law) -> bool:
    from torsion.laws.base import LinearLaw
    return isinstance(law, LinearLaw)


def sweep_defaults(law, settings: SweepSettings | None = None) -> dict[str, Any]:
    """The plan fields for ``law``: its kind's defaults overridden by ``settings``."""
    out = dict(SWEEP_DEFAULTS["linear" if is_linear(law) else "nonlinear"])
    for k, v in dataclasses.asdict(settings or SweepSettings()).items():
        if v is not None:
            out[k] = v
    return out


# --- responses ------------------------------------------------------------------------------
def _measured(result) -> np.ndarray:
    return np.array([p.estimate.response for p in sorted(result.points, key=lambda r: r.w_rad_s)])


class Measured:
    """response(w) -> complex, by sweeping the given loop at exactly those frequencies."""

    def __init__(self, sweep_fn: Callable) -> None:
        self.sweep_fn, self.sweeps, self.points = sweep_fn, 0, 0

    def __call__(self, w) -> np.ndarray:
        w = np.atleast_1d(np.asarray(w, float))
        order = np.argsort(w)
        res = self.sweep_fn(w[order])
        if res.status != "complete":
            raise SweepAborted(f"sweep aborted: {res.reason}")
        g = np.empty(w.size, complex)
        g[order] = _measured(res)
        self.sweeps += 1
        self.points += w.size
        return g


class SweepAborted(RuntimeError):
    """A stepped-sine sweep stopped by a guard (divergence, output or command limit)."""


def _plan(dt_s: float, freqs, amplitude: float, **kw):
    from torsion.fr import SweepPlan
    return SweepPlan(dt_s=dt_s, frequencies_rad_s=tuple(float(w) for w in freqs), amplitude=amplitude,
                     refine=False, **kw)


def swept_sweeper(params: DriveParams, law, dt_s: float, settings: SweepSettings | None = None) -> Callable:
    """fn(w) -> SweepResult: the closed loop r -> th_a of ``law`` on ``params`` swept at w.

    Linear laws: the exact closed-form sampled simulation (torsion.fr.blocksim), injection at
    reference.position; others: sample by sample (torsion.fr.simulate) with the reference and its
    derivatives."""
    s = sweep_defaults(law, settings)
    model = ChainModel(params, law.mode)
    if is_linear(law):
        from torsion.fr.blocksim import reference_loop, sweep_linear

        def fn(w):
            return sweep_linear(reference_loop(model, law, dt_s),
                                _plan(dt_s, w, s["amplitude"], measure_periods=s["measure_periods"],
                                      settle_s=s["settle_s"], settle_periods=s["settle_periods"],
                                      max_settle_s=s["max_settle_s"], output_limit=s["output_limit"]))
        return fn
    from torsion.fr.simulate import simulate_sweep

    def fn_nl(w):
        res, _ = simulate_sweep(model, _plan(dt_s, w, s["amplitude"], injection="reference",
                                             settle_periods=s["settle_periods"], settle_s=s["settle_s"],
                                             measure_periods=s["measure_periods"], max_settle_s=s["max_settle_s"],
                                             output_limit=s["output_limit"]), controller=law)
        return res
    return fn_nl


def swept_response(params: DriveParams, law, dt_s: float, settings: SweepSettings | None = None) -> Measured:
    return Measured(swept_sweeper(params, law, dt_s, settings))


def analytic_response(params: DriveParams, law, dt_s: float) -> Callable:
    """Exact sampled closed-loop response r -> th_a (linear laws): torsion.laws.closed_loop."""
    from torsion.laws.closed_loop import sampled_loop
    return sampled_loop(ChainModel(params, law.mode), law, dt_s).response


# --- open loop ------------------------------------------------------------------------------
def open_loop_sweeper(params: DriveParams):
    """(torque model, weak loop, fn(w) -> SweepResult) of the plant's open loop th_a/T."""
    from torsion.fr import gains_for
    from torsion.fr.blocksim import open_loop_with_weak_loop, sweep_linear
    model = ChainModel(params, "torque")
    loop = gains_for(params, 0.05 * model.w_ar_rad_s)

    def fn(w):
        ll = open_loop_with_weak_loop(model, OL_DT_S, loop)
        return sweep_linear(ll, _plan(OL_DT_S, w, 0.05, settle_s=max(3.0, 100.0 / (0.05 * model.w_ar_rad_s)),
                                      max_settle_s=1e9))
    return model, loop, fn


def locate_open_loop(params: DriveParams, ppd: float = 0.0) -> dict:
    """Refined open-loop sweep around TR: located w_ar, w_r and peak-to-dip. The grid puts about
    8 points between w_ar and w_r (however close they are) so that each extremum is bracketed."""
    from torsion.fr import SweepPlan
    from torsion.fr.blocksim import open_loop_with_weak_loop, sweep_linear
    model, loop, _ = open_loop_sweeper(params)
    war, wr = model.w_ar_rad_s, model.w_r_rad_s
    ppd = ppd or max(40.0, 8.0 / math.log10(wr / war))
    plan = SweepPlan(dt_s=OL_DT_S, w_min_rad_s=0.85 * war, w_max_rad_s=1.15 * wr, points_per_decade=ppd,
                     amplitude=0.05, settle_s=max(3.0, 100.0 / (0.05 * war)), max_settle_s=1e9)
    res = sweep_linear(open_loop_with_weak_loop(model, OL_DT_S, loop), plan)
    return {"w_ar_rad_s": res.w_ar_rad_s, "w_r_rad_s": res.w_r_rad_s, "peak_to_dip_db": res.peak_to_dip_db,
            "points": len(res.points), "result": res}


def open_loop_figures(params: DriveParams, method: str = "swept") -> dict[str, float]:
    """The plant's own TR figures (see the module docstring); keys ``w_ar_rad_s``, ``w_r_rad_s``,
    ``open_loop_peak_to_dip_db``, ``open_loop_db_separation_db``, and the undamped
    ``model_w_ar_rad_s``, ``model_w_r_rad_s`` that define the band."""
    model = ChainModel(params, "torque")
    if method == "swept":
        loc = locate_open_loop(params)
        _, _, fn = open_loop_sweeper(params)
        olm = tr_metrics(Measured(fn), model.w_ar_rad_s, model.w_r_rad_s, 3)
        w_ar, w_r, p2d = loc["w_ar_rad_s"], loc["w_r_rad_s"], loc["peak_to_dip_db"]
    elif method == "analytic":
        from torsion.laws.closed_loop import resonance_metrics
        pd = model.peak_dip()
        olm = resonance_metrics(model.frequency_response, model.w_ar_rad_s, model.w_r_rad_s)
        w_ar, w_r, p2d = pd["dip_w_rad_s"], pd["peak_w_rad_s"], pd["peak_to_dip_db"]
    else:
        raise ValueError(f"open-loop method must be swept or analytic, got {method!r}")
    return {"w_ar_rad_s": w_ar, "w_r_rad_s": w_r, "open_loop_peak_to_dip_db": p2d,
            "open_loop_db_separation_db": olm["db_separation_db"],
            "model_w_ar_rad_s": model.w_ar_rad_s, "model_w_r_rad_s": model.w_r_rad_s}


# --- closed loop ----------------------------------------------------------------------------
def tr_metrics(response, war: float, wr: float, points: int) -> dict:
    """TR figures on ``points`` log-spaced band frequencies plus 40 within +-7 % of each of w_ar and
    w_r (the open-loop ones, located by refinement): with a heavy load the closed-loop TR feature
    is a narrow peak/dip pair at w_ar that an evenly spaced sparse sweep steps over (at J_L:J_a =
    100, 25 band points gave 0.05 dB where the dense analytic loop has 12.6 dB)."""
    from torsion.laws.closed_loop import resonance_metrics
    w = np.union1d(np.geomspace(0.5 * war, 2.0 * wr, points),
                   np.union1d(np.geomspace(0.93 * war, 1.07 * war, 40), np.geomspace(0.93 * wr, 1.07 * wr, 40)))
    return resonance_metrics(response, war, wr, w_rad_s=w)


def tr_figures(response, ol: dict, points: int) -> dict[str, Any]:
    """Closed-loop TR figures of ``response`` (a callable w -> complex) in the band of ``ol``
    (:func:`open_loop_figures`), under the report's names."""
    m = tr_metrics(response, ol["model_w_ar_rad_s"], ol["model_w_r_rad_s"], points)
    return {"tr_mag_change_db": m["tr_mag_change_db"], "tr_phase_change_deg": m["tr_phase_change_deg"],
            "closed_loop_db_separation_db": m["db_separation_db"], "closed_loop_slope_order": m["slope_order"],
            "measured_points": getattr(response, "points", 0)}


def stability_figures(params: DriveParams, law, dt_s: float) -> dict[str, Any]:
    """Poles and margins of the sampled loop of a linear law (torsion.laws.closed_loop)."""
    from torsion.laws.closed_loop import sampled_loop
    loop = sampled_loop(ChainModel(params, law.mode), law, dt_s)
    ps = loop.poles_s
    return {"stability": loop.stability, "max_abs_pole_z": float(np.max(np.abs(loop.poles_z))),
            "rightmost_pole_re_1_s": float(np.max(ps.real)), **loop.margins()}


def _step_linear(params: DriveParams, law, dt_s: float, amplitude: float, output: str,
                 max_duration_s: float, head: int = 20000) -> dict[str, np.ndarray]:
    """Exact samples of the sampled loop's step response: every sample for the first ``head``,
    then every s-th (x_{k+s} = A^s x_k + sum_{i<s} A^i B r, one augmented matrix power)."""
    from torsion.laws.closed_loop import _measurement_rows, sampled_loop
    model = ChainModel(params, law.mode)
    loop = sampled_loop(model, law, dt_s)
    k = law.lti(dt_s)
    Ey, Er = _measurement_rows(model, k.inputs)
    n, nc = model.n_states, k.n_states
    cy = np.concatenate([model.C[model.output_index(output)], np.zeros(nc)])
    cu = np.concatenate([(k.D @ Ey)[0], k.C[0]])
    du = float((k.D @ Er)[0])
    A, b = loop.A, loop.B[:, 0] * amplitude
    # duration: 12 time constants of the slowest decaying pole (the rate loop's integrator aside)
    s = loop.poles_s.real
    decay = -s[s < -1e-9]
    T = max_duration_s if decay.size == 0 else min(max_duration_s, 12.0 / float(decay.min()))
    N = max(2, int(math.ceil(T / dt_s)))
    k1 = min(N, head)
    X = np.empty((k1, n + nc))
    x = np.zeros(n + nc)
    for j in range(k1):
        X[j] = x
        x = A @ x + b
    idx = [np.arange(k1)]
    if N > k1:
        stride = int(math.ceil((N - k1) / head))
        M = np.zeros((n + nc + 1, n + nc + 1))
        M[:-1, :-1], M[:-1, -1], M[-1, -1] = A, b, 1.0
        Ms = np.linalg.matrix_power(M, stride)
        Phi, Gam = Ms[:-1, :-1], Ms[:-1, -1]
        m_tail = (N - k1) // stride + 1
        Xt = np.empty((m_tail, n + nc))
        for j in range(m_tail):
            Xt[j] = x
            x = Phi @ x + Gam
        X = np.vstack([X, Xt])
        idx.append(k1 + stride * np.arange(m_tail))
    kk = np.concatenate(idx)
    return {"t_s": kk * dt_s, "y": X @ cy, "u": X @ cu + du * amplitude}


def step_figures(params: DriveParams, law, dt_s: float, *, amplitude: float = 0.1, rate_loop: bool = False,
                 duration_s: float = 1.0, max_duration_s: float = 30.0) -> dict[str, Any]:
    """Step-response figures (module docstring). ``rate_loop``: the loop integrates (a sampled pole
    at z = 1, e.g. RE's rate loop driven by reference.position): th_a' settles, not th_a. Linear
    laws: exact samples of the sampled loop over 12 time constants of its slowest decaying pole (at
    most ``max_duration_s``); others: the lockstep loop sample by sample (torsion.laws.simulate)
    over ``duration_s``."""
    import control
    output = "velocity[0]" if rate_loop else "position[0]"
    if is_linear(law):
        r = _step_linear(params, law, dt_s, amplitude, output, max_duration_s)
        t, y, u = r["t_s"], r["y"], r["u"]
    else:
        from torsion.laws.base import Reference
        from torsion.laws.simulate import simulate
        law.reset()
        steps = max(2, int(math.ceil(duration_s / dt_s)))
        ref = Reference(position=amplitude)
        sim = simulate(ChainModel(params, law.mode), law, dt_s, steps, lambda _t: ref)
        law.reset()
        t, u = sim["t_s"], sim["command"]
        y = sim["velocity" if rate_loop else "position"][:, 0]
        if t.size < steps or not np.all(np.isfinite(y)):
            raise Diverged(f"step response not finite after {t.size} of {steps} samples")
    info = control.step_info(y, t, final_output=float(y[-1]) if y[-1] != 0 else None)
    return {"settling_time_s": float(info["SettlingTime"]), "overshoot_pct": float(info["Overshoot"]),
            "max_abs_command": float(np.max(np.abs(u))), "step_duration_s": float(t[-1])}


class Diverged(RuntimeError):
    """A simulated response left the finite numbers."""


__all__ = ["SweepSettings", "SWEEP_DEFAULTS", "Measured", "SweepAborted", "Diverged", "sweep_defaults",
           "swept_sweeper", "swept_response", "analytic_response", "open_loop_sweeper", "locate_open_loop",
           "open_loop_figures", "tr_metrics", "tr_figures", "stability_figures", "step_figures", "OL_DT_S"]
