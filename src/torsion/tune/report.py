"""What ``torsion tune`` writes into its folder:

- ``<kind>_tuned.yaml``: the tuned controller (a ``<law>_controller`` section, as ``torsion design``
  writes: for a run file's ``controller.config``, ``torsion sweep --controller`` or the node's
  --params-file); ``<kind>_start.yaml``: the starting design, the same way;
- ``tune.json``: the keys of :func:`summary`;
- ``report.md``: worst-case and median figures, tuned against the starting design, on the same plants;
  the binding plant and constraint; the trade-off;
- ``tune.png``: the trade-off (worst-case and median TR magnitude change against the required phase
  margin) and, per plant, the TR magnitude change of both designs.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from torsion.tune.loops import Figures
from torsion.tune.search import CONSTRAINTS, Outcome, Requirements

_FIG = ("tr_mag_change_db", "tr_phase_change_deg", "gain_margin_db", "phase_margin_deg", "bandwidth_rad_s",
        "max_abs_command", "max_abs_pole_z")
_UNIT = {"tr_mag_change_db": "dB", "tr_phase_change_deg": "deg", "gain_margin_db": "dB", "phase_margin_deg": "deg",
         "bandwidth_rad_s": "rad/s", "max_abs_command": "command unit", "max_abs_pole_z": ""}
#: which way is worse, for the worst case
_WORSE_HIGH = {"tr_mag_change_db", "tr_phase_change_deg", "max_abs_command", "max_abs_pole_z"}


def stats(figs: Sequence[Figures]) -> dict[str, dict[str, float | None]]:
    out: dict[str, dict[str, float | None]] = {}
    for k in _FIG:
        v = np.array([getattr(f, k) for f in figs], float)
        fin = v[np.isfinite(v)]
        worst = (float(np.max(v)) if k in _WORSE_HIGH else float(np.min(v))) if v.size else math.nan
        out[k] = {"worst": _num(worst), "median": _num(float(np.median(fin))) if fin.size else None}
    return out


def _num(v: float) -> float | None:
    return v if math.isfinite(v) else None


def binding(figs: Sequence[Figures], req: Requirements) -> dict[str, Any]:
    """The plant the worst TR figure is on, and the tightest constraint (smallest slack) and its plant."""
    tr = [f.tr_mag_change_db for f in figs]
    sl = req.slacks(figs)
    active = [c for c, name in enumerate(CONSTRAINTS) if not (name == "command_limit" and req.command_limit <= 0)
              and not (name == "bandwidth" and req.min_bandwidth_rad_s <= 0)]
    sub = sl[:, active]
    i, j = np.unravel_index(int(np.argmin(sub)), sub.shape)
    return {"worst_tr_plant": int(np.argmax(tr)), "constraint": CONSTRAINTS[active[j]], "constraint_plant": int(i),
            "slack": float(sub[i, j])}


def summary(kind: str, start: dict[str, Any], start_figs: Sequence[Figures], out: Outcome, req: Requirements,
            plants: dict[str, Any], tradeoff: list[dict[str, Any]], files: dict[str, str]) -> dict[str, Any]:
    return {
        "kind": kind, "feasible": out.feasible, "requirements": {
            "gain_margin_db": req.gain_margin_db, "phase_margin_deg": req.phase_margin_deg,
            "command_limit": req.command_limit or None, "min_bandwidth_rad_s": req.min_bandwidth_rad_s or None},
        "plants": plants, "tuned": out.config, "start": start,
        "tuned_figures": stats(out.figures), "start_figures": stats(start_figs),
        "start_feasible": bool(np.all(req.slacks(start_figs) >= 0)),
        "worst_tr_change_db": _num(max(f.tr_mag_change_db for f in out.figures) -
                                   max(f.tr_mag_change_db for f in start_figs)),
        "binding": binding(out.figures, req), "rounds": out.rounds, "evaluations": out.evaluations,
        "subset": out.active, "wall_s": out.wall_s, "optimizer_message": out.message,
        "tradeoff": tradeoff, "files": files,
        "per_plant": [{"tuned": _row(a), "start": _row(b)} for a, b in zip(out.figures, start_figs)],
    }


def _row(f: Figures) -> dict[str, float | None]:
    return {k: _num(float(getattr(f, k))) for k in _FIG}


def _fmt(v: float | None, unit: str = "") -> str:
    return "n/a" if v is None else f"{v:.4g}{(' ' + unit) if unit else ''}"


def report_md(s: dict[str, Any]) -> str:
    r, b = s["requirements"], s["binding"]
    lines = [f"# torsion tune {s['kind']}: {s['plants']['count']} plants ({s['plants']['source']})", "",
             f"Requirements on every plant: sampled loop stable, gain margin >= {r['gain_margin_db']:g} dB, "
             f"phase margin >= {r['phase_margin_deg']:g} deg, "
             + (f"|command| of a {s['plants']['step_amplitude_rad']:g} rad reference step <= {r['command_limit']:g}, "
                if r["command_limit"] else "command not limited, ")
             + (f"-3 dB bandwidth r -> th_a >= {r['min_bandwidth_rad_s']:.4g} rad/s."
                if r["min_bandwidth_rad_s"] else "bandwidth not constrained."),
             "", f"Tuned: **{'meets them on every plant' if s['feasible'] else 'does NOT meet them on every plant'}**; "
             f"the starting design {'meets' if s['start_feasible'] else 'does not meet'} them. "
             f"Worst-case TR magnitude change {_fmt(s['worst_tr_change_db'], 'dB')} against the starting design's.",
             "", "| figure | tuned worst | tuned median | start worst | start median |", "|---|---|---|---|---|"]
    for k in _FIG:
        t, st = s["tuned_figures"][k], s["start_figures"][k]
        lines.append(f"| {k} ({_UNIT[k] or '-'}) | {_fmt(t['worst'])} | {_fmt(t['median'])} | {_fmt(st['worst'])} | "
                     f"{_fmt(st['median'])} |")
    lines += ["", f"Binding: the worst TR figure is on plant {b['worst_tr_plant']}; the tightest constraint is "
              f"{b['constraint']} on plant {b['constraint_plant']} (slack {b['slack']:.3g}; margins in dB/deg, "
              f"the bandwidth in log10 of its ratio, stability in 1 - max |z|).", "",
              "Tuned gains: " + ", ".join(f"{k} {v:.6g}" for k, v in s["tuned"].items() if isinstance(v, float)),
              "Start gains: " + ", ".join(f"{k} {v:.6g}" for k, v in s["start"].items() if isinstance(v, float)), "",
              f"Search: scipy differential_evolution, {s['evaluations']} evaluations in {s['rounds']} round(s), "
              f"worst case over a subset of {len(s['subset'])} plants, checked on all; {s['wall_s']:.1f} s.", ""]
    if s["tradeoff"]:
        lines += ["| required phase margin (deg) | worst TR (dB) | median TR (dB) | meets all |", "|---|---|---|---|"]
        lines += [f"| {t['phase_margin_deg']:g} | {_fmt(t['worst_tr_db'])} | {_fmt(t['median_tr_db'])} | "
                  f"{'yes' if t['feasible'] else 'no'} |" for t in s["tradeoff"]]
    return "\n".join(lines) + "\n"


def figure(s: dict[str, Any], path: Path) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2))
    tt = [t for t in s["tradeoff"] if t["worst_tr_db"] is not None]
    if tt:
        pm = [t["phase_margin_deg"] for t in tt]
        a1.plot(pm, [t["worst_tr_db"] for t in tt], "o-", color="C0", label="tuned: worst case")
        a1.plot(pm, [t["median_tr_db"] for t in tt], "s--", color="C0", alpha=0.6, label="tuned: median")
        for t in tt:
            if not t["feasible"]:
                a1.annotate("misses a requirement", (t["phase_margin_deg"], t["worst_tr_db"]), fontsize=8)
    st = s["start_figures"]
    a1.axhline(st["tr_mag_change_db"]["worst"] or np.nan, color="C3", ls=":", label="start design: worst case")
    a1.axhline(st["tr_mag_change_db"]["median"] or np.nan, color="C3", ls="-.", alpha=0.6,
               label="start design: median")
    a1.set_xlabel("required phase margin (deg), on every plant")
    a1.set_ylabel("TR magnitude change (dB)")
    a1.set_title("trade-off")
    a1.grid(True, alpha=0.3)
    a1.legend(fontsize=8)
    tr_t = np.sort([p["tuned"]["tr_mag_change_db"] or np.nan for p in s["per_plant"]])
    tr_s = np.sort([p["start"]["tr_mag_change_db"] if p["start"]["tr_mag_change_db"] is not None else np.inf
                    for p in s["per_plant"]])
    frac = np.arange(1, tr_t.size + 1) / tr_t.size
    a2.step(tr_t, frac, where="post", color="C0", label="tuned")
    a2.step(tr_s, frac, where="post", color="C3", label="start design")
    a2.set_xlabel("TR magnitude change (dB)")
    a2.set_ylabel("fraction of plants at or below")
    a2.set_title(f"{s['plants']['count']} plants ({s['plants']['source']})", fontsize=9)
    a2.grid(True, alpha=0.3)
    a2.legend(fontsize=8)
    fig.suptitle(f"torsion tune {s['kind']}: gain margin >= {s['requirements']['gain_margin_db']:g} dB on every plant")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
