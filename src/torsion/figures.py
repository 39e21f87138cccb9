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
from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING, Any, TypeGuard

import numpy as np
from numpy.typing import ArrayLike

from torsion import lti
from torsion.model import ChainModel
from torsion.params import DriveParams

if TYPE_CHECKING:
    from torsion.fr import SweepPlan, SweepResult
    from torsion.laws.base import Law, LinearLaw
    from torsion.laws.closed_loop import SampledLoop

#: a closed-loop response: w (rad/s) -> complex
Response = Callable[..., Any]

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
    settle_tol: float | None = None
    refine_tol: float | None = None


#: Defaults per law kind. Linear laws: the closed-form sampled simulation (torsion.fr.blocksim),
#: so long settling costs nothing: settle_s None = 10 time constants of the loop's slowest
#: decaying mode, then the adaptive check to 1e-5; nonlinear laws: sample by sample on the compiled loop
#: (torsion.fr.simulate), with the reference and its derivatives, guarded by an output limit
#: (rad), settling to 1e-5 for at most 15 s (SMC's load mode rings with 2 J_L / B_c ~ 1.3 s).
#: ``refine_tol``/``cluster``: the closed-loop refinement of :func:`tr_figures` (relative bracket
#: width; base-grid points within +-7 % of each of w_ar and w_r).
SWEEP_DEFAULTS: dict[str, dict[str, Any]] = {
    "linear": {"amplitude": 0.01, "settle_s": None, "settle_periods": 4.0, "measure_periods": 2,
               "max_settle_s": 1e9, "output_limit": 0.0, "settle_tol": 1e-5, "refine_tol": 2e-5, "cluster": 20},
    "nonlinear": {"amplitude": 0.01, "settle_s": 0.02, "settle_periods": 2.0, "measure_periods": 3,
                  "max_settle_s": 15.0, "output_limit": 100.0, "settle_tol": 1e-5, "refine_tol": 1e-3,
                  "cluster": 10},
}


def is_linear(law: Law) -> TypeGuard[LinearLaw]:
    from torsion.laws.base import LinearLaw
    return isinstance(law, LinearLaw)


def sweep_defaults(law: Law, settings: SweepSettings | None = None) -> dict[str, Any]:
    """The plan fields for ``law``: its kind's defaults overridden by ``settings``."""
    out = dict(SWEEP_DEFAULTS["linear" if is_linear(law) else "nonlinear"])
    for k, v in dataclasses.asdict(settings or SweepSettings()).items():
        if v is not None:
            out[k] = v
    return out


# --- responses ------------------------------------------------------------------------------
def _measured(result: SweepResult) -> np.ndarray:
    return np.array([p.estimate.response for p in sorted(result.points, key=lambda r: r.w_rad_s)])


class Measured:
    """response(w) -> complex, by sweeping the given loop at exactly those frequencies; each
    frequency is measured once (later calls are answered from what was measured). ``points``
    counts the measured ones; ``refine_tol`` and ``cluster`` say how :func:`tr_figures` refines
    this response (0: no refinement)."""

    def __init__(self, sweep_fn: Callable[..., Any], refine_tol: float = 0.0, cluster: int = 40) -> None:
        self.sweep_fn, self.sweeps, self.points = sweep_fn, 0, 0
        self.refine_tol, self.cluster = refine_tol, cluster
        self.values: dict[float, complex] = {}

    def __call__(self, w: ArrayLike, snap_tol: float = 0.0) -> np.ndarray:
        """``snap_tol``: relative frequency snap of the new points (0: the plan's default, the best
        of a few period counts; the refinement asks for tighter)."""
        w = np.atleast_1d(np.asarray(w, float))
        new = np.array(sorted({float(x) for x in w} - set(self.values)))
        if new.size:
            res = self.sweep_fn(new, snap_tol=snap_tol) if snap_tol else self.sweep_fn(new)
            if res.status != "complete":
                raise SweepAborted(f"sweep aborted: {res.reason}")
            pts = sorted(res.points, key=lambda r: r.w_rad_s)
            if len(pts) != new.size:
                raise SweepAborted(f"sweep returned {len(pts)} points for {new.size} frequencies")
            for wk, pt in zip(new, pts):
                self.values[float(wk)] = complex(pt.estimate.response)
            self.sweeps += 1
            self.points += new.size
        return np.array([self.values[float(x)] for x in w])

    @property
    def frequencies(self) -> np.ndarray:
        """Every frequency measured so far (the asked ones), sorted."""
        return np.array(sorted(self.values))


class SweepAborted(RuntimeError):
    """A stepped-sine sweep stopped by a guard (divergence, output or command limit)."""


def _plan(dt_s: float, freqs: Iterable[float], amplitude: float, **kw: Any) -> SweepPlan:
    from torsion.fr import SweepPlan
    return SweepPlan(dt_s=dt_s, frequencies_rad_s=tuple(float(w) for w in freqs), amplitude=amplitude,
                     refine=False, **kw)


def settle_free_s(loop: Any, dt_s: float) -> float:
    """Settling of a closed-form sweep: 10 time constants of the loop's slowest decaying mode (an
    integrator, |z| = 1, excluded: it only offsets the output). Free in closed form; the transient
    left is e^-10 (< 0.001 dB), so the adaptive check confirms it at once instead of scanning
    period by period (at most 1e4 s)."""
    mag = np.abs(loop.lam)
    mag = mag[mag < 1.0 - 1e-9]
    if not mag.size:
        return 0.2
    return float(min(10.0 * dt_s / -math.log(float(mag.max())), 1e4))


def swept_sweeper(params: DriveParams, law: Law, dt_s: float,
                  settings: SweepSettings | None = None) -> Callable[..., Any]:
    """fn(w) -> SweepResult: the closed loop r -> th_a of ``law`` on ``params`` swept at w.

    Linear laws: the exact closed-form sampled simulation (torsion.fr.blocksim), injection at
    reference.position; others: sample by sample (torsion.fr.simulate, on the compiled sample loop of
    torsion.kernel) with the reference and its
    derivatives."""
    s = sweep_defaults(law, settings)
    model = ChainModel(params, law.mode)
    if is_linear(law):
        from torsion.fr.blocksim import reference_loop, sweep_linear

        def fn(w: Iterable[float], snap_tol: float = 0.0) -> SweepResult:
            loop = reference_loop(model, law, dt_s)
            return sweep_linear(loop, sweep_plan(law, dt_s, w, s, snap_tol, loop))
        return fn
    from torsion.fr.simulate import simulate_sweep

    def fn_nl(w: Iterable[float], snap_tol: float = 0.0) -> SweepResult:
        res, _ = simulate_sweep(model, sweep_plan(law, dt_s, w, s, snap_tol), controller=law)
        return res
    return fn_nl


def sweep_plan(law: Law, dt_s: float, w: Iterable[float], s: dict[str, Any], snap_tol: float = 0.0,
               loop: Any = None) -> SweepPlan:
    """The closed-loop sweep plan at frequencies ``w`` (``s``: :func:`sweep_defaults`): the one a
    core sweep runs (:func:`swept_sweeper`) and the analyzer of a campaign member run through the
    nodes is given (torsion.campaign.nodes). A linear law's settling ``settle_s`` None is
    :func:`settle_free_s` of its closed-form ``loop`` (torsion.fr.blocksim.reference_loop)."""
    if is_linear(law):
        settle = settle_free_s(loop, dt_s) if s["settle_s"] is None else s["settle_s"]
        return _plan(dt_s, w, s["amplitude"], measure_periods=s["measure_periods"], settle_s=settle,
                     settle_periods=s["settle_periods"], max_settle_s=s["max_settle_s"],
                     output_limit=s["output_limit"], settle_tol=s["settle_tol"], snap_tol=snap_tol)
    return nonlinear_plan(dt_s, w, s, snap_tol)


def nonlinear_plan(dt_s: float, w: Iterable[float], s: dict[str, Any], snap_tol: float = 0.0) -> SweepPlan:
    """The reference sweep plan of a law simulated sample by sample (``s``: :func:`sweep_defaults`)."""
    return _plan(dt_s, w, s["amplitude"], injection="reference", settle_periods=s["settle_periods"],
                 settle_s=s["settle_s"], measure_periods=s["measure_periods"], max_settle_s=s["max_settle_s"],
                 output_limit=s["output_limit"], settle_tol=s["settle_tol"], snap_tol=snap_tol)


def swept_response(params: DriveParams, law: Law, dt_s: float, settings: SweepSettings | None = None) -> Measured:
    s = sweep_defaults(law, settings)
    return Measured(swept_sweeper(params, law, dt_s, settings), s["refine_tol"], s["cluster"])


def analytic_response(params: DriveParams, law: LinearLaw, dt_s: float) -> Callable[..., Any]:
    """Exact sampled closed-loop response r -> th_a (linear laws): torsion.laws.closed_loop."""
    from torsion.laws.closed_loop import sampled_loop
    return sampled_loop(ChainModel(params, law.mode), law, dt_s).response


# --- open loop ------------------------------------------------------------------------------
def open_loop_sweeper(params: DriveParams) -> tuple[ChainModel, Any, Callable[..., SweepResult]]:
    """(torque model, weak loop, fn(w) -> SweepResult) of the plant's open loop th_a/T."""
    from torsion.fr import gains_for
    from torsion.fr.blocksim import open_loop_with_weak_loop, sweep_linear
    model = ChainModel(params, "torque")
    loop = gains_for(params, 0.05 * model.w_ar_rad_s)

    def fn(w: Iterable[float], snap_tol: float = 0.0) -> SweepResult:
        ll = open_loop_with_weak_loop(model, OL_DT_S, loop)
        return sweep_linear(ll, _plan(OL_DT_S, w, 0.05, settle_s=max(3.0, 100.0 / (0.05 * model.w_ar_rad_s)),
                                      max_settle_s=1e9, snap_tol=snap_tol))
    return model, loop, fn


def locate_open_loop(params: DriveParams, ppd: float = 0.0) -> dict[str, Any]:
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
        from torsion.laws.closed_loop import resonance_metrics
        _, _, fn = open_loop_sweeper(params)
        # only the dB separation is used: the band's ends and the asymptote points suffice
        olm = resonance_metrics(Measured(fn), model.w_ar_rad_s, model.w_r_rad_s,
                                w_rad_s=[0.5 * model.w_ar_rad_s, 2.0 * model.w_r_rad_s])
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
def tr_metrics(response: Response, war: float, wr: float, points: int) -> dict[str, Any]:
    """TR figures on ``points`` log-spaced band frequencies plus 40 within +-7 % of each of w_ar and
    w_r (the open-loop ones, located by refinement): with a heavy load the closed-loop TR feature
    is a narrow peak/dip pair at w_ar that an evenly spaced sparse sweep steps over (at J_L:J_a =
    100, 25 band points gave 0.05 dB where the dense analytic loop has 12.6 dB)."""
    from torsion.laws.closed_loop import resonance_metrics
    w = np.union1d(np.geomspace(0.5 * war, 2.0 * wr, points),
                   np.union1d(np.geomspace(0.93 * war, 1.07 * war, 40), np.geomspace(0.93 * wr, 1.07 * wr, 40)))
    return resonance_metrics(response, war, wr, w_rad_s=w)


def tr_figures(response: Response, ol: dict[str, Any], points: int) -> dict[str, Any]:
    """Closed-loop TR figures of ``response`` (a callable w -> complex) in the band of ``ol``
    (:func:`open_loop_figures`), under the report's names. A :class:`Measured` response with a
    ``refine_tol`` is refined on its measured extrema (:func:`refined_metrics`)."""
    war, wr = ol["model_w_ar_rad_s"], ol["model_w_r_rad_s"]
    if isinstance(response, Measured) and response.refine_tol > 0:
        m = refined_metrics(response, war, wr, points)
    else:
        m = tr_metrics(response, war, wr, points)
    return {"tr_mag_change_db": m["tr_mag_change_db"], "tr_phase_change_deg": m["tr_phase_change_deg"],
            "closed_loop_db_separation_db": m["db_separation_db"], "closed_loop_slope_order": m["slope_order"],
            "measured_points": getattr(response, "points", 0), "refined_points": m.get("refined_points", 0)}


def detrended(w: np.ndarray, g: np.ndarray, lo: float, hi: float, g_lo: complex,
              g_hi: complex) -> tuple[np.ndarray, np.ndarray]:
    """Gain (dB) and unwrapped phase (deg) of g at the sorted w inside [lo, hi], minus the straight
    lines (in log w) through the band's end points g_lo, g_hi (docs/thesis-tables.md)."""
    x = (np.log10(w) - math.log10(lo)) / (math.log10(hi) - math.log10(lo))
    db = 20 * np.log10(np.abs(g))
    ph = np.degrees(np.unwrap(np.angle(np.concatenate([[g_lo], g, [g_hi]]))))
    db_lo, db_hi = 20 * math.log10(abs(g_lo)), 20 * math.log10(abs(g_hi))
    return db - (db_lo + (db_hi - db_lo) * x), ph[1:-1] - (ph[0] + (ph[-1] - ph[0]) * x)


def refined_metrics(meas: Measured, war: float, wr: float, points: int) -> dict[str, Any]:
    """TR figures of a measured closed loop that stop depending on the grid.

    Base grid: ``points`` log-spaced over the band [w_ar/2, 2 w_r] plus ``meas.cluster`` within
    +-7 % of each of w_ar and w_r (a heavy load's closed-loop TR feature is a narrow peak/dip pair
    at w_ar). Then, as the analyzer refines an open loop's peak and dip, each of the four extrema
    the figures are made of (largest and smallest detrended gain, largest and smallest detrended
    phase) is bracketed by its measured neighbours and narrowed by golden-section search, one
    measured point per step (snapped to 1/8 of the tolerance), until the bracket is narrower than
    ``meas.refine_tol`` (relative): the figures are then the measured extrema. Returns
    torsion.laws.closed_loop.resonance_metrics on every measured point, plus ``refined_points``."""
    from torsion.fr.refine import golden_search
    from torsion.laws.closed_loop import resonance_metrics
    lo, hi, c, tol = 0.5 * war, 2.0 * wr, meas.cluster, meas.refine_tol
    base = np.union1d(np.geomspace(lo, hi, points), np.union1d(np.geomspace(0.93 * war, 1.07 * war, c),
                                                               np.geomspace(0.93 * wr, 1.07 * wr, c)))
    meas(base[(base >= lo) & (base <= hi)])
    g_lo, g_hi = meas([lo, hi])
    n0 = meas.points
    for which in (0, 1):                       # 0 gain, 1 phase
        for kind in ("peak", "dip"):
            w = meas.frequencies
            w = w[(w > lo) & (w < hi)]
            q = detrended(w, meas(w), lo, hi, g_lo, g_hi)[which]
            i = int(np.argmax(q) if kind == "peak" else np.argmin(q))
            if i == 0 or i == w.size - 1:
                continue                        # at the band's first/last inner point: nothing to bracket
            gen = golden_search(kind, (w[i - 1], q[i - 1]), (w[i], q[i]), (w[i + 1], q[i + 1]), tol)
            try:
                wn = next(gen)
                while True:
                    meas([wn], snap_tol=tol / 8)
                    ww = meas.frequencies
                    ww = ww[(ww > lo) & (ww < hi)]
                    qq = detrended(ww, meas(ww), lo, hi, g_lo, g_hi)[which]
                    wn = gen.send((wn, float(qq[np.searchsorted(ww, wn)])))
            except StopIteration:
                pass
    m = resonance_metrics(meas, war, wr, w_rad_s=meas.frequencies)
    m["refined_points"] = meas.points - n0
    return m


def exact_tr_figures(response: Response, war: float, wr: float, points: int = 20001) -> dict[str, float]:
    """The TR magnitude and phase changes of an analytic response, exactly: a dense log grid, then
    each extremum polished by bounded scalar minimization (scipy) between its grid neighbours."""
    import scipy.optimize
    lo, hi = 0.5 * war, 2.0 * wr
    w = np.geomspace(lo, hi, points)
    g = response(w)
    db = 20 * np.log10(np.abs(g))
    ph = np.degrees(np.unwrap(np.angle(g)))
    span = math.log10(hi) - math.log10(lo)

    def q(wx: float, which: int) -> float:
        gx = complex(response(np.array([wx]))[0])
        xx = (math.log10(wx) - math.log10(lo)) / span
        if which == 0:
            return float(20 * math.log10(abs(gx)) - (db[0] + (db[-1] - db[0]) * xx))
        p = math.degrees(np.angle(gx))
        p += 360.0 * round((float(np.interp(math.log10(wx), np.log10(w), ph)) - p) / 360.0)
        return float(p - (ph[0] + (ph[-1] - ph[0]) * xx))

    x = (np.log10(w) - math.log10(lo)) / span
    out = {}
    for which, key, y in ((0, "tr_mag_change_db", db), (1, "tr_phase_change_deg", ph)):
        arr = y - (y[0] + (y[-1] - y[0]) * x)
        ext = []
        for sgn in (1.0, -1.0):
            i = int(np.argmax(sgn * arr))
            best = sgn * arr[i]
            if 0 < i < w.size - 1:
                r = scipy.optimize.minimize_scalar(lambda wx, sgn=sgn, which=which: -sgn * q(wx, which),
                                                   bounds=(w[i - 1], w[i + 1]),
                                                   method="bounded", options={"xatol": 1e-9 * w[i]})
                best = max(best, -float(r.fun))
            ext.append(sgn * best)
        out[key] = float(ext[0] - ext[1])
    return out


def bandwidth_rad_s(loop: SampledLoop, points: int = 100) -> float:
    """The closed loop's -3 dB bandwidth r -> th_a, rad/s: the lowest frequency where its gain falls
    below its DC gain over sqrt 2 (bracketed on a log grid of ``points`` from w_ar/1000 up to Nyquist,
    then solved by scipy's brentq to 1e-9 relative); inf when it never does, 0 when the loop has no
    DC gain."""
    import scipy.optimize
    dc = complex(lti.response(loop.A, loop.B[:, 0], loop.C_pos0, 0.0, 1.0)[0])
    if abs(dc) == 0.0:
        return 0.0

    def q(w: np.ndarray) -> np.ndarray:
        out: np.ndarray = 20 * np.log10(np.maximum(np.abs(loop.response(w)), 1e-300) / abs(dc)) + 10 * math.log10(2)
        return out
    w = np.geomspace(1e-3 * loop.model.w_ar_rad_s, 0.999 * math.pi / loop.dt_s, points)
    below = np.flatnonzero(q(w) < 0)
    if below.size == 0:
        return math.inf
    i = int(below[0])
    if i == 0:
        return float(w[0])
    return float(scipy.optimize.brentq(lambda x: float(q(np.array([x]))[0]), w[i - 1], w[i], rtol=1e-9))


def stability_figures(params: DriveParams, law: LinearLaw, dt_s: float) -> dict[str, Any]:
    """Poles and margins of the sampled loop of a linear law (torsion.laws.closed_loop)."""
    from torsion.laws.closed_loop import sampled_loop
    loop = sampled_loop(ChainModel(params, law.mode), law, dt_s)
    ps = loop.poles_s
    return {"stability": loop.stability, "max_abs_pole_z": float(np.max(np.abs(loop.poles_z))),
            "rightmost_pole_re_1_s": float(np.max(ps.real)), **loop.margins()}


def _step_linear(params: DriveParams, law: LinearLaw, dt_s: float, amplitude: float, output: str,
                 max_duration_s: float, head: int = 20000) -> dict[str, np.ndarray]:
    from torsion.laws.closed_loop import sampled_loop
    return step_samples(sampled_loop(ChainModel(params, law.mode), law, dt_s), amplitude, output, max_duration_s, head)


def step_count(loop: SampledLoop, max_duration_s: float) -> int:
    """Samples of :func:`step_samples`' response: 12 time constants of the loop's slowest decaying pole
    (the rate loop's integrator aside), at most ``max_duration_s``."""
    s = loop.poles_s.real
    decay = -s[s < -1e-9]
    T = max_duration_s if decay.size == 0 else min(max_duration_s, 12.0 / float(decay.min()))
    return max(2, int(math.ceil(T / loop.dt_s)))


def step_samples(loop: SampledLoop, amplitude: float, output: str, max_duration_s: float,
                 head: int = 20000) -> dict[str, np.ndarray]:
    """Exact samples of the sampled loop's step response: every sample for the first ``head``,
    then every s-th (x_{k+s} = A^s x_k + sum_{i<s} A^i B r, one augmented matrix power)."""
    dt_s = loop.dt_s
    cy = loop.output_row(output)[0]            # the loop's own rows (the plant's delayed commands included)
    cu, du = loop.command_row
    A, b = loop.A, loop.B[:, 0] * amplitude
    ns = A.shape[0]
    N = step_count(loop, max_duration_s)
    k1 = min(N, head)
    X = np.empty((k1, ns))
    x = np.zeros(ns)
    for j in range(k1):
        X[j] = x
        x = A @ x + b
    idx = [np.arange(k1)]
    if k1 < N:
        stride = int(math.ceil((N - k1) / head))
        M = np.zeros((ns + 1, ns + 1))
        M[:-1, :-1], M[:-1, -1], M[-1, -1] = A, b, 1.0
        Ms = np.linalg.matrix_power(M, stride)
        Phi, Gam = Ms[:-1, :-1], Ms[:-1, -1]
        m_tail = (N - k1) // stride + 1
        Xt = np.empty((m_tail, ns))
        for j in range(m_tail):
            Xt[j] = x
            x = Phi @ x + Gam
        X = np.vstack([X, Xt])
        idx.append(k1 + stride * np.arange(m_tail))
    kk = np.concatenate(idx)
    return {"t_s": kk * dt_s, "y": X @ cy, "u": X @ cu + du * amplitude}


def step_figures(params: DriveParams, law: Law, dt_s: float, *, amplitude: float = 0.1, rate_loop: bool = False,
                 duration_s: float = 1.0, max_duration_s: float = 30.0) -> dict[str, Any]:
    """Step-response figures (module docstring). ``rate_loop``: the loop integrates (a sampled pole
    at z = 1, e.g. RE's rate loop driven by reference.position): th_a' settles, not th_a. Linear
    laws: exact samples of the sampled loop over 12 time constants of its slowest decaying pole (at
    most ``max_duration_s``); others: the lockstep loop sample by sample (torsion.laws.simulate, compiled)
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
           "open_loop_figures", "tr_metrics", "tr_figures", "refined_metrics", "exact_tr_figures", "detrended",
           "settle_free_s", "sweep_plan", "nonlinear_plan", "stability_figures", "step_figures", "OL_DT_S"]
