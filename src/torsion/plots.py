"""Bode plots (matplotlib, Agg backend): gain and phase against frequency, units on the axes.

    from torsion.plots import Curve, save_bode
    save_bode("out/bode", [Curve(w, g, p, "measured", marker="o"), Curve(wm, gm, pm, "model", line="-")],
              title="lofaro2008 th_a/T", marks={"w_ar": 129.1, "w_r": 201.44})
    # writes out/bode.png and out/bode.svg
"""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Mapping, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


@dataclasses.dataclass
class Curve:
    w_rad_s: np.ndarray
    gain_db: np.ndarray
    phase_deg: np.ndarray
    label: str
    marker: str = ""
    line: str = "-"


def bode_figure(curves: Sequence[Curve], *, title: str = "", marks: Mapping[str, float] | None = None):
    """A two-panel Bode figure (gain dB, phase deg vs w rad/s, log axis)."""
    fig, (ax_g, ax_p) = plt.subplots(2, 1, sharex=True, figsize=(8, 6.5), constrained_layout=True)
    for c in curves:
        w = np.asarray(c.w_rad_s, float)
        order = np.argsort(w)
        kw = dict(label=c.label, marker=c.marker or None, linestyle=c.line or "none", markersize=3.5, linewidth=1.2)
        ax_g.semilogx(w[order], np.asarray(c.gain_db, float)[order], **kw)
        ax_p.semilogx(w[order], np.asarray(c.phase_deg, float)[order], **kw)
    for i, (name, w) in enumerate((marks or {}).items()):
        if w is None or not math.isfinite(w):
            continue
        for ax in (ax_g, ax_p):
            ax.axvline(w, color="0.4", linestyle=":", linewidth=1)
        ax_g.annotate(f"{name} = {w:.2f} rad/s", xy=(w, 1.0), xycoords=("data", "axes fraction"),
                      xytext=(3, -12 - 11 * i), textcoords="offset points", fontsize=8, rotation=0, color="0.25")
    ax_g.set_ylabel("gain (dB)")
    ax_p.set_ylabel("phase (deg)")
    ax_p.set_xlabel("frequency w (rad/s)")
    for ax in (ax_g, ax_p):
        ax.grid(True, which="both", alpha=0.3)
    if len(curves) > 1 or curves and curves[0].label:
        ax_g.legend(fontsize=8, loc="best")
    if title:
        ax_g.set_title(title, fontsize=10)
    return fig


def save_bode(stem: str | Path, curves: Sequence[Curve], *, title: str = "",
              marks: Mapping[str, float] | None = None) -> list[Path]:
    """Write ``<stem>.png`` and ``<stem>.svg``; returns the paths."""
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    fig = bode_figure(curves, title=title, marks=marks)
    out = [stem.with_suffix(".png"), stem.with_suffix(".svg")]
    fig.savefig(out[0], dpi=120)
    fig.savefig(out[1])
    plt.close(fig)
    return out


__all__ = ["Curve", "bode_figure", "save_bode"]
