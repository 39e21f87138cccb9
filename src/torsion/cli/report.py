"""``torsion report thesis``: the thesis' Tables 3, 4, 5 and Figures 6, 30, 35 rebuilt from measured sweeps.

Every number comes from a stepped-sine sweep measured with the analyzer's
estimator (torsion.fr: plan, adaptive settling, lock-in over whole periods,
refinement), run against the core model with the core laws, without ROS
(the bench's node runs, scripts/bench.sh, use the same estimator):

* open loop: the plant through the weak PD loop, G = Y/U (dt 1e-5 s, so that
  the hold's droop at 10 w_r stays < 0.01 dB for every Table 3 ratio), exact closed-form
  sampled simulation (torsion.fr.blocksim);
* RE (torsion.laws.re, voltage plant): sampled at dt 2e-6 s, the period at
  which the loop is (marginally) stable, closed-form sampled simulation;
* SMC (torsion.laws.smc, eta 0.3, lambda 30000, J in [J_a, J_a + J_L],
  torque plant, dt 1e-4 s): nonlinear, simulated sample by sample
  (torsion.fr.simulate) with the reference and its derivatives.

The table figures are torsion.laws.closed_loop.resonance_metrics (the
controllers issue's definitions) evaluated on the *measured* response at
``--points`` log-spaced frequencies over [w_ar/2, 2 w_r] plus the asymptote
points at w_ar/10 and 10 w_r; w_ar and w_r are located by refined open-loop
sweeps (the local extrema of the measured gain: with the coupler damping they sit
away from the undamped sqrt(K/J_L) and sqrt(K (J_a+J_L)/(J_a J_L)) when those are close, and
at J_L:J_a = 0.01 the measured gain has none, reported n/a). Each row: thesis value, measured value, difference.
"""
from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from torsion.cli._common import dump_json
from torsion.figures import Measured, tr_metrics as metrics  # noqa: F401  (the report's names for them)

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
SMC_DT_S = 1e-4


def add_parser(sub) -> None:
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


def _params(jl: float):
    from torsion.params import load
    return load(f"lofaro2008-jl{jl:g}")


def open_loop_sweeper(jl: float):
    from torsion.figures import open_loop_sweeper as sweeper
    return sweeper(_params(jl))


def locate_open_loop(jl: float, ppd: float = 0.0) -> dict:
    from torsion.figures import locate_open_loop as locate
    return locate(_params(jl), ppd)


def re_law():
    from torsion.laws.re import RELaw
    return RELaw()


def smc_law(jl: float):
    from torsion.laws.smc import SMCLaw
    p = _params(jl)
    return SMCLaw(j_min=p.inertias[0], j_max=sum(p.inertias), eta=0.3, lam=30000.0)


def re_sweeper(jl: float):
    from torsion.figures import swept_sweeper
    return swept_sweeper(_params(jl), re_law(), RE_DT_S)


def smc_sweeper(jl: float):
    from torsion.figures import swept_sweeper
    return swept_sweeper(_params(jl), smc_law(jl), SMC_DT_S)


def row(ratio: float, kind: str, points: int, ol_cache: dict) -> dict:
    """One Table 3 (kind re) or Table 4 (kind smc) row: torsion.figures' open-loop and closed-loop
    figures, the same calls a ``torsion campaign`` member makes (campaigns/table3.yaml)."""
    from torsion.figures import open_loop_figures, swept_response, tr_figures
    jl = round(ratio * J_A, 9)
    if jl not in ol_cache:
        ol_cache[jl] = open_loop_figures(_params(jl), "swept")
    ol = ol_cache[jl]
    law, dt = (re_law(), RE_DT_S) if kind == "re" else (smc_law(jl), SMC_DT_S)
    resp = swept_response(_params(jl), law, dt)
    m = tr_figures(resp, ol, points)
    meas = {"tr_mag_change_db": m["tr_mag_change_db"], "tr_phase_change_deg": m["tr_phase_change_deg"],
            "closed_loop_db_separation_db": m["closed_loop_db_separation_db"],
            "open_loop_db_separation_db": ol["open_loop_db_separation_db"],
            "w_ar_rad_s": ol["w_ar_rad_s"], "w_r_rad_s": ol["w_r_rad_s"]}
    thesis = dict(zip(COLUMNS, (TABLE3 if kind == "re" else TABLE4)[ratio]))
    return {"ratio": ratio, "J_L": jl, "law": kind, "thesis": thesis, "measured": meas,
            "difference": {c: meas[c] - thesis[c] for c in COLUMNS}, "closed_loop_slope_order": m["closed_loop_slope_order"],
            "measured_points": m["measured_points"]}


# --- figures -------------------------------------------------------------------------
def figure6(out: Path) -> dict:
    from torsion.fr import SweepPlan, gains_for
    from torsion.fr.compare import model_response
    from torsion.fr.simulate import simulate_sweep
    from torsion.model import ChainModel
    from torsion.params import load
    from torsion.plots import Curve, save_bode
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
              title="Figure 6 analogue: lofaro2008 open loop th_a/T", marks={"w_ar": res.w_ar_rad_s, "w_r": res.w_r_rad_s})
    return {"w_ar_rad_s": res.w_ar_rad_s, "w_r_rad_s": res.w_r_rad_s, "peak_db": res.peak.gain_db,
            "dip_db": res.dip.gain_db, "peak_to_dip_db": res.peak_to_dip_db, "points": len(res.points),
            "thesis": {"peak_to_dip_db": 64.15, "gain_margin_db": 9.25, "w_ar_rad_s": 129.1, "w_r_rad_s": 201.4}}


def figure_closed(out: Path, name: str, title: str, sweeper, ol_result, row_1435: dict | None, points: int) -> dict:
    from torsion.plots import Curve, save_bode
    w = np.geomspace(20.0, 1000.0, 41)
    w = np.union1d(w, np.geomspace(100.0, 300.0, 31))
    g = Measured(sweeper)(w)
    ph = np.degrees(np.unwrap(np.angle(g)))
    a = ol_result.arrays()
    save_bode(out / name, [Curve(w, 20 * np.log10(np.abs(g)), ph, "closed loop, measured", "o", "-"),
                           Curve(a["w_rad_s"], a["gain_db"], a["phase_deg"], "open loop th_a/T, measured", "", "--")],
              title=title, marks={"w_ar": 129.1, "w_r": 201.44})
    band = (w >= 129.1 / 2) & (w <= 2 * 201.44)
    if row_1435 is not None:      # the table's figures for this ratio, same definitions
        m = {"tr_mag_change_db": row_1435["measured"]["tr_mag_change_db"],
             "tr_phase_change_deg": row_1435["measured"]["tr_phase_change_deg"],
             "slope_order": row_1435["closed_loop_slope_order"]}
    else:
        m = metrics(Measured(sweeper), 129.1, 201.44, points)
    return {"gain_db_range": [float(20 * np.log10(np.abs(g[band])).min()), float(20 * np.log10(np.abs(g[band])).max())],
            "phase_deg_range": [float(ph[band].min()), float(ph[band].max())], **m}


def run(args) -> int:
    t0 = time.time()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    ratios = [float(r) for r in args.ratios.split(",") if r.strip()] or list(TABLE3)
    ol_cache: dict = {}
    print("[report] Figure 6 (open loop stepped sine, per-sample lockstep simulation)", flush=True)
    f6 = figure6(out)
    doc = {"method": __doc__.split("\n\n")[1].replace("\n", " "), "figure6": f6}
    t3 = []
    for r in ratios:
        if r not in TABLE3:
            continue
        print(f"[report] Table 3 RE row J_L:J_a = {r:g}", flush=True)
        t3.append(row(r, "re", args.points, ol_cache))
    doc["table3"] = t3
    t4 = []
    if not args.no_smc:
        for r in ratios:
            if r in TABLE4:
                print(f"[report] Table 4 SMC row J_L:J_a = {r:g}", flush=True)
                t4.append(row(r, "smc", args.points, ol_cache))
    doc["table4"] = t4
    doc["table5"] = [x for x in t3 if x["ratio"] in TABLE4] + t4
    ol = locate_open_loop(0.0033)["result"]
    print("[report] Figure 30 (RE closed loop)", flush=True)
    pick = lambda rows: next((x for x in rows if x["ratio"] == 1.435), None)  # noqa: E731
    doc["figure30"] = figure_closed(out, "figure30", "Figure 30 analogue: lofaro2008 + RE (dt 2 us)", re_sweeper(0.0033),
                                    ol, pick(t3), args.points)
    if not args.no_smc:
        print("[report] Figure 35 (SMC closed loop)", flush=True)
        doc["figure35"] = figure_closed(out, "figure35", "Figure 35 analogue: lofaro2008 + SMC eta 0.3 lambda 30000 "
                                        "(dt 0.1 ms)", smc_sweeper(0.0033), ol, pick(t4), args.points)
        doc["figure35"]["thesis"] = {"gain_db_range": [-1.8, 8.4], "phase_deg_range": [-12.01, 11.76]}
    doc["wall_s"] = time.time() - t0
    (out / "thesis.json").write_text(dump_json(doc))
    (out / "thesis.md").write_text(markdown(doc))
    if args.json:
        print(dump_json(doc))
    else:
        print((out / "thesis.md").read_text())
    print(f"[report] wrote {out}/thesis.md, thesis.json, figure6/30/35 .png/.svg in {doc['wall_s']:.0f} s")
    return 0


def _fmt(v, nd=2):
    return "n/a" if v is None or not math.isfinite(v) else f"{v:.{nd}f}"


def _table(rows, title) -> list[str]:
    head = ["J_L:J_a", "TR mag change dB", "TR phase change deg", "closed-loop dB sep.", "open-loop dB sep.",
            "w_ar rad/s", "w_r rad/s"]
    lines = [f"### {title}", "", "Each cell: thesis / measured / difference.", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [f"{r['ratio']:g} ({r['law']})"]
        for c in COLUMNS:
            cells.append(f"{_fmt(r['thesis'][c])} / {_fmt(r['measured'][c])} / {_fmt(r['difference'][c])}")
        lines.append("| " + " | ".join(cells) + " |")
    return lines + [""]


def markdown(doc) -> str:
    f6 = doc["figure6"]
    L = ["# Lofaro (2008) reproduced from measured sweeps", "", doc["method"], "",
         "## Figure 6 analogue (`figure6.png`)", "",
         f"Open loop th_a/T, 20..1000 rad/s, {f6['points']} points (grid + refinement): w_ar = "
         f"{f6['w_ar_rad_s']:.3f} rad/s (thesis 129.1), w_r = {f6['w_r_rad_s']:.3f} rad/s (thesis 201.4), peak "
         f"{f6['peak_db']:.2f} dB (thesis gain margin 9.25 dB), dip {f6['dip_db']:.2f} dB, peak-to-dip "
         f"{f6['peak_to_dip_db']:.2f} dB (thesis 64.15; 64.17 continuous, docs/misprints.md).", ""]
    L += _table(doc["table3"], "Table 3 (RE, velocity gain 20, current gain -0.2, dt 2e-6 s)")
    if doc.get("table4"):
        L += _table(doc["table4"], "Table 4 (SMC, eta 0.3, lambda 30000, J in [J_a, J_a + J_L], dt 1e-4 s)")
    L += _table(doc["table5"], "Table 5 (RE rows then SMC rows)")
    for key, name in (("figure30", "Figure 30 (RE)"), ("figure35", "Figure 35 (SMC)")):
        f = doc.get(key)
        if f:
            L += [f"## {name} analogue (`{key}.png`)", "",
                  f"Closed loop r -> th_a around TR (w_ar/2 .. 2 w_r): gain {f['gain_db_range'][0]:.2f} .. "
                  f"{f['gain_db_range'][1]:.2f} dB, phase {f['phase_deg_range'][0]:.2f} .. {f['phase_deg_range'][1]:.2f} deg; "
                  f"TR magnitude change {f['tr_mag_change_db']:.3f} dB, TR phase change {f['tr_phase_change_deg']:.3f} deg, "
                  f"low-frequency slope {-20 * f['slope_order']} dB/dec."
                  + (f" Thesis: {f['thesis']}." if f.get("thesis") else ""), ""]
    L += ["Known causes of the larger differences (measured, not tuned away):", "",
          "- RE closed-loop dB separation at J_L:J_a <= 0.1: the definition reads the high-frequency level at "
          "10 w_r (5-15 krad/s), beyond the RE loop's own 7.9 krad/s electromechanical mode, so that level is "
          "not the load-free asymptote the thesis' 0 dB implies.",
          "- RE TR changes at J_L:J_a = 100 and 10 are far below the thesis' 12.5 dB / 82 deg: the law reproduces "
          "the thesis' Eq. 37 (ratio 1.435) exactly, but the thesis' Fig. 29 diagram for the other ratios is not "
          "in its text; with the same gains the rate loop equalizes heavy loads more than the thesis reports.",
          "- w_ar, w_r at J_L:J_a = 0.1 and 0.01 are the measured gain's local extrema: with the coupler damping "
          "(zero damping ratio ~0.07 at J_L = 2.3e-5) they move away from the undamped formulas when the pair is "
          "close, and at 0.01 the measured gain has none (n/a).",
          "- SMC: the sampled law (torsion.laws.smc: discrete lambda, one-step prediction, boundary-layer floor) "
          "is not the thesis' Simulink diagram; at the same eta, lambda, J bounds and 10 kHz its TR magnitude "
          "change is far smaller at ratios 2 and 1.435, while the TR phase excursion is comparable at 1.435 and "
          "larger at 0.5 (the load mode rings through the coupler with time constant 2 J_L / B_c; the adaptive "
          "settling bounds how much of it is left in each window).", "",
          "Differences are reported, not tuned away. General causes: the table figures depend on the "
          "band and the detrending that define 'TR change' (the thesis does not define them; the definitions "
          "are torsion.laws.closed_loop.resonance_metrics'), the thesis ran continuous Simulink models while "
          "these are sampled loops (RE at 2e-6 s, SMC at 1e-4 s, as the thesis' SMC), and the thesis' RE "
          "diagram (Fig. 29) is not in its text (the law reproduces its Eq. 37).", ""]
    return "\n".join(L)
