"""Robustness maps, summary tables and report.md of a campaign's results table.

* ``maps/<law>.png`` (and .svg): per gain combination one panel of the map metric over the two map
  parameters (``maps.x``, ``maps.y``; default the first two varied): stable members coloured by the
  metric, unstable ones as red crosses, failed ones grey; the stable/unstable boundary is the 0.5
  contour of the share of stable members nearby (a Gaussian-kernel average of the stable (1) /
  unstable (0) indicator, :func:`_stable_share`), so it is only as sharp as the sampling. One varied parameter:
  the metric over it.
* ``summary.csv`` / ``summary.json``: per law and gain combination, members, stable, failed, and for
  each summary figure over the stable members: worst case, 5th, 50th and 95th percentile.
* ``report.md``: the spec in words, the summaries, the maps, the gains stable on every plant, failures.
"""
from __future__ import annotations

import csv
import json
import math
import re
from collections import Counter
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from torsion.campaign.columns import FIGURES, SUMMARY, unit_of

if TYPE_CHECKING:
    from torsion.campaign.spec import LawEntry, Spec


def _unit(spec: Spec, path: str) -> str:
    from torsion.campaign.spec import _UNITS, quantity
    si, oz = _UNITS[quantity(path)]
    return oz if spec.nominal.units == "oz-in" else si


def _gain_cols(spec: Spec, law: Any) -> list[str]:
    return sorted(law.gains)


def _label(combo: dict[str, Any]) -> str:
    return (", ".join(f"{k} {v:g}" if isinstance(v, (int, float)) else f"{k} {v}" for k, v in combo.items())
            or "gains as given")


def _groups(spec: Spec, rows: list[dict[str, Any]]) -> list[tuple[Any, dict[str, Any], list[dict[str, Any]]]]:
    out = []
    for le in spec.laws:
        for combo in le.combinations():
            sel = [r for r in rows if r["law"] == le.name and all(r.get(k) == v for k, v in combo.items())]
            out.append((le, combo, sel))
    return out


def _stats(spec: Spec, rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    stats = []
    for le, combo, sel in _groups(spec, rows):
        ok = [r for r in sel if r["stable"]]
        entry = {"law": le.name, "gains": combo, "members": len(sel), "stable": len(ok),
                 "unstable": sum(1 for r in sel if r["stable"] is False),
                 "failed_unknown": sum(1 for r in sel if r["stable"] is None),
                 "reasons": dict(Counter(r["reason"].split(":")[0] for r in sel if r["reason"])), "figures": {}}
        cmd_unit = next((r["command_unit"] for r in sel if r.get("command_unit")), "")
        for f in SUMMARY:
            # inf is a value (no phase crossover: gain margin inf); percentiles without interpolation
            v = np.array([r[f] for r in ok if r.get(f) is not None and not math.isnan(r[f])], float)
            worse = FIGURES[f][2]
            if v.size == 0:
                entry["figures"][f] = None
                continue
            pct = {f"p{q}": float(np.percentile(v, q, method="nearest")) for q in (5, 50, 95)}
            entry["figures"][f] = {"worst": float(v.max() if worse == "high" else v.min()), **pct, "n": int(v.size),
                                   "unit": cmd_unit if f == "max_abs_command" else unit_of(f)}
        stats.append(entry)
    return stats


def _map(spec: Spec, le: LawEntry, groups: Any, out: Path, metric: str, x: str, y: str | None) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    n = len(groups)
    cols = min(n, 3)
    rws = math.ceil(n / cols)
    fig, axes = plt.subplots(rws, cols, figsize=(max(5.4 * cols, 8.0), 4.4 * rws), squeeze=False, layout="constrained")
    vals = [r[metric] for _, _, sel in groups for r in sel if r["stable"] and r.get(metric) is not None]
    vmin, vmax = (min(vals), max(vals)) if vals else (0.0, 1.0)
    sc = None
    for ax, (_, combo, sel) in zip(axes.flat, groups):
        xs = np.array([r[x] for r in sel], float)
        ys = np.array([r[y] for r in sel], float) if y else np.array([r[metric] if r[metric] is not None
                                                                       else np.nan for r in sel], float)
        st = np.array([r["stable"] is True for r in sel], bool)
        un = np.array([r["stable"] is False for r in sel], bool)
        if not sel:
            ax.text(0.5, 0.5, "no member finished", ha="center", va="center", transform=ax.transAxes)
        unk = ~st & ~un
        mv = np.array([r[metric] if r[metric] is not None else np.nan for r in sel], float)
        good = st & np.isfinite(mv)
        if y:
            if good.any():
                sc = ax.scatter(xs[good], ys[good], c=mv[good], cmap="viridis", vmin=vmin, vmax=vmax, s=22,
                                edgecolors="none", label="stable")
            if (st & ~np.isfinite(mv)).any():
                ax.scatter(xs[st & ~np.isfinite(mv)], ys[st & ~np.isfinite(mv)], facecolors="none",
                           edgecolors="k", s=22, label=f"stable, {metric} n/a")
            if st.any() and un.any() and len(sel) >= 4:
                gx, gy, z = _stable_share(xs, ys, st, un)
                cs = ax.contour(gx, gy, z, levels=[0.5], colors="k", linestyles="--", linewidths=1.4)
                if cs.allsegs and any(len(seg) for seg in cs.allsegs[0]):
                    ax.plot([], [], "k--", label="stable/unstable boundary (estimated)")
            ax.set_ylabel(f"{y} ({_unit(spec, y)})")
        else:
            if good.any():
                ax.plot(xs[good], mv[good], "o-", color="tab:blue", ms=4, label="stable")
            if un.any():
                ax.plot(xs[un], np.zeros(un.sum()) if not np.isfinite(mv[un]).any() else mv[un], "x",
                        color="tab:red", ms=8, label="unstable (figure n/a: at 0)")
            ax.set_ylabel(f"{metric} ({unit_of(metric)})")
            if xs.size and xs.min() > 0 and xs.max() / xs.min() > 20:
                ax.set_xscale("log")
        if y and un.any():
            ax.scatter(xs[un], ys[un], marker="x", color="tab:red", s=30, label="unstable")
        if unk.any():
            ax.scatter(xs[unk], ys[unk] if y else np.zeros(unk.sum()), marker="s", color="0.6", s=18,
                       label="failed (see reason)")
        ax.axvline(_nominal(spec, x), color="0.5", lw=0.8, ls=":")
        if y:
            ax.axhline(_nominal(spec, y), color="0.5", lw=0.8, ls=":")
        ax.set_xlabel(f"{x} ({_unit(spec, x)})")
        ax.set_title(f"{_label(combo)}: {int(st.sum())}/{len(sel)} stable", fontsize=9)
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, loc="best")
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    if y and sc is not None:
        fig.colorbar(sc, ax=axes.ravel().tolist(), label=f"{metric} ({unit_of(metric)})")
    import textwrap
    fig.suptitle(textwrap.fill(f"{spec.name}: {le.name} ({le.law}, dt {le.dt_s:g} s), {metric} over "
                               f"{x}{' and ' + y if y else ''} (dotted: nominal)", 60 * max(cols, 2) // 2 + 40),
                 fontsize=10)
    path = out / "maps" / f"{re.sub(r'[^A-Za-z0-9_.-]', '_', le.name)}.png"
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    fig.savefig(path.with_suffix(".svg"))
    plt.close(fig)
    return path


def _stable_share(xs: np.ndarray, ys: np.ndarray, st: np.ndarray, un: np.ndarray,
                  n: int = 150) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The share of stable members near each point of a grid: a Gaussian-kernel average of the
    stable (1) / unstable (0) indicator on axes scaled to [0, 1], bandwidth 1.2 / sqrt(members)
    (about the members' spacing); masked farther than two bandwidths from every member. Its 0.5
    contour is the boundary estimate: only as sharp as the sampling."""
    known = st | un
    x, y, v = xs[known], ys[known], st[known].astype(float)
    sx, sy = (x.max() - x.min()) or 1.0, (y.max() - y.min()) or 1.0
    gx, gy = np.meshgrid(np.linspace(xs.min(), xs.max(), n), np.linspace(ys.min(), ys.max(), n))
    h = 1.2 / math.sqrt(x.size)
    d2 = (((gx[..., None] - x) / sx) ** 2 + ((gy[..., None] - y) / sy) ** 2) / h ** 2
    w = np.exp(-0.5 * d2)
    z = (w * v).sum(-1) / np.maximum(w.sum(-1), 1e-300)
    z[d2.min(-1) > 4.0] = np.nan
    return gx, gy, z


def _nominal(spec: Spec, path: str) -> float:
    from torsion import params as params_mod
    from torsion.campaign.spec import get_path
    v = get_path(params_mod.to_mapping(spec.nominal), path)
    return float("nan") if v is None else float(v)


def _fmt(v: Any, nd: int = 3) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):  # noqa: SIM102
        return "n/a" if v is None or math.isnan(v) else ("inf" if v > 0 else "-inf")
    return f"{v:.{nd}g}"


def write_pictures(spec: Spec, table: Any, out: Path, *, wall_s: float, members_run: int,
                   workers: int) -> dict[str, Any]:
    rows = table.to_pylist()
    stats = _stats(spec, rows)
    (out / "summary.json").write_text(json.dumps(stats, indent=2, default=float))
    with open(out / "summary.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["law", "gains", "members", "stable", "figure", "unit", "worst", "p5", "p50", "p95"])
        for s in stats:
            for f, v in s["figures"].items():
                w.writerow([s["law"], _label(s["gains"]), s["members"], s["stable"], f, unit_of(f)]
                           + ([v["worst"], v["p5"], v["p50"], v["p95"]] if v else ["", "", "", ""]))
    maps = []
    metric = spec.maps.get("metric", "tr_mag_change_db")
    if spec.varied:
        x = spec.maps.get("x", spec.varied[0])
        y = spec.maps.get("y", next((p for p in spec.varied if p != x), None))
        groups = _groups(spec, rows)
        for le in spec.laws:
            g = [t for t in groups if t[0] is le]
            if any(t[2] for t in g):
                maps.append(_map(spec, le, g, out, metric, x, y))
    (out / "report.md").write_text(_markdown(spec, rows, stats, maps, out, wall_s, members_run, workers))
    return {"maps": [str(p) for p in maps], "report": str(out / "report.md")}


def _markdown(spec: Spec, rows: Any, stats: Any, maps: Any, out: Path, wall_s: float, members_run: int,
              workers: int) -> str:
    planned = sum(len(le.combinations()) for le in spec.laws) * len(spec.plants())
    L = [f"# Campaign {spec.name}", "",
         f"Nominal plant `{spec.nominal.name}` ({spec.nominal.units}); {len(rows)} members finished of "
         f"{planned} planned; this run computed {members_run} in "
         f"{wall_s:.0f} s on {workers} workers. Results: `results.parquet` (one row per member).", ""]
    if spec.distributions:
        L += ["## Uncertain parameters", "", "| parameter | distribution | unit |", "|---|---|---|"]
        for d in spec.distributions:
            desc = {"uniform": "uniform [{0:g}, {1:g}]", "normal": "normal mean {0:g}, std {1:g}"}.get(
                d.kind, "grid " + ", ".join(f"{v:g}" for v in d.numbers)).format(*d.numbers[:2])
            L.append(f"| `{d.path}` | {desc} | {d.unit} |")
        L += ["", f"Seed {spec.seed}, {spec.samples} draws per grid point." if spec.seed is not None else "", ""]
    f = spec.figures
    L += ["## Figures", "",
          f"Closed-loop TR figures: {f.method} (auto: the exact sampled-loop response for linear laws, a "
          f"stepped-sine sweep for the others), open loop {f.open_loop}, {f.points} band points plus 40 within "
          f"+-7 % of each of w_ar and w_r; step {f.step_amplitude_rad:g} rad. Definitions: torsion.figures "
          "and docs/campaign.md. Summaries are over the stable members; worst = max for TR changes, "
          "settling, overshoot and command, min for margins.", ""]
    for s in stats:
        L += [f"### {s['law']}: {_label(s['gains'])}", "",
              f"{s['members']} members: {s['stable']} stable, {s['unstable']} unstable, "
              f"{s['failed_unknown']} failed otherwise"
              + (f" (reasons: {', '.join(f'{k} {v}' for k, v in s['reasons'].items())})" if s["reasons"] else "")
              + ".", "", "| figure | unit | worst | p5 | p50 | p95 |", "|---|---|---|---|---|---|"]
        for name, v in s["figures"].items():
            cells = " | ".join(_fmt(v[k]) for k in ("worst", "p5", "p50", "p95")) if v else "n/a | n/a | n/a | n/a"
            L.append(f"| {name} | {v['unit'] if v else unit_of(name)} | " + cells + " |")
        L.append("")
    n_plants = len(spec.plants())
    L += ["## Gains stable on every plant", "", f"(of the {n_plants} plants; a gain whose members have not all "
          "finished is listed as pending)", ""]
    for le in spec.laws:
        mine = [s for s in stats if s["law"] == le.name]
        ok = [s for s in mine if s["members"] == n_plants and s["stable"] == n_plants]
        pending = [s for s in mine if 0 < s["members"] < n_plants and s["stable"] == s["members"]]
        L.append(f"- {le.name}: " + ("; ".join(_label(s["gains"]) for s in ok) if ok else "none of the gains tried")
                 + ("".join(f"; pending: {_label(s['gains'])} ({s['members']} of {n_plants} finished, all stable)"
                            for s in pending)))
    L.append("")
    if maps:
        L += ["## Robustness maps", ""] + [f"![{p.stem}]({p.relative_to(out)})" for p in maps] + [""]
    bad = [r for r in rows if r["reason"]]
    if bad:
        L += ["## Failed members (first 20)", "", "| member | law | reason |", "|---|---|---|"]
        L += [f"| {r['member']} | {r['law']} | {r['reason']} |" for r in bad[:20]] + [""]
    return "\n".join(L)
