"""What ``torsion fit`` writes: the parameter YAML, fit.json, fit.png and report.md.

fit.json keys:
  params                 the fitted parameter set, as the parameter YAML (units as the data's)
  std                    standard errors, the same shape (null: held fixed)
  covariance             the free parameters' covariance (rows and columns in the order of ``free``,
                         physical units): what ``torsion campaign``'s ``fit:`` and ``torsion tune --fit``
                         draw plants from
  drive_pole_rad_s       fitted drive lag p of p/(s + p), rad/s (voltage/duty: motor.drive_pole_rad_s; torque input:
                         torque_lag_rad_s, the current loop's bandwidth; null: not fitted)
  delay_s                fitted input delay, s (null: not fitted)
  w_ar_rad_s, w_r_rad_s  antiresonance / resonance of the fitted mechanics (undamped, the lowest pair), rad/s
  w_ar_std_rad_s, w_r_std_rad_s   their standard errors (delta method on the parameters' covariance)
  residual_gain_db_rms, residual_phase_deg_rms   measured minus fitted, over the points
  converged              scipy least_squares reported convergence
  sources                each source: source, dt_s (its own ZOH period), points (fitted)
  left_out               points not fitted: source, w_rad_s, reason (at/above Nyquist, below the coherence floor)
  not_separated          parameter combinations the data do not separate (from the covariance): parameters,
                         rel_std (the combination's relative standard error), max_correlation
  closed_loop            null (open-loop sources), or per closed-loop source (torsion.fit.closed_loop): source,
                         injection, estimator, controller (law, from, mode, parameters), check (max_gain_db,
                         max_phase_deg and their w_rad_s, tolerance_db, tolerance_deg, points, passed), points
                         (w_rad_s, coherence_y, coherence_u, command_mismatch_db, command_mismatch_deg, fitted)
  also: structure, input, units, dt_s (the sources' point-weighted mean), source, points, dropped_points
        (non-finite), free, fixed, initial, modal_frequencies_rad_s, antiresonances_rad_s,
        poorly_determined, nfev, message
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from torsion.fit.solve import FitResult
from torsion.fit.space import DELAY


def structure_name(res: FitResult) -> str:
    return "two-inertia" if res.space.m == 2 else f"chain:{res.space.m}"


def summary(res: FitResult) -> dict[str, Any]:
    d, sp = res.data, res.space
    ar, modal = res.antiresonances_rad_s, res.modal_frequencies_rad_s
    return {
        "params": res.mapping(), "std": sp.shaped(res.std),
        "drive_pole_rad_s": res.values.get(sp.pole) if sp.drive_pole else None,
        "delay_s": res.values.get(DELAY) if sp.delay else None,
        "w_ar_rad_s": float(ar[0]), "w_r_rad_s": float(modal[1]),
        "w_ar_std_rad_s": res.std_of(lambda v: res.w_ar_w_r(v)[0]),
        "w_r_std_rad_s": res.std_of(lambda v: res.w_ar_w_r(v)[1]),
        "residual_gain_db_rms": res.residual_gain_db_rms, "residual_phase_deg_rms": res.residual_phase_deg_rms,
        "converged": res.converged,
        "structure": structure_name(res), "input": sp.input, "units": res.units, "dt_s": d.dt_s,
        "source": d.source, "points": int(d.w_rad_s.size), "dropped_points": d.dropped,
        "sources": [{"source": src, "dt_s": dt, "points": int(np.sum(d.group == g))}
                    for g, (src, dt) in enumerate(zip(d.group_source, d.group_dt_s))],
        "left_out": [dict(x) for x in d.left_out], "not_separated": [dict(x) for x in res.not_separated],
        "free": list(res.free), "fixed": {k: v for k, v in res.values.items() if k not in res.free},
        "covariance": None if res.cov is None else [[float(v) for v in row] for row in res.cov],
        "initial": {k: res.initial[k] for k in res.free},
        "modal_frequencies_rad_s": [float(x) for x in modal[1:]], "antiresonances_rad_s": [float(x) for x in ar],
        "poorly_determined": list(res.poorly_determined), "nfev": res.nfev, "message": res.message,
        "closed_loop": [dict(x) for x in d.closed_loop] or None,
    }


def write_yaml(res: FitResult, path: Path) -> Path:
    sp = res.space
    head = [f"# Fitted by torsion fit from {res.data.source} ({structure_name(res)}, {sp.input} input, "
            f"{res.data.w_rad_s.size} points, ZOH dt {_dts(res)} s).",
            f"# Units {res.units}; standard errors in fit.json (std). Fitted: {', '.join(res.free)}."]
    if sp.delay:
        head.append("# delay_s: the input delay seen from the sampled command (on the rig: host and link latency).")
    path.write_text("\n".join(head) + "\n" + yaml.safe_dump(res.mapping(), sort_keys=False, default_flow_style=None))
    return path


def _dts(res: FitResult) -> str:
    dts = res.data.group_dt_s
    return "none" if dts[0] is None else ", ".join(f"{x:.6g}" for x in dts if x is not None)


def plot(res: FitResult, path: Path) -> Path:
    """fit.png: measured points and the fitted model (gain, phase), and the residuals. As every Bode
    plot of the bench (torsion.plots): the gain axis in dB re 1 <output unit>/<input unit>, decades
    and 2x/5x frequencies labelled, phase ticks on the 45-deg grid, the fitted w_ar / w_r as lines
    named in the legend, and the legend below the panels (nothing written on the data)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    from torsion.plots import frequency_axis, input_unit, phase_axis, transfer_unit
    d = res.data
    w = d.w_rad_s
    hi = min(w[-1] * 1.5, 0.999 * math.pi / max(x for x in d.group_dt_s if x)) if d.dt_s else w[-1] * 1.5
    wd = np.union1d(np.logspace(math.log10(w[0] / 1.5), math.log10(hi), 800), w)
    gd = res.predict(wd)            # the curve at the sources' mean period; the residuals at each one's own
    gp = res.predict_points()
    ph_meas = d.phase_deg
    ph_mod = np.degrees(np.unwrap(np.angle(gd)))
    i0 = int(np.searchsorted(wd, w[0]))
    ph_mod += 360.0 * round((ph_meas[0] - ph_mod[i0]) / 360.0)
    e = np.log(gp / d.response)
    fig, (ag, ap, ar) = plt.subplots(3, 1, sharex=True, figsize=(8, 9.2), layout="constrained",
                                     gridspec_kw={"height_ratios": [3, 2.2, 1.6]})
    lab = f"fitted {structure_name(res)} ({res.space.input} input" + \
          (f", ZOH dt = {d.dt_s:.4g} s" + (" (mean of the sources')" if len(d.group_dt_s) > 1 else "")
           if d.dt_s else ", continuous") + \
          (f", {'torque lag' if res.space.input == 'torque' else 'pole'} {res.values[res.space.pole]:.4g} rad/s"
           if res.space.drive_pole else "") + \
          (f", delay {res.values[DELAY] * 1e3:.3g} ms" if res.space.delay else "") + ")"
    ag.semilogx(wd, 20 * np.log10(np.abs(gd)), "-", color="C1", lw=1.3, label=lab)
    ag.semilogx(w, d.gain_db, "o", color="C0", ms=3.5, label=f"measured ({w.size} points)")
    ap.semilogx(wd, ph_mod, "-", color="C1", lw=1.3)
    ap.semilogx(w, ph_meas, "o", color="C0", ms=3.5)
    ar.semilogx(w, -e.real * 20 / math.log(10), "o-", color="C0", ms=3, lw=0.8,
                label=f"gain residual, rms {res.residual_gain_db_rms:.3g} dB")
    ar2 = ar.twinx()
    ar2.semilogx(w, -np.degrees(e.imag), "s-", color="C3", ms=3, lw=0.8,
                 label=f"phase residual, rms {res.residual_phase_deg_rms:.3g} deg")
    ar.axhline(0, color="0.5", lw=0.8)
    for ax, v in ((ar, e.real * 20 / math.log(10)), (ar2, np.degrees(e.imag))):   # both zeros on the same line
        lim = 1.15 * float(np.max(np.abs(v))) or 1.0
        ax.set_ylim(-lim, lim)
    ar_w, r_w = res.antiresonances_rad_s, res.modal_frequencies_rad_s[1:]
    for ws, style in ((ar_w, ":"), (r_w, "--")):
        for wx in ws:
            for ax in (ag, ap, ar):
                ax.axvline(wx, color="0.4", ls=style, lw=0.9)
    def fmt(ws: Sequence[float] | np.ndarray) -> str:
        return ", ".join(f"{x:.2f}" for x in ws)
    unit = transfer_unit(d.output, input_unit(res.space.input, res.units))
    ag.set_ylabel(f"gain (dB re 1 {unit})")
    ap.set_ylabel("phase (deg)")
    phase_axis(ap, np.concatenate([ph_meas, ph_mod]))
    ar.set_ylabel("gain residual (dB)", color="C0")
    ar2.set_ylabel("phase residual (deg)", color="C3")
    ar.set_xlabel("frequency w (rad/s)")
    frequency_axis(ag, math.log10(wd[-1] / wd[0]))
    for ax in (ag, ap, ar):
        ax.grid(True, which="major", alpha=0.35)
        ax.grid(True, which="minor", alpha=0.12)
    handles, labels = ag.get_legend_handles_labels()
    for ws, style, name in ((ar_w, ":", "w_ar"), (r_w, "--", "w_r")):
        if len(ws):
            handles.append(Line2D([], [], color="0.4", ls=style, lw=0.9))
            labels.append(f"fitted {name}: {fmt(ws)} rad/s")
    for ax in (ar, ar2):
        h, lab_ = ax.get_legend_handles_labels()
        handles += h
        labels += lab_
    fig.legend(handles, labels, loc="outside lower center", fontsize=8, ncols=2, frameon=False)
    ag.set_title(f"torsion fit: {Path(d.source).name} ({d.output}), measured vs fitted; residual = measured - fitted",
                 fontsize=10)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def markdown(res: FitResult, files: list[Path]) -> str:
    s = summary(res)
    sp = res.space
    lines = [f"# Fit of {res.data.source}", "",
             f"Structure `{s['structure']}`, {sp.input} input, {s['points']} points"
             + (f" ({s['dropped_points']} non-finite dropped)" if s["dropped_points"] else "")
             + (f", model sampled through each source's ZOH at dt = {_dts(res)} s." if res.data.dt_s
                else ", continuous model (the data give no dt_s)."),
             f"Converged: {s['converged']} ({res.message.rstrip('.')}; {res.nfev} evaluations). Residual "
             f"(measured - fitted) rms {s['residual_gain_db_rms']:.3g} dB, {s['residual_phase_deg_rms']:.3g} deg.", "",
             "| parameter | fitted | std error | unit | start |", "|---|---|---|---|---|"]
    for k in res.free:
        sk = res.std[k]
        sd = math.nan if sk is None else sk
        rel = f" ({100 * sd / abs(res.values[k]):.2g} %)" if res.values[k] else ""
        lines.append(f"| `{k}` | {res.values[k]:.6g} | {sd:.3g}{rel} | {sp.unit(k, res.units)} "
                     f"| {res.initial[k]:.4g} |")
    fixed = [k for k in sp.names if k not in res.free]
    if fixed:
        lines += ["", "Held fixed: " + ", ".join(f"`{k}` = {res.values[k]:.6g} {sp.unit(k, res.units)}".rstrip()
                                                 for k in fixed) + "."]
    if sp.input != "torque":
        lines += ["", "The response to " + sp.input + " cannot separate the torque constant `motor.torque_constant`"
                  " from the inertias (it scales with K_t / J), and identifies seven combinations of the mechanics"
                  " and the electrics: the electrics are held at the motor set's values; `--free` one of"
                  " resistance, inductance, back_emf (or supply_voltage for duty) to fit it too."]
    if res.poorly_determined:
        lines += ["", "**Poorly determined** (standard error above half the value): "
                  + ", ".join(f"`{k}`" for k in res.poorly_determined)
                  + ". The band does not show them; hold them with `--fix NAME=VALUE` or widen the band"
                  " (ground damping shows below the rigid-body corner B/J_t)."]
    for ns in res.not_separated:
        lines += ["", "**Not separated by the data** (from the covariance): "
                  + ", ".join(f"`{k}`" for k in ns["parameters"])
                  + f" trade off against each other (their combination is known to {100 * ns['rel_std']:.2g} % only;"
                  f" correlation up to {ns['max_correlation']:.3f}). Hold one with `--fix NAME=VALUE` or measure"
                  " where they differ."]
    for cl in res.data.closed_loop:
        c = cl["check"]
        lines += ["", f"**Closed loop** ({Path(cl['source']).name}): swept at the controller's reference; the plant is "
                  f"(Y/R) / (U/R), output and command each against the injected r (coherence of the ratio: "
                  f"(1 - c)/c = (1 - c_y)/c_y + (1 - c_u)/c_u). The command against the known controller "
                  f"(law `{cl['controller']['law']}`, {cl['controller']['mode']}, from {cl['controller']['from']}): "
                  f"largest mismatch {c['max_gain_db']:+.3f} dB (at {c['max_gain_w_rad_s']:.4g} rad/s), "
                  f"{c['max_phase_deg']:+.2f} deg (at {c['max_phase_w_rad_s']:.4g} rad/s) over {c['points']} fitted "
                  f"points; tolerance {c['tolerance_db']:g} dB / {c['tolerance_deg']:g} deg."]
    if res.data.left_out:
        lines += ["", f"Left out ({len(res.data.left_out)} points):", ""]
        lines += [f"- {x['w_rad_s']:.4g} rad/s ({Path(x['source']).name}): {x['reason']}" for x in res.data.left_out]
    lines += ["", "| figure (fitted mechanics, undamped) | rad/s |", "|---|---|"]
    for i, x in enumerate(s["antiresonances_rad_s"]):
        pm = f" +- {s['w_ar_std_rad_s']:.3g}" if i == 0 and math.isfinite(s["w_ar_std_rad_s"]) else ""
        lines.append(f"| antiresonance {i + 1} (w_ar) | {x:.3f}{pm} |")
    for i, x in enumerate(s["modal_frequencies_rad_s"]):
        pm = f" +- {s['w_r_std_rad_s']:.3g}" if i == 0 and math.isfinite(s["w_r_std_rad_s"]) else ""
        lines.append(f"| resonance {i + 1} (w_r) | {x:.3f}{pm} |")
    lines += ["", "Files: " + ", ".join(f"`{Path(f).name}`" for f in files) + ".", ""]
    return "\n".join(lines)


def write_outputs(res: FitResult, out: Path, stem: str = "fit") -> list[Path]:
    from torsion.jsonio import dump_json
    out.mkdir(parents=True, exist_ok=True)
    files = [write_yaml(res, out / f"{stem}.yaml"), out / "fit.json", plot(res, out / "fit.png"), out / "report.md"]
    (out / "fit.json").write_text(dump_json(summary(res)))
    (out / "report.md").write_text(markdown(res, files))
    return files


__all__ = ["summary", "write_yaml", "plot", "markdown", "write_outputs"]
