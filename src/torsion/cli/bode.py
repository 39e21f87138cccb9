"""``torsion bode BAG [--model NAME|FILE] --out DIR``: offline Bode from a recorded sweep.

Recomputes every point from the raw recorded signals (Excitation, Command and
State topics) with the analyzer's own estimator (torsion.fr.offline), not by
re-plotting the analyzer's points, and writes ``bode.png``, ``bode.svg``,
``bode.csv``, ``bode.json`` (``units``, ``input``; ``points``: ``w_rad_s``, ``gain_db``,
``phase_deg``, ``quality``, and with ``--model`` ``model_gain_db``,
``model_phase_deg``) and a short ``report.md``. With ``--model`` the analytic
response of that parameter set's plant (input from the bag's Command mode,
output as swept) is evaluated through the zero-order hold at the bag's sample
period (python-control ``c2d``), plus ``--delay-samples`` of loop delay and
``--delay-s`` of pure delay (the rig's command latency, ~3.4 ms at raised bauds).
A bag of a ``timebase: stamps`` run (the rig) is recomputed with the stamp-based
least-squares estimator at the recorded sample times; the model's ZOH period is
then the median achieved sample time. For a
closed-loop bag (reference injection) the model curve is the open-loop plant,
drawn for reference. Needs no ROS.

w_ar, w_r and the peak-to-dip are given only where the recomputed points
resolve them (the extremum's neighbours within 1 %: a refined sweep); where
not, the summary, ``report.md`` and ``bode.json`` say why instead (``missing``:
{key: reason}), e.g. a coarse unrefined grid, or a recording that ends inside a
point (``unfinished``: the point, its frequency, whether it was measuring).
"""
from __future__ import annotations

import csv
import math
import re
from argparse import Namespace
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from torsion.cli._common import Subparsers, dump_json
from torsion.errors import UsageError
from torsion.fr.compare import Response
from torsion.model import INPUT_OF_MODE


def add_parser(sub: Subparsers) -> None:
    p = sub.add_parser("bode", help="recompute a Bode plot from a recorded sweep bag (no ROS needed)",
                       description=__doc__.split("\n\n")[1])
    p.add_argument("bag", help="bag folder (metadata.yaml + .mcap) or a lone .mcap")
    p.add_argument("--model", help="parameter set name or YAML file to compare against")
    p.add_argument("--input", choices=sorted(INPUT_OF_MODE.values()),
                   help="plant input of the model (default: from the bag's Command mode)")
    p.add_argument("--output", default="position[0]", help="swept output (default position[0], th_a)")
    p.add_argument("--law", help="controller YAML (torsion_control/config/*.yaml): the model is then the sampled "
                                 "closed loop reference -> output of that linear law around the --model plant")
    p.add_argument("--delay-samples", type=int, default=0, help="extra loop delay in samples for the model")
    p.add_argument("--delay-s", type=float, default=0.0, help="extra pure delay for the model, s (e.g. the rig's "
                   "State-stamp-to-applied-duty latency)")
    p.add_argument("--out", default=None, help="output folder (default: the bag folder)")
    p.add_argument("--title", default="", help="plot title")
    p.add_argument("--online", help="analyzer result JSON to compare the recomputed points with")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=run)


def analyse(bag: str, *, model_name: str | None = None, input: str | None = None, output: str = "position[0]",
            delay_samples: int = 0, online: str | None = None, law: str | None = None,
            delay_s: float = 0.0) -> dict[str, Any]:
    """The recomputed sweep, with model columns when ``model_name`` is given."""
    from torsion.fr.offline import read_bag_signals, recompute
    exc, cmd, st = read_bag_signals(bag, output=output)
    res = recompute(exc, cmd, st, output=output)
    res.update(_units_and_input(bag))
    last = int(np.max(exc["point_index"]))
    if res.get("excitation") != "chirp" and last not in {p["point_index"] for p in res["points"]}:
        sel = np.asarray(exc["point_index"]) == last
        res["unfinished"] = {"point_index": last, "w_rad_s": float(np.asarray(exc["w_rad_s"])[sel][0]),
                             "measured": bool(np.any(np.asarray(exc["measuring"], bool)[sel]))}
    res["missing"] = missing_figures(res)
    pts = res["points"]
    if model_name:
        _model_columns(res, bag, model_name, input, output, law, delay_samples, delay_s)
    if online:
        import json
        on = json.loads(Path(online).read_text())
        ow = np.array([p["w_rad_s"] for p in on["points"]])
        og = np.array([p["gain_db"] for p in on["points"]])
        rw = np.array([p["w_rad_s"] for p in pts])
        rg = np.array([p["gain_db"] for p in pts])
        idx = [int(np.argmin(np.abs(ow - x))) for x in rw]
        match = np.array([abs(ow[i] / x - 1) < 1e-9 for i, x in zip(idx, rw)], bool)
        diff = np.abs(og[idx] - rg)[match] if rw.size else np.array([])
        res["online_comparison"] = {"points_online": int(ow.size), "points_offline": int(rw.size),
                                    "points_compared": int(match.sum()),
                                    "max_gain_difference_db": float(diff.max()) if diff.size else math.nan}
    return res


def _model_columns(res: dict[str, Any], bag: str, model_name: str, input: str | None, output: str, law: str | None,
                   delay_samples: int, delay_s: float) -> None:
    """What the points are compared with: the ZOH plant (open loop), or the predicted closed loop of
    ``law`` (its sampled loop; SMC: linearized in its boundary layer), and the plant for reference
    (torsion.fr.compare.prediction, the live view's too)."""
    from torsion.fr.compare import compare, prediction
    pts, dt, inj = res["points"], res["dt_s"], res["injection"]
    if input is None:
        input = res.get("input") or "torque"       # the bag's Command mode (_units_and_input)
    pr = prediction(model_name, injection=inj, dt_s=dt, input=input, output=output, law=law,
                    delay_samples=delay_samples, delay_s=delay_s)
    if pr.note:
        res["model_note"] = pr.note
    resp_fn, model = pr.response, pr.model
    w = np.array([p["w_rad_s"] for p in pts])
    if resp_fn is not None and pts:
        c = compare(w, [p["gain_db"] for p in pts], [p["phase_deg"] for p in pts], resp_fn(w))
        mp = np.array([p["phase_deg"] for p in pts]) - c["phase_error_deg"]   # model phase on the measured branch
        for p, g, ph, ge, pe in zip(pts, c["model_gain_db"], mp, c["gain_error_db"], c["phase_error_deg"]):
            p.update(model_gain_db=float(g), model_phase_deg=float(ph), gain_error_db=float(ge),
                     phase_error_deg=float(pe))
    res["model"] = {"name": pr.name, "closed_loop": pr.closed_loop, "prediction": pr.how,
                    "input": pr.input, "output": output, "dt_s": dt, "delay_samples": delay_samples,
                    "delay_s": delay_s, "zoh": True, "units": model.params.units}
    if model.params.m == 2:
        res["model"].update(w_ar_rad_s=model.w_ar_rad_s, w_r_rad_s=model.w_r_rad_s,
                            peak_dip=model.peak_dip(output) if output == "position[0]" else None)
    closed = inj != "plant_input"
    res["model"]["without_remedy"] = pr.without_remedy
    res["model_dense"] = _dense(resp_fn, w, pts) if (pts and resp_fn is not None) else None
    res["base_dense"] = _dense(pr.base, w, pts) if (pts and pr.base is not None) else None
    if pr.base is not None and pts:
        for p, g in zip(pts, 20 * np.log10(np.abs(pr.base(w)))):
            p["without_remedy_gain_db"] = float(g)
    res["plant_dense"] = _dense(pr.plant, w, None) if (pts and closed) else None


#: the resolution offline.recompute asks of an extremum (its neighbours within 1 %: a refined sweep)
RESOLVED_WITHIN = 0.01


def missing_figures(res: dict[str, Any], min_prominence_db: float = 3.0) -> dict[str, str]:
    """Why w_ar, w_r or the peak-to-dip are not given: {"w_ar_rad_s": reason, ...} for each one that is nan."""
    from torsion.fr.refine import candidates
    if res["injection"] != "plant_input":
        return {}            # w_ar, w_r are the open loop's; a closed loop is judged against its prediction
    pts = res["points"]
    w = np.array([p["w_rad_s"] for p in pts])
    g = np.array([p["gain_db"] for p in pts])
    tail = "; the sweep did not finish (below)" if res.get("unfinished") else ""
    cand = candidates(w, g, min_prominence_db) if w.size >= 3 else {}
    out = {}
    for key, kind, word in (("w_ar_rad_s", "dip", "anti-resonance dip"), ("w_r_rad_s", "peak", "resonance peak")):
        if math.isfinite(res.get(key, math.nan)):
            continue
        if w.size < 3:
            out[key] = f"not located: {w.size} point(s) recomputed, 3 are needed" + tail
        elif kind not in cand:
            out[key] = (f"not located: no {word} stands out {min_prominence_db:g} dB from the trend of the "
                        f"{w.size} points (dB against log w)" + tail)
        else:
            i = cand[kind]
            out[key] = (f"not resolved: the {word} is near {w[i]:.4g} rad/s ({g[i]:.1f} dB) between points at "
                        f"{w[i - 1]:.4g} and {w[i + 1]:.4g} rad/s, {100 * (w[i + 1] / w[i - 1] - 1):.0f} % apart; "
                        f"refinement (analyzer refine: true) brackets it within {100 * RESOLVED_WITHIN:g} %" + tail)
    if not math.isfinite(res.get("peak_to_dip_db", math.nan)):
        need = [k.split("_rad_s")[0] for k in ("w_r_rad_s", "w_ar_rad_s") if k in out]
        out["peak_to_dip_db"] = f"needs {' and '.join(need)}" if need else "not located"
    return out


#: a point whose per-period estimates agree this well is a measurement of the loop, not of the noise
COHERENT = 0.99


def error_text(pts: list[dict[str, Any]]) -> str:
    """Measured minus predicted: the largest gain and phase errors and where, and (when some points are
    not coherent: a loaded host, a point at a deep dip) the same over the coherent points only."""
    def worst(sel: list[dict[str, Any]]) -> str:
        g = max(sel, key=lambda p: abs(p["gain_error_db"]))
        ph = max(sel, key=lambda p: abs(p["phase_error_deg"]))
        return (f"max |gain error| {abs(g['gain_error_db']):.3f} dB (at {g['w_rad_s']:.4g} rad/s), "
                f"max |phase error| {abs(ph['phase_error_deg']):.2f} deg (at {ph['w_rad_s']:.4g} rad/s)")
    coherent = [p for p in pts if (p.get("coherence") is not None and p["coherence"] >= COHERENT)]
    text = worst(pts)
    if not any(p.get("coherence") is not None for p in pts) or len(coherent) == len(pts):
        return text
    if not coherent:
        return text + f"; no point has coherence >= {COHERENT:g}"
    return (text + f"\n  at the {len(coherent)} of {len(pts)} points with coherence >= {COHERENT:g}: "
            + worst(coherent))


def headline(res: dict[str, Any]) -> str:
    """The summary line: figures where they exist, and why each missing one is missing; for a closed
    loop its gain and phase ranges and how far they are from the predicted closed loop."""
    lossy = [sp for sp in res.get("skipped_points", []) if "cut_short_periods" not in sp]
    n = f"{len(res['points'])} points" + (f" (+{len(lossy)} not recomputed: samples missing from the bag, see "
                                          f"report.md)" if lossy else "")
    if res["injection"] != "plant_input" and res["points"]:
        g = np.array([p["gain_db"] for p in res["points"]])
        ph = np.array([p["phase_deg"] for p in res["points"]])
        text = (f"{n}, {res['injection']} -> {res['output']}: gain {g.min():.3f} .. {g.max():.3f} dB, "
                f"phase {ph.min():.2f} .. {ph.max():.2f} deg")
        m = res.get("model") or {}
        if "gain_error_db" in res["points"][0]:
            text += f"\n  against the predicted closed loop ({m.get('prediction')}): " + error_text(res["points"])
        elif res.get("model_note"):
            text += f"\n  {res['model_note']}"
        if res.get("unfinished"):
            u = res["unfinished"]
            text += (f"\n  the recording ends inside point {u['point_index']} ({u['w_rad_s']:.4g} rad/s): "
                     "the sweep did not finish")
        return text
    miss = res.get("missing", {})
    parts, why = [], []
    for key, name, unit, fmt in (("w_ar_rad_s", "w_ar", "rad/s", "{:.3f}"), ("w_r_rad_s", "w_r", "rad/s", "{:.3f}"),
                                 ("peak_to_dip_db", "peak-to-dip", "dB", "{:.3f}")):
        v = res.get(key, math.nan)
        if math.isfinite(v):
            parts.append(f"{name} = {fmt.format(v)} {unit}")
        else:
            parts.append(f"{name} not given")
            if key != "peak_to_dip_db":
                why.append(f"{name} {miss.get(key, 'not located')}")
    u = res.get("unfinished")
    if u:
        why.append(f"the recording ends inside point {u['point_index']} ({u['w_rad_s']:.4g} rad/s, while "
                   f"{'measuring' if u['measured'] else 'settling'}): the sweep did not finish")
    return f"{n}; " + ", ".join(parts) + "".join(f"\n  {line}" for line in why)


def _units_and_input(bag: str) -> dict[str, Any]:
    """The run's unit system (State.units) and plant input (Command.mode), from their first messages
    (bode.json's ``units`` and ``input``: what torsion fit reads)."""
    from torsion.bag import Bag
    b = Bag(bag)
    topics = {t.lstrip("/"): t for t in b.topics()}
    out = {}
    convs: tuple[tuple[str, str, Callable[[Any], str | None]], ...] = (
        ("state", "units", str), ("command", "mode", lambda v: INPUT_OF_MODE.get(int(v))))
    for name, key, conv in convs:
        first = next(iter(b.messages(topics[name])), None) if name in topics else None
        if first is not None:
            out["units" if key == "units" else "input"] = conv(getattr(first.message, key)) or None
    return out


def _dense(resp_fn: Response, w: np.ndarray, pts: list[dict[str, Any]] | None) -> dict[str, Any] | None:
    from torsion.fr.compare import dense
    if w.size == 0:
        return None
    lo, hi = w.min(), w.max()
    if hi / lo < 3:
        lo, hi = lo / 2, hi * 2
    # the dense phase on the measured branch at the lowest point
    return dense(resp_fn, lo, hi, w, phase_at_deg=(pts[0]["w_rad_s"], pts[0]["model_phase_deg"]) if pts else None)


def write_outputs(res: dict[str, Any], out: Path, title: str = "") -> list[Path]:
    from torsion.plots import Curve, input_unit, save_bode, transfer_unit
    out.mkdir(parents=True, exist_ok=True)
    pts = res["points"]
    m = res.get("model") or {}
    curves = [Curve(np.array([p["w_rad_s"] for p in pts]), np.array([p["gain_db"] for p in pts]),
                    np.array([p["phase_deg"] for p in pts]), "measured (recomputed from the bag)", marker="o", line="")]
    dense = res.get("model_dense")
    if dense is not None:
        curves.append(Curve(dense["w_rad_s"], dense["gain_db"], dense["phase_deg"],
                            f"predicted: {m['prediction']}, {m['name']}, {m['input']} input, dt {res['dt_s']:g} s"
                            + (f", delay {m['delay_samples']} samples" if m.get("delay_samples") else "")
                            + (f" + {m['delay_s'] * 1e3:g} ms" if m.get("delay_s") else "")))
    base = res.get("base_dense")
    if base is not None:
        curves.append(Curve(base["w_rad_s"], base["gain_db"], base["phase_deg"],
                            f"without the remedy (predicted): {m['without_remedy']}", line="--"))
    plant = res.get("plant_dense")
    reference = []
    if plant is not None:
        what = ("without the remedy: " if m.get("without_remedy") == "the open-loop plant" else "")
        reference = [Curve(plant["w_rad_s"], plant["gain_db"], plant["phase_deg"],
                           f"{what}open-loop plant {m['name'].split(' + ')[0]} ({m['input']} input, ZOH)"
                           + ("" if what else ", for reference"))]
    closed = res["injection"] != "plant_input"
    marks = {} if closed else {"w_ar": res["w_ar_rad_s"], "w_r": res["w_r_rad_s"]}
    if not any(math.isfinite(v) for v in marks.values()) and m.get("w_r_rad_s"):
        tag = "plant" if closed else "model"     # not measured: the model plant's, and labelled so
        marks = {f"w_ar ({tag})": m["w_ar_rad_s"], f"w_r ({tag})": m["w_r_rad_s"]}
    in_unit = input_unit(m.get("input", "torque"), m.get("units", ""))
    gain_unit = {"reference": transfer_unit(res["output"], "rad"), "controller_output": "1"
                 }.get(res["injection"], transfer_unit(res["output"], in_unit))
    what = {"plant_input": "open loop", "reference": "closed loop, reference ->",
            "controller_output": "loop gain at the controller output,"}[res["injection"]]
    files = save_bode(out / "bode", curves, title=title or f"{what} {res['output']}", marks=marks,
                      gain_unit=gain_unit, reference=reference,
                      reference_title=("" if not reference else
                                       "without the remedy: the open-loop plant (its own dB axis)"
                                       if m.get("without_remedy") == "the open-loop plant"
                                       else "open-loop plant, for reference (its own dB axis)"),
                      reference_unit=transfer_unit(res["output"], in_unit))
    cols = ["w_rad_s", "gain_db", "phase_deg", "quality_db", "coherence", "thd", "periods", "amplitude"]
    if pts and "model_gain_db" in pts[0]:
        cols += ["model_gain_db", "model_phase_deg", "gain_error_db", "phase_error_deg"]
    with open(out / "bode.csv", "w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(cols)
        for p in pts:
            wr.writerow([p[c] for c in cols])
    doc = {k: v for k, v in res.items() if k not in ("points", "model_dense", "plant_dense", "base_dense")}
    doc["points"] = [{**{k: p[k] for k in cols}, "quality": p["quality_db"]} for p in pts]
    (out / "bode.json").write_text(dump_json(doc))
    files += [out / "bode.csv", out / "bode.json"]
    return files


def summary_markdown(res: dict[str, Any], title: str, bag: str) -> str:
    pts = res["points"]
    lines = [f"# {title or 'Frequency response'}", "",
             f"Bag: `{bag}`; injection `{res['injection']}`, output `{res['output']}`, sample period "
             f"{res['dt_s']:g} s; {len(pts)} points recomputed offline from the raw Excitation/Command/State "
             + ("signals with the analyzer's stamp-based least-squares estimator (timebase stamps: non-uniform "
                "sampling; the period is the median)." if res.get("timebase") == "stamps"
                else "signals with the analyzer's lock-in estimator."), "",
             "| quantity | measured | model |", "|---|---|---|"]
    m = res.get("model") or {}
    pd = (m.get("peak_dip") or {}) if res["injection"] == "plant_input" and not m.get("closed_loop") else {}

    def f(v: Any, fmt: str = "{:.3f}") -> str:
        return fmt.format(v) if isinstance(v, (int, float)) and math.isfinite(v) else "n/a"
    miss = res.get("missing", {})

    def meas(key: str, fmt: str = "{:.3f}") -> str:
        v = res.get(key, math.nan)
        return fmt.format(v) if math.isfinite(v) else ("not resolved (below)" if key in miss else "n/a")
    if res["injection"] == "plant_input":
        lines.append(f"| w_ar (rad/s) | {meas('w_ar_rad_s', '{:.2f}')} "
                     f"| {f(m.get('w_ar_rad_s', math.nan), '{:.2f}')} |")
        lines.append(f"| w_r (rad/s) | {meas('w_r_rad_s', '{:.2f}')} | {f(m.get('w_r_rad_s', math.nan), '{:.2f}')} |")
        lines.append(f"| peak-to-dip (dB) | {meas('peak_to_dip_db')} | {f(pd.get('peak_to_dip_db', math.nan))} "
                     f"(continuous) |")
    elif m.get("w_r_rad_s"):
        lines.append(f"| plant w_ar, w_r (rad/s) | (open-loop figures) | {m['w_ar_rad_s']:.2f}, {m['w_r_rad_s']:.2f} |")
    if pts:
        g = np.array([p["gain_db"] for p in pts])
        ph = np.array([p["phase_deg"] for p in pts])
        lines.append(f"| gain range (dB) | {g.min():.2f} .. {g.max():.2f} | |")
        lines.append(f"| phase range (deg) | {ph.min():.2f} .. {ph.max():.2f} | |")
        lines.append(f"| min quality (dB) / min coherence | {min(p['quality_db'] for p in pts):.1f} / "
                     f"{min(p['coherence'] for p in pts):.6f} | |")
        lines.append(f"| max THD | {max(p['thd'] for p in pts):.2e} | |")
    if pts and "gain_error_db" in pts[0]:
        ge = np.array([abs(p["gain_error_db"]) for p in pts])
        pe = np.array([abs(p["phase_error_deg"]) for p in pts])
        lines += ["", f"Against the predicted response ({m['prediction']}: `{m['name']}`, {m['input']} input, "
                  f"delay {m['delay_samples']} samples"
                  f"{' + ' + format(m.get('delay_s', 0.0) * 1e3, 'g') + ' ms' if m.get('delay_s') else ''}): "
                  f"max |gain error| {ge.max():.4f} dB, max |phase error| {pe.max():.3f} deg."]
    if pts and "without_remedy_gain_db" in pts[0]:
        g = np.array([p["gain_db"] for p in pts])
        b = np.array([p["without_remedy_gain_db"] for p in pts])
        i, j = int(np.argmax(b)), int(np.argmin(g - b))
        lines += ["", f"Without the remedy ({m['without_remedy']}, predicted at the same points): highest gain "
                  f"{b[i]:.2f} dB at {pts[i]['w_rad_s']:.4g} rad/s, where the measured loop has {g[i]:.2f} dB; "
                  f"the remedy's largest reduction: {g[j] - b[j]:+.2f} dB at {pts[j]['w_rad_s']:.4g} rad/s "
                  f"(measured {g[j]:.2f} dB against {b[j]:.2f} dB without it)."]
    elif m.get("without_remedy"):
        lines += ["", f"Without the remedy: {m['without_remedy']}, drawn in its own panel (its own dB axis)."]
    if res.get("model_note"):
        lines += ["", res["model_note"] + "."]
    if res.get("plant_dense") is not None and not res.get("model_note") and not m.get("without_remedy"):
        lines += ["", "The open-loop plant is drawn in its own panel, on its own dB axis, for reference."]
    for key, name in (("w_ar_rad_s", "w_ar"), ("w_r_rad_s", "w_r"), ("peak_to_dip_db", "peak-to-dip")):
        if key in miss:
            lines += ["", f"{name}: {miss[key]}."]
    lossy = [sp for sp in res.get("skipped_points", []) if "cut_short_periods" not in sp]   # cut short: unfinished
    u = res.get("unfinished")
    if lossy:
        lines += ["", f"**{len(lossy)} point(s) not recomputed**: their measurement windows have samples "
                  f"missing from the bag (the recorder fell behind): {lossy}."]
    if u:
        lines += ["", f"**The recording ends inside point {u['point_index']}** ({u['w_rad_s']:.4g} rad/s, while "
                  f"{'measuring' if u['measured'] else 'settling'}): the sweep did not finish (a killed recorder "
                  f"or analyzer; a repaired bag); that point is not recomputed."]
    oc = res.get("online_comparison")
    if oc:
        lines += ["", f"Online analyzer points vs this offline recomputation: {oc['points_online']} online, "
                  f"{oc['points_offline']} recomputed, {oc['points_compared']} at the same frequency: max gain "
                  f"difference {f(oc['max_gain_difference_db'], '{:.2e}')} dB."]
    lines += ["", "Files: `bode.png`, `bode.svg` (plot), `bode.csv`, `bode.json` (table).", ""]
    return "\n".join(lines)


#: what --output may name: the State's per-inertia arrays (index) and its scalars
OUTPUT_RE = re.compile(r"(position|velocity|acceleration)\[(\d+)\]|current|torque")


def check_output(output: str) -> str:
    """--output as a State signal name, or a one-line UsageError saying what is allowed."""
    if OUTPUT_RE.fullmatch(output):
        return output
    base = output.split("[")[0]
    hint = (f": {base} is one value per sample, write '{base}'" if base in ("current", "torque") else
            f": {base} is one value per inertia, write '{base}[i]'" if base in ("position", "velocity", "acceleration")
            else "")
    raise UsageError(f"--output {output!r} is not a State signal{hint}; outputs: position[i], velocity[i], "
                     f"acceleration[i] (i = 0 the actuator), current, torque")


def output_folder(args: Namespace) -> Path:
    """--out (default: the bag's folder), which must be a folder or not exist yet."""
    out = Path(args.out or (args.bag if Path(args.bag).is_dir() else Path(args.bag).parent))
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} is a file, not a folder: give a folder for bode.png, bode.csv, ...")
    return out


def run(args: Namespace) -> int:
    out = output_folder(args)
    check_output(args.output)
    if args.online and not Path(args.online).is_file():
        raise UsageError(f"--online {args.online}: no such file (the analyzer's result JSON, analyzer.json)")
    res = analyse(args.bag, model_name=args.model, input=args.input, output=args.output,
                  delay_samples=args.delay_samples, online=args.online, law=args.law, delay_s=args.delay_s)
    try:
        files = write_outputs(res, out, args.title)
        (out / "report.md").write_text(summary_markdown(res, args.title, args.bag))
    except OSError as err:
        raise UsageError(f"cannot write the results to {out}: {err.strerror or err}") from err
    files.append(out / "report.md")
    summary = {k: v for k, v in res.items() if k not in ("points", "model_dense", "plant_dense", "base_dense")}
    summary["points"] = len(res["points"])
    summary["files"] = [str(f) for f in files]
    if args.json:
        print(dump_json(summary))
    else:
        print(headline(res))
        for f in files:
            print(f"wrote {f}")
    return 0
