"""``torsion report thesis``: the thesis' Tables 3, 4, 5 and Figures 6, 30, 35 rebuilt from measured sweeps.

Every number comes from a stepped-sine sweep measured with the analyzer's
estimator (torsion.fr: plan, adaptive settling, lock-in over whole periods,
refinement), run against the core model with the core laws, without ROS
(the bench's node runs, scripts/bench.sh, use the same estimator):

* open loop: the plant through the weak PD loop, G = Y/U (dt 1e-5 s, so that
  the hold's droop at 10 w_r stays < 0.01 dB for every Table 3 ratio), exact closed-form
  sampled simulation (torsion.fr.blocksim);
* Table 3, ``measured``: the continuous RE (torsion.laws.re, voltage plant) sampled at
  dt 2e-6 s, the period at which it is (marginally) stable, closed form (torsion.figures:
  the computation a ``torsion campaign`` member makes); ``analytic``: its exact figures (dense
  grid + bounded minimization); ``digital``: the digital RE (torsion.laws.re_digital) designed
  for and run at 1e-4 s, closed form, with its own exact figures;
* Table 4, ``continuous``: Eq. 56 as written (sign()) in continuous time, solved exactly with
  the switches located as events (torsion.laws.smc_continuous), with the halving check of its
  event grid; ``sampled``: the bench's 10 kHz law (torsion.laws.smc), sample by sample
  (torsion.fr.simulate); eta 0.3, lambda 30000, J in [J_a, J_a + J_L], torque plant, the
  reference and its derivatives.

The table figures (docs/thesis-tables.md) are torsion.laws.closed_loop.resonance_metrics
evaluated on the *measured* response: ``--points`` log-spaced frequencies over [w_ar/2, 2 w_r]
and a cluster around each of w_ar and w_r, then each extremum the figures are made of
refined by golden-section search on measured points (as the analyzer refines the open
loop's peak and dip), plus the asymptote points at w_ar/10 and 10 w_r; w_ar and w_r are
located by refined open-loop sweeps (the local extrema of the measured gain: with the
coupler damping they sit away from the undamped sqrt(K/J_L) and sqrt(K (J_a+J_L)/(J_a J_L))
when those are close, and at J_L:J_a = 0.01 the measured gain has none, reported n/a).
Each row: thesis value, measured value, difference.
"""
from __future__ import annotations

import math
import time
from argparse import Namespace
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from torsion.cli._common import Subparsers, dump_json
from torsion.figures import Measured  # noqa: F401  (the report's names for them)

if TYPE_CHECKING:
    from torsion.fr import SweepResult
    from torsion.fr.refine import Extremum
    from torsion.laws.base import Law, LinearLaw
    from torsion.laws.re import RELaw
    from torsion.laws.re_digital import REDigitalLaw
    from torsion.laws.smc import SMCLaw
    from torsion.model import ChainModel
    from torsion.params import DriveParams

#: Table 3 (RE): J_L:J_a -> TR mag dB, TR phase deg, closed-loop dB sep, open-loop dB sep, w_ar, w_r
TABLE3 = {100: (12.53, 82.1, 0.0, 40.1, 15.5, 155.4), 10: (2.5, 18.2, 0.4, 20.8, 48.9, 162.2),
          2: (0.4, 4.6, 0.5, 9.5, 109.3, 189.4), 1.435: (0.2, 3.5, 0.3, 7.7, 129.1, 201.4),
          0.5: (0.1, 1.6, 0.5, 3.5, 218.7, 267.8), 0.1: (0.0, 0.3, 0.0, 0.8, 489.0, 512.9),
          0.01: (0.0, 0.1, 0.0, 0.1, 1546.4, 1554.1)}
#: Table 4 (SMC): same columns
TABLE4 = {2: (24.652, 130.840, 0.0, 9.542, 109.346, 189.393), 1.435: (10.200, 23.770, 0.0, 7.729, 129.099, 201.444),
          0.5: (0.012, 1.815, 0.0, 3.522, 218.692, 267.842)}
COLUMNS = ("tr_mag_change_db", "tr_phase_change_deg", "closed_loop_db_separation_db", "open_loop_db_separation_db",
           "w_ar_rad_s", "w_r_rad_s")
J_A = 0.0023
RE_DT_S = 2e-6
RE_DIGITAL_DT_S = 1e-4
SMC_DT_S = 1e-4
#: continuous SMC: event-search grid per 1e-4 s sample (the halving check doubles it)
SMC_SUBSTEPS = 4


def add_parser(sub: Subparsers) -> None:
    p = sub.add_parser("report", help="rebuild the thesis' tables and figures from measured sweeps",
                       description=__doc__.split("\n\n")[1])
    p.add_argument("what", choices=["thesis"], help="which report")
    p.add_argument("--out", default="out/thesis", help="output folder (default out/thesis)")
    p.add_argument("--points", type=int, default=25, help="measured frequencies per band for the table figures")
    p.add_argument("--ratios", default="", help="comma-separated J_L:J_a ratios to do (default: all of Table 3)")
    p.add_argument("--no-smc", action="store_true", help="skip the SMC parts (Table 4, Figure 35)")
    p.add_argument("--json", action="store_true", help="print the tables as JSON")
    p.set_defaults(func=run)


# --- measured responses (the computation is torsion.figures', shared with torsion campaign) ----
def _params(jl: float) -> DriveParams:
    from torsion.params import load
    return load(f"lofaro2008-jl{jl:g}")


def open_loop_sweeper(jl: float) -> tuple[ChainModel, Any, Callable[..., SweepResult]]:
    from torsion.figures import open_loop_sweeper as sweeper
    return sweeper(_params(jl))


def locate_open_loop(jl: float, ppd: float = 0.0) -> dict[str, Any]:
    from torsion.figures import locate_open_loop as locate
    return locate(_params(jl), ppd)


def re_law() -> RELaw:
    from torsion.laws.re import RELaw
    return RELaw()


def re_digital_law(jl: float) -> REDigitalLaw:
    from torsion.laws.re_digital import REDigitalLaw
    return REDigitalLaw(_params(jl), observer="off")


def smc_law(jl: float) -> SMCLaw:
    from torsion.laws.smc import SMCLaw
    p = _params(jl)
    return SMCLaw(j_min=p.inertias[0], j_max=sum(p.inertias), eta=0.3, lam=30000.0)


def re_sweeper(jl: float) -> Callable[..., Any]:
    """The continuous RE (torsion.laws.re) sampled at RE_DT_S (closed form)."""
    from torsion.figures import swept_sweeper
    return swept_sweeper(_params(jl), re_law(), RE_DT_S)


def re_digital_sweeper(jl: float) -> Callable[..., Any]:
    """The digital RE (torsion.laws.re_digital) designed for and run at RE_DIGITAL_DT_S (closed form)."""
    from torsion.figures import swept_sweeper
    return swept_sweeper(_params(jl), re_digital_law(jl), RE_DIGITAL_DT_S)


def smc_sweeper(jl: float) -> Callable[..., Any]:
    """The bench's sampled SMC law (torsion.laws.smc) at SMC_DT_S, sample by sample."""
    from torsion.figures import swept_sweeper
    return swept_sweeper(_params(jl), smc_law(jl), SMC_DT_S)


def smc_continuous_sweeper(jl: float, substeps: int = SMC_SUBSTEPS) -> Callable[..., Any]:
    """Eq. 56 as written, continuous time, exact between event-located switches
    (torsion.laws.smc_continuous), observed at the SMC_DT_S samples of the same plan as the
    sampled law's (torsion.figures' nonlinear defaults). ``fn.stats``: simulated time, time
    sliding, switches."""
    from torsion.figures import nonlinear_plan, sweep_defaults
    from torsion.fr.continuous import sweep_continuous
    from torsion.model import ChainModel
    model = ChainModel(_params(jl), "torque")
    law = smc_law(jl)
    s = sweep_defaults(law)
    stats = {"time_s": 0.0, "slide_s": 0.0, "events": 0}

    def fn(w: Iterable[float], snap_tol: float = 0.0) -> SweepResult:
        res, sim = sweep_continuous(model, law, nonlinear_plan(SMC_DT_S, w, s, snap_tol), substeps=substeps)
        stats["time_s"] += sim.time_s
        stats["slide_s"] += sim.slide_time_s
        stats["events"] += sim.events
        return cast("SweepResult", res)  # None only past max_samples, which the report does not reach
    fn.stats = stats  # type: ignore[attr-defined]  # the report reads it
    return fn


def _measured(fn: Callable[..., Any], law: Law) -> Measured:
    from torsion.figures import sweep_defaults
    s = sweep_defaults(law)
    return Measured(fn, s["refine_tol"], s["cluster"])


def _column(m: dict[str, Any], ol: dict[str, Any]) -> dict[str, Any]:
    return {"tr_mag_change_db": m["tr_mag_change_db"], "tr_phase_change_deg": m["tr_phase_change_deg"],
            "closed_loop_db_separation_db": m["closed_loop_db_separation_db"],
            "open_loop_db_separation_db": ol["open_loop_db_separation_db"],
            "w_ar_rad_s": ol["w_ar_rad_s"], "w_r_rad_s": ol["w_r_rad_s"]}


def _open_loop(jl: float, ol_cache: dict[float, Any]) -> dict[str, Any]:
    from torsion.figures import open_loop_figures
    if jl not in ol_cache:
        ol_cache[jl] = open_loop_figures(_params(jl), "swept")
    ol: dict[str, Any] = ol_cache[jl]
    return ol


def re_row(ratio: float, points: int, ol_cache: dict[float, Any]) -> dict[str, Any]:
    """Table 3 row: the continuous RE swept (``measured``: torsion.figures, the same computation as
    a ``torsion campaign`` member, campaigns/table3.yaml), its exact figures (``analytic``) and the
    digital RE at 1e-4 s (``digital``, with ``stable``)."""
    from torsion.figures import exact_tr_figures, swept_response, tr_figures
    from torsion.laws.closed_loop import continuous_response, sampled_loop
    from torsion.model import ChainModel
    jl = round(ratio * J_A, 9)
    p = _params(jl)
    ol = _open_loop(jl, ol_cache)
    m = tr_figures(swept_response(p, re_law(), RE_DT_S), ol, points)
    meas = _column(m, ol)
    thesis = dict(zip(COLUMNS, TABLE3[ratio]))
    volt = ChainModel(p, "voltage")
    war, wr = ol["model_w_ar_rad_s"], ol["model_w_r_rad_s"]
    analytic = exact_tr_figures(lambda w: continuous_response(volt, re_law(), w), war, wr)
    law = re_digital_law(jl)
    dm = tr_figures(swept_response(p, law, RE_DIGITAL_DT_S), ol, points)
    design = law.design(RE_DIGITAL_DT_S)
    digital = {**_column(dm, ol), "stable": design.stable, "dt_s": RE_DIGITAL_DT_S,
               "matched_poles": int(design.matched.sum()), "poles": int(design.matched.size),
               "measured_points": dm["measured_points"], "refined_points": dm["refined_points"],
               "analytic": exact_tr_figures(sampled_loop(volt, law, RE_DIGITAL_DT_S).response, war, wr)}
    return {"ratio": ratio, "J_L": jl, "law": "re", "thesis": thesis, "measured": meas,
            "difference": {c: meas[c] - thesis[c] for c in COLUMNS}, "analytic": analytic, "digital": digital,
            "closed_loop_slope_order": m["closed_loop_slope_order"], "measured_points": m["measured_points"],
            "refined_points": m["refined_points"]}


def smc_row(ratio: float, points: int, ol_cache: dict[float, Any]) -> dict[str, Any]:
    """Table 4 row: the thesis' figures, Eq. 56 as written in continuous time (``continuous``,
    with the halving check of its event grid, ``continuous_check``) and the bench's sampled law
    (``sampled``), same plan, band and definitions."""
    from torsion.figures import detrended, swept_response, tr_figures
    jl = round(ratio * J_A, 9)
    p = _params(jl)
    ol = _open_loop(jl, ol_cache)
    war, wr = ol["model_w_ar_rad_s"], ol["model_w_r_rad_s"]
    thesis = dict(zip(COLUMNS, TABLE4[ratio]))
    cfn = smc_continuous_sweeper(jl)
    cres = _measured(cfn, smc_law(jl))
    cm = tr_figures(cres, ol, points)
    # halving check: the points that make the figures (the band's ends and the measured extrema of
    # the detrended gain and phase) and the asymptote points, again with the event grid halved
    lo, hi = 0.5 * war, 2.0 * wr
    w_in = cres.frequencies[(cres.frequencies > lo) & (cres.frequencies < hi)]
    q = detrended(w_in, cres(w_in), lo, hi, *cres([lo, hi]))
    w_def = sorted({lo, hi, *(float(w_in[f(v)]) for v in q for f in (np.argmax, np.argmin))})
    w_chk = np.array(w_def + [0.1 * war, 0.101 * war, 10.0 * wr])
    hres = Measured(smc_continuous_sweeper(jl, 2 * SMC_SUBSTEPS))
    a, b = cres(w_chk), hres(w_chk)
    nd = len(w_def)
    qa = detrended(np.array(w_def[1:-1]), a[1:nd - 1], lo, hi, a[0], a[nd - 1])
    qb = detrended(np.array(w_def[1:-1]), b[1:nd - 1], lo, hi, b[0], b[nd - 1])
    def fig(qq: Any) -> tuple[float, float]:
        return float(qq[0].max() - qq[0].min()), float(qq[1].max() - qq[1].min())
    (ma, pa), (mb, pb) = fig(qa), fig(qb)
    check = {"substeps": SMC_SUBSTEPS, "halved_substeps": 2 * SMC_SUBSTEPS,
             "tr_mag_change_moved_db": abs(mb - ma), "tr_phase_change_moved_deg": abs(pb - pa),
             "max_point_gain_moved_db": float(np.max(np.abs(20 * np.log10(np.abs(b) / np.abs(a))))),
             "max_point_phase_moved_deg": float(np.max(np.abs(np.degrees(np.angle(b / a))))),
             "points": int(w_chk.size)}
    st = cfn.stats  # type: ignore[attr-defined]  # set by smc_continuous_sweeper
    cont = {**_column(cm, ol), "measured_points": cm["measured_points"], "refined_points": cm["refined_points"],
            "sliding_fraction": st["slide_s"] / st["time_s"] if st["time_s"] else math.nan,
            "switches": st["events"]}
    sm = tr_figures(swept_response(p, smc_law(jl), SMC_DT_S), ol, points)
    sampled = {**_column(sm, ol), "dt_s": SMC_DT_S, "measured_points": sm["measured_points"],
               "refined_points": sm["refined_points"]}
    return {"ratio": ratio, "J_L": jl, "law": "smc", "thesis": thesis, "continuous": cont, "sampled": sampled,
            "continuous_check": check, "apparent_inertia": apparent_inertia(p),
            "difference": {c: cont[c] - thesis[c] for c in COLUMNS}}


def row(ratio: float, kind: str, points: int, ol_cache: dict[float, Any]) -> dict[str, Any]:
    """One Table 3 (kind re) or Table 4 (kind smc) row (:func:`re_row`, :func:`smc_row`)."""
    return re_row(ratio, points, ol_cache) if kind == "re" else smc_row(ratio, points, ol_cache)


def apparent_inertia(p: DriveParams) -> dict[str, Any]:
    """J_app(w) = J_a + J_L / (1 - (w/w_ar)^2) (the chain seen from the actuator, damping
    neglected) against the SMC's bounds [J_a, J_a + J_L], over the band [w_ar/2, 2 w_r]: the
    fraction of the band (in log w) where it is outside the bounds."""
    ja, jl = p.inertias
    war = math.sqrt(p.stiffness[0] / jl)
    wr = math.sqrt(p.stiffness[0] * (ja + jl) / (ja * jl))
    w = np.geomspace(war / 2, 2 * wr, 2001)
    japp = ja + jl / (1 - (w / war) ** 2)
    out = (japp < ja * (1 - 1e-9)) | (japp > (ja + jl) * (1 + 1e-9))
    return {"outside_fraction": float(out.mean()), "at_half_w_ar": float(japp[0]), "at_2_w_r": float(japp[-1]),
            "bounds": [ja, ja + jl]}


# --- figures -------------------------------------------------------------------------
def figure6(out: Path) -> tuple[dict[str, Any], SweepResult]:
    """The open loop th_a/T of lofaro2008 swept 20..1000 rad/s (per-sample lockstep simulation), against
    its ZOH model: (figures, the SweepResult, which the closed-loop figures draw in their own panel)."""
    from torsion.fr import SweepPlan, gains_for
    from torsion.fr.compare import model_response
    from torsion.fr.simulate import simulate_sweep
    from torsion.model import ChainModel
    from torsion.params import load
    from torsion.plots import Curve, save_bode, transfer_unit
    p = load("lofaro2008")
    model = ChainModel(p)
    plan = SweepPlan(dt_s=1e-3, w_min_rad_s=20.0, w_max_rad_s=1000.0, points_per_decade=20, amplitude=0.05)
    res, _ = simulate_sweep(model, plan, loop=gains_for(p, 20.0))
    a = res.arrays()
    wd = np.geomspace(20, 1000, 800)
    md = model_response(model, wd, dt_s=1e-3)
    ph = np.degrees(np.unwrap(np.angle(md)))
    ph += 360 * round((a["phase_deg"][0] - ph[0]) / 360)
    save_bode(out / "figure6", [Curve(a["w_rad_s"], a["gain_db"], a["phase_deg"], "measured (stepped sine)", "o", ""),
                                Curve(wd, 20 * np.log10(np.abs(md)), ph, "model th_a/T (ZOH, dt 1 ms)")],
              title="Figure 6 analogue: lofaro2008 open loop th_a/T",
              marks={"w_ar": res.w_ar_rad_s, "w_r": res.w_r_rad_s},
              gain_unit=transfer_unit("position[0]", "oz-in" if p.units == "oz-in" else "N m"))
    peak, dip = cast("Extremum", res.peak), cast("Extremum", res.dip)  # a refined open-loop sweep has both
    return {"w_ar_rad_s": res.w_ar_rad_s, "w_r_rad_s": res.w_r_rad_s, "peak_db": peak.gain_db,
            "dip_db": dip.gain_db, "peak_to_dip_db": res.peak_to_dip_db, "points": len(res.points),
            "thesis": {"peak_to_dip_db": 64.15, "gain_margin_db": 9.25, "w_ar_rad_s": 129.1, "w_r_rad_s": 201.4}}, res



def predicted_re(jl: float, law: LinearLaw, dt_s: float) -> Callable[..., np.ndarray]:
    """The predicted closed loop r -> th_a of a linear RE law sampled at dt_s (torsion.laws.closed_loop)."""
    from torsion.figures import analytic_response
    return analytic_response(_params(jl), law, dt_s)


def predicted_smc_sampled(jl: float) -> Callable[..., np.ndarray]:
    """The sampled SMC's small-signal closed loop (inside its boundary layer, signals -> 0; the
    reference carries its derivatives, as in the sweep): torsion.laws.smc.SMCLaw.linearized."""
    from torsion.laws.closed_loop import sampled_loop
    from torsion.model import ChainModel
    sl = sampled_loop(ChainModel(_params(jl), "torque"), smc_law(jl).linearized(), SMC_DT_S)

    def response(w: Any) -> np.ndarray:
        return sl.response(w, derivatives=True)
    return response


def ideal_sliding(w: Any) -> np.ndarray:
    """Eq. 56's design intent: on the surface s = x~' + lambda x~ = 0 from x~(0) = 0, th_a = r exactly."""
    return np.ones(np.size(w), complex)


def figure_closed(out: Path, name: str, title: str,
                  loops: list[tuple[str, str, Callable[..., Any], tuple[str, Callable[..., Any]]]],
                  ol_result: SweepResult, summary: dict[str, Any] | None,
                  w_rad_s: Iterable[float] | None = None) -> dict[str, Any]:
    """Each closed loop r -> th_a measured at 20..1000 rad/s (denser around TR) against its own
    predicted closed loop, one figure per loop, each on its own gain and phase scale, the measured
    open loop th_a/T in a panel of its own. ``loops`` = [(suffix, label, sweeper, (prediction label,
    fn(w) -> complex))]: ``<name><suffix>.png``; the first loop's band ranges are reported;
    ``summary``: the table row's figures for lofaro2008 (same definitions); ``w_rad_s``: the measured
    frequencies (default 41 log-spaced over 20..1000 rad/s and 31 over 100..300)."""
    from torsion.plots import Curve, save_bode, transfer_unit
    w = (np.union1d(np.geomspace(20.0, 1000.0, 41), np.geomspace(100.0, 300.0, 31)) if w_rad_s is None
         else np.sort(np.asarray(list(w_rad_s), float)))
    wd = np.union1d(np.geomspace(20.0, 1000.0, 800), w)
    a = ol_result.arrays()
    p = _params(0.0033)
    open_loop = [Curve(a["w_rad_s"], a["gain_db"], a["phase_deg"], "open loop th_a/T, measured (stepped sine, "
                       "Figure 6)", "o", "-")]
    marks = {"w_ar": ol_result.w_ar_rad_s, "w_r": ol_result.w_r_rad_s}
    band = (w >= 129.1 / 2) & (w <= 2 * 201.44)
    res: dict[str, Any] = {"curves": [], "loops": {}}
    for suffix, label, sweeper, (pred_label, pred) in loops:
        g = Measured(sweeper)(w)
        ph = np.degrees(np.unwrap(np.angle(g)))
        gp, gpd = np.asarray(pred(w)), np.asarray(pred(wd))
        php = np.degrees(np.unwrap(np.angle(gpd)))
        php += 360.0 * round((ph[0] - php[0]) / 360.0)          # the prediction on the measured branch
        err = g / gp
        file = f"{name}{suffix}"
        save_bode(out / file, [Curve(w, 20 * np.log10(np.abs(g)), ph, f"{label}, measured", "o", ""),
                               Curve(wd, 20 * np.log10(np.abs(gpd)), php, f"predicted: {pred_label}", "", "-")],
                  title=f"{title}: {label}", marks=marks, gain_unit=transfer_unit("position[0]", "rad"),
                  reference=open_loop, reference_title="open loop th_a/T of the same plant (its own dB axis)",
                  reference_unit=transfer_unit("position[0]", p.units if p.units == "oz-in" else "N m"))
        gdb = 20 * np.log10(np.abs(g[band]))
        res["curves"].append(label)
        res["loops"][suffix or "main"] = {
            "label": label, "prediction": pred_label, "file": f"{file}.png",
            "gain_db_range": [float(gdb.min()), float(gdb.max())],
            "phase_deg_range": [float(ph[band].min()), float(ph[band].max())],
            "max_gain_error_db": float(np.max(np.abs(20 * np.log10(np.abs(err))))),
            "max_phase_error_deg": float(np.max(np.abs(np.degrees(np.angle(err)))))}
    first = res["loops"][loops[0][0] or "main"]
    res.update({"gain_db_range": first["gain_db_range"], "phase_deg_range": first["phase_deg_range"]})
    if summary is not None:
        res.update({k: summary[k] for k in ("tr_mag_change_db", "tr_phase_change_deg")})
    return res


def run(args: Namespace) -> int:
    t0 = time.time()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    ratios = [float(r) for r in args.ratios.split(",") if r.strip()] or list(TABLE3)
    ol_cache: dict[float, Any] = {}
    print("[report] Figure 6 (open loop stepped sine, per-sample lockstep simulation)", flush=True)
    f6, ol = figure6(out)
    doc: dict[str, Any] = {"method": __doc__.split("\n\n")[1].replace("\n", " "), "figure6": f6}
    t3 = []
    for r in ratios:
        if r not in TABLE3:
            continue
        print(f"[report] Table 3 RE row J_L:J_a = {r:g}", flush=True)
        t3.append(re_row(r, args.points, ol_cache))
    doc["table3"] = t3
    t4 = []
    if not args.no_smc:
        for r in ratios:
            if r in TABLE4:
                print(f"[report] Table 4 SMC row J_L:J_a = {r:g}", flush=True)
                t4.append(smc_row(r, args.points, ol_cache))
    doc["table4"] = t4
    doc["table5"] = ([{**x, "column": "measured"} for x in t3 if x["ratio"] in TABLE4]
                     + [{**x, "column": "continuous"} for x in t4])
    print("[report] Figure 30 (RE closed loop)", flush=True)
    def pick(rows: list[dict[str, Any]]) -> dict[str, Any] | None:
        return next((x for x in rows if x["ratio"] == 1.435), None)
    r3 = pick(t3)
    doc["figure30"] = figure_closed(
        out, "figure30", "Figure 30 analogue: lofaro2008 + RE",
        [("", "continuous RE (dt 2 us)", re_sweeper(0.0033),
          ("the sampled closed loop at 2 us (torsion.laws.closed_loop)", predicted_re(0.0033, re_law(), RE_DT_S))),
         ("_digital", "digital RE (dt 0.1 ms)", re_digital_sweeper(0.0033),
          ("the sampled closed loop at 0.1 ms (ZOH model)",
           predicted_re(0.0033, re_digital_law(0.0033), RE_DIGITAL_DT_S)))],
        ol, r3["measured"] if r3 else None)
    if not args.no_smc:
        print("[report] Figure 35 (SMC closed loop)", flush=True)
        r4 = pick(t4)
        doc["figure35"] = figure_closed(
            out, "figure35", "Figure 35 analogue: lofaro2008 + SMC eta 0.3 lambda 30000",
            [("", "Eq. 56 as written (continuous)", smc_continuous_sweeper(0.0033),
              ("ideal sliding, s = 0 (th_a = r)", ideal_sliding)),
             ("_sampled", "bench's sampled law (dt 0.1 ms)", smc_sweeper(0.0033),
              ("its small-signal closed loop (boundary layer, signals -> 0)", predicted_smc_sampled(0.0033)))],
            ol, r4["continuous"] if r4 else None)
        doc["figure35"]["thesis"] = {"gain_db_range": [-1.8, 8.4], "phase_deg_range": [-12.01, 11.76]}
    if t4:
        doc["table4_why"] = table4_why(t4)
    doc["wall_s"] = time.time() - t0
    (out / "thesis.json").write_text(dump_json(doc))
    (out / "thesis.md").write_text(markdown(doc))
    if args.json:
        print(dump_json(doc))
    else:
        print((out / "thesis.md").read_text())
    print(f"[report] wrote {out}/thesis.md, thesis.json, figure6, figure30(_digital), figure35(_sampled) "
          f".png/.svg in {doc['wall_s']:.0f} s")
    return 0


def _fmt(v: float | None, nd: int = 2) -> str:
    return "n/a" if v is None or not math.isfinite(v) else f"{v:.{nd}f}"


def _markdown(head: list[str], rows: list[list[str]]) -> list[str]:
    """A markdown table: the header, its rule, one line a row, then a blank line."""
    return ["| " + " | ".join(head) + " |", "|" + "---|" * len(head), *("| " + " | ".join(r) + " |" for r in rows), ""]


def _table(rows: list[dict[str, Any]], title: str, column: str = "measured", note: str = "") -> list[str]:
    head = ["J_L:J_a", "TR mag change dB", "TR phase change deg", "closed-loop dB sep.", "open-loop dB sep.",
            "w_ar rad/s", "w_r rad/s"]
    cells = []
    for r in rows:
        col = r.get("column", column)
        th, got = r["thesis"], r[col]
        cells.append([f"{r['ratio']:g} ({r['law']}{', ' + col if col != 'measured' else ''})"]
                     + [f"{_fmt(th[c])} / {_fmt(got[c])} / {_fmt(got[c] - th[c])}" for c in COLUMNS])
    return [f"### {title}", "", f"Each cell: thesis / measured / difference.{(' ' + note) if note else ''}",
            "", *_markdown(head, cells)]


def _tr(r: dict[str, Any]) -> str:
    return f"{r['tr_mag_change_db']:.3f} / {r['tr_phase_change_deg']:.2f}"


def _moved(ch: dict[str, Any]) -> str:
    return (f"{ch['tr_mag_change_moved_db']:.4f} dB / {ch['tr_phase_change_moved_deg']:.4f} deg / "
            f"{ch['max_point_gain_moved_db']:.4f} dB ({ch['points']} points, {ch['substeps']} -> "
            f"{ch['halved_substeps']} per sample)")


def table4_why(rows: list[dict[str, Any]]) -> str:
    """Why the thesis' Table 4 is not what Eq. 56 does, in words, from the measured rows."""
    parts = []
    for r in rows:
        c, ai = r["continuous"], r["apparent_inertia"]
        parts.append(f"J_L:J_a = {r['ratio']:g}: thesis {r['thesis']['tr_mag_change_db']:.3f} dB / "
                     f"{r['thesis']['tr_phase_change_deg']:.2f} deg, Eq. 56 {c['tr_mag_change_db']:.3f} dB / "
                     f"{c['tr_phase_change_deg']:.2f} deg (sliding {100 * c['sliding_fraction']:.1f} % of the time; "
                     f"apparent inertia outside [J_a, J_a + J_L] over {100 * ai['outside_fraction']:.0f} % "
                     "of the band)")
    return ("Eq. 56 assumes th_a'' = b T - R th' with 1/b between J_a and J_a + J_L. Around TR the chain seen "
            "from the actuator has the apparent inertia J_a + J_L / (1 - (w/w_ar)^2): above J_a + J_L below w_ar, "
            "negative above it, outside the bounds the law is designed for, and the coupler torque it does not "
            "model is larger than the switching gain Q covers. So the sliding condition fails there: the "
            "solution leaves s = 0 and the sign() term only chatters about it, the velocity feedback of u_hat "
            "does the tracking, and the response is what that linear loop gives. Integrated exactly (switches as "
            "events, converged: halving the event grid moves nothing), the law as written gives figures unlike "
            "the thesis' row for each ratio; the thesis' Simulink diagram (Fig. 37-39), its solver and its step "
            "are not in its text, and no variant of the equation (eta + F, B = 0, widened bounds) moves the result "
            "by much. " + "; ".join(parts) + ".")


def markdown(doc: dict[str, Any]) -> str:
    f6 = doc["figure6"]
    L = ["# Lofaro (2008) reproduced from measured sweeps", "", doc["method"], "",
         "## Figure 6 analogue (`figure6.png`)", "",
         f"Open loop th_a/T, 20..1000 rad/s, {f6['points']} points (grid + refinement): w_ar = "
         f"{f6['w_ar_rad_s']:.3f} rad/s (thesis 129.1), w_r = {f6['w_r_rad_s']:.3f} rad/s (thesis 201.4), peak "
         f"{f6['peak_db']:.2f} dB (thesis gain margin 9.25 dB), dip {f6['dip_db']:.2f} dB, peak-to-dip "
         f"{f6['peak_to_dip_db']:.2f} dB (thesis 64.15; 64.17 continuous, docs/misprints.md).", ""]
    L += _table(doc["table3"], "Table 3 (RE, velocity gain 20, current gain -0.2: continuous loop, swept)")
    if doc["table3"]:
        L += _markdown(["J_L:J_a", "exact analytic TR mag dB / phase deg", "digital RE at 1e-4 s: TR mag dB / phase "
                        "deg", "digital stable", "points (refined)"],
                       [[f"{r['ratio']:g}", _tr(r["analytic"]), _tr(r["digital"]), str(r["digital"]["stable"]),
                         f"{r['measured_points']} ({r['refined_points']}), digital {r['digital']['measured_points']} "
                         f"({r['digital']['refined_points']})"] for r in doc["table3"]])
    if doc.get("table4"):
        L += _table(doc["table4"], "Table 4 (SMC eta 0.3, lambda 30000, J in [J_a, J_a + J_L]): Eq. 56 as written, "
                    "continuous time", "continuous")
        L += _table(doc["table4"], "Table 4: the bench's sampled SMC law at 1e-4 s (torsion.laws.smc)", "sampled")
        L += _markdown(["J_L:J_a", "continuous: halving the event grid moved TR mag / phase / a defining point",
                        "sliding", "switches"],
                       [[f"{r['ratio']:g}", _moved(r["continuous_check"]),
                         f"{100 * r['continuous']['sliding_fraction']:.1f} %", str(r["continuous"]["switches"])]
                        for r in doc["table4"]])
        L += ["Why the thesis' Table 4 cannot be reproduced: " + doc.get("table4_why", ""), ""]
    L += _table(doc["table5"], "Table 5 (RE rows, continuous; then SMC rows, Eq. 56 continuous)")
    for key, name in (("figure30", "Figure 30 (RE)"), ("figure35", "Figure 35 (SMC)")):
        f = doc.get(key)
        if f:
            L += [f"## {name} analogue", "",
                  f"Closed loop r -> th_a around TR (w_ar/2 .. 2 w_r), {f['curves'][0]}: gain "
                  f"{f['gain_db_range'][0]:.2f} .. {f['gain_db_range'][1]:.2f} dB, phase "
                  f"{f['phase_deg_range'][0]:.2f} .. {f['phase_deg_range'][1]:.2f} deg"
                  + (f"; TR magnitude change {f['tr_mag_change_db']:.3f} dB, TR phase change "
                     f"{f['tr_phase_change_deg']:.3f} deg" if "tr_mag_change_db" in f else "") + "."
                  + (f" Thesis: {f['thesis']}." if f.get("thesis") else ""), "",
                  "Each loop against its predicted closed loop (20..1000 rad/s), the open loop in its own panel:", ""]
            for lp in f.get("loops", {}).values():
                L.append(f"- `{lp['file']}`: {lp['label']} against {lp['prediction']}: largest difference "
                         f"{lp['max_gain_error_db']:.3f} dB, {lp['max_phase_error_deg']:.2f} deg.")
            L.append("")
    L += ["Known causes of the larger differences (measured, not tuned away):", "",
          "- RE closed-loop dB separation at J_L:J_a <= 0.1: the definition reads the high-frequency level at "
          "10 w_r (5-15 krad/s), beyond the RE loop's own 7.9 krad/s electromechanical mode, so that level is "
          "not the load-free asymptote the thesis' 0 dB implies.",
          "- RE TR changes: the law reproduces the thesis' Eq. 37 (ratio 1.435) exactly; the thesis' magnitude "
          "changes are 0.1-1 dB below the exact analytic ones (its text says ~1 dB at ratio 1.435 where the table "
          "says 0.2); the phase changes agree.",
          "- The digital RE (torsion.laws.re_digital) matches the continuous loop's poles at 1e-4 s: its figures "
          "are the continuous ones to within the hold's half-sample delay.",
          "- w_ar, w_r at J_L:J_a = 0.1 and 0.01 are the measured gain's local extrema: with the coupler damping "
          "they move away from the undamped formulas when the pair is close, and at 0.01 the measured gain has "
          "none (n/a).",
          "- SMC: see above; the sampled law (discrete lambda, one-step prediction, boundary-layer floor) is the "
          "bench's runnable 10 kHz form, not Eq. 56.", "",
          "Definitions: docs/thesis-tables.md. The thesis ran continuous Simulink models; these are sampled loops "
          "(the continuous RE at 2e-6 s, the digital RE and the sampled SMC at 1e-4 s) beside Eq. 56 "
          "solved exactly in continuous time.", ""]
    return "\n".join(L)
