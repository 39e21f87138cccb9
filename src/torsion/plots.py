"""Bode plots for engineers (matplotlib, Agg backend).

    from torsion.plots import Curve, save_bode
    save_bode("out/bode", [Curve(w, g, p, "measured", marker="o", line=""), Curve(wm, gm, pm, "model")],
              title="lofaro2008 th_a/T", marks={"w_ar": 129.1, "w_r": 201.44},
              gain_unit="rad/(oz-in)")
    # writes out/bode.png and out/bode.svg

What the figure guarantees (tests/core/test_plots.py reads it back):

* the gain axis says its unit: ``gain (dB re 1 <unit>)``, the unit of the
  transfer function (output unit per input unit, e.g. rad/(oz-in));
* the frequency axis labels every decade and the 2x and 5x ticks between
  (20, 50, 100, 200, ...), rad/s; on an axis narrower than 1.2 decades every
  integer multiple (70, 80, 90, 100, 200, 300);
* phase ticks every 45 deg, or at a divisor of 45 (15, 5, 1 deg) when the
  phase spans less than three 45-deg steps, so a small closed-loop phase
  excursion is readable;
* the gain axis is scaled to its own curves (at least 1 dB tall), so a
  +-0.3 dB closed-loop feature is visible;
* the marks (w_ar, w_r) are dotted lines labelled above the plot area, in
  rows so that no two labels overlap; the legend is below the plot area:
  neither sits on data;
* ``reference`` curves (e.g. the open-loop plant beside a closed-loop run)
  go in a separate panel with their own dB axis and unit, never on the
  closed loop's axis.
"""
from __future__ import annotations

import dataclasses
import math
import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import matplotlib.ticker as mticker  # noqa: E402
import numpy as np  # noqa: E402
from numpy.typing import ArrayLike  # noqa: E402

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from matplotlib.transforms import Bbox


#: the smallest gain-axis span, dB: flat curves are not blown up into noise
MIN_GAIN_SPAN_DB = 1.0
PHASE_STEPS_DEG = (45.0, 15.0, 5.0, 1.0)
#: legend entries are wrapped to this many characters (the figure is 8 in wide)
LEGEND_WIDTH = 110


@dataclasses.dataclass
class Curve:
    w_rad_s: np.ndarray
    gain_db: np.ndarray
    phase_deg: np.ndarray
    label: str
    marker: str = ""
    line: str = "-"


def frequency_axis(ax: Axes, decades: float = 2.0) -> None:
    """Log axis in rad/s with the decades and the 2x, 5x ticks between labelled as plain numbers
    (every integer multiple when the axis spans less than 1.2 decades, so a narrow band has labels)."""
    ax.set_xscale("log")
    major = (1.0, 2.0, 5.0) if decades >= 1.2 else tuple(float(k) for k in range(1, 10))
    ax.xaxis.set_major_locator(mticker.LogLocator(base=10.0, subs=major))
    ax.xaxis.set_minor_locator(mticker.LogLocator(base=10.0, subs=tuple(float(k) for k in range(1, 10)
                                                                        if float(k) not in major)))
    ax.xaxis.set_major_formatter(mticker.FuncFormatter(lambda v, _: f"{v:g}"))
    ax.xaxis.set_minor_formatter(mticker.NullFormatter())


def phase_step_deg(lo: float, hi: float) -> float:
    """45 deg, or the largest divisor of 45 in PHASE_STEPS_DEG giving at least 3 ticks over [lo, hi]."""
    span = max(hi - lo, 1e-9)
    for step in PHASE_STEPS_DEG:
        if span / step >= 3.0:
            return step
    return PHASE_STEPS_DEG[-1]


def _finite(values: ArrayLike) -> np.ndarray:
    v = np.asarray(values, float)
    out: np.ndarray = v[np.isfinite(v)]
    return out


def _scale_gain(ax: Axes, curves: Sequence[Curve]) -> None:
    g = np.concatenate([_finite(c.gain_db) for c in curves]) if curves else np.array([])
    if g.size == 0:
        return
    lo, hi = float(g.min()), float(g.max())
    pad = max(0.06 * (hi - lo), 0.5 * max(0.0, MIN_GAIN_SPAN_DB - (hi - lo)))
    ax.set_ylim(lo - pad, hi + pad)


def _scale_phase(ax: Axes, curves: Sequence[Curve]) -> None:
    phase_axis(ax, np.concatenate([_finite(c.phase_deg) for c in curves]) if curves else np.array([]))


def phase_axis(ax: Axes, values: ArrayLike) -> None:
    """Scale a phase axis (deg) to ``values`` and put its ticks on the 45-deg grid (see phase_step_deg)."""
    p = _finite(values)
    if p.size == 0:
        return
    lo, hi = float(p.min()), float(p.max())
    step = phase_step_deg(lo, hi)
    pad = max(0.06 * (hi - lo), 0.5 * step)
    ax.set_ylim(lo - pad, hi + pad)
    ax.yaxis.set_major_locator(mticker.MultipleLocator(step))


def _plot(ax: Axes, c: Curve, values: ArrayLike, color: Any) -> None:
    w = np.asarray(c.w_rad_s, float)
    order = np.argsort(w)
    ax.plot(w[order], np.asarray(values, float)[order], label=c.label, marker=c.marker or None,
            linestyle=c.line or "none", markersize=3.5, linewidth=1.2, color=color)


def _mark_labels(fig: Figure, ax: Axes, marks: Mapping[str, float]) -> list[Any]:
    """Dotted lines' labels above the top axes, each in the first row where it overlaps no other."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]  # the Agg canvas has one
    placed: list[tuple[int, Bbox]] = []
    texts = []
    for name, w in sorted(((n, w) for n, w in marks.items() if w is not None and math.isfinite(w)),
                          key=lambda t: t[1]):
        for row in range(len(marks) + 1):
            t = ax.annotate(f"{name} {w:.4g}", xy=(w, 1.0), xycoords=("data", "axes fraction"),
                            xytext=(0, 3 + 11 * row), textcoords="offset points", ha="center", va="bottom",
                            fontsize=8, color="0.25", annotation_clip=False)
            bb = t.get_window_extent(renderer).expanded(1.08, 1.0)
            if all(r != row or not bb.overlaps(o) for r, o in placed):
                placed.append((row, bb))
                texts.append(t)
                break
            t.remove()
    return texts


def bode_figure(curves: Sequence[Curve], *, title: str = "", marks: Mapping[str, float] | None = None,
                gain_unit: str = "", reference: Sequence[Curve] = (), reference_title: str = "",
                reference_unit: str = "") -> Figure:
    """Gain and phase panels against w (rad/s, log), and a third panel for ``reference`` curves if any."""
    n_ax = 3 if reference else 2
    fig, axes = plt.subplots(n_ax, 1, sharex=True, figsize=(8, 8.4 if reference else 6.6),
                             height_ratios=[1.0, 0.8, 0.6][:n_ax], layout="constrained")
    ax_g, ax_p = axes[0], axes[1]
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, c in enumerate(curves):
        _plot(ax_g, c, c.gain_db, colors[i % len(colors)])
        _plot(ax_p, c, c.phase_deg, colors[i % len(colors)])
    for j, c in enumerate(reference):
        _plot(axes[2], c, c.gain_db, colors[(len(curves) + j) % len(colors)])
    _scale_gain(ax_g, curves)
    _scale_phase(ax_p, curves)
    ax_g.set_ylabel(f"gain (dB re 1 {gain_unit})" if gain_unit else "gain (dB)")
    ax_p.set_ylabel("phase (deg)")
    if reference:
        ax_r = axes[2]
        _scale_gain(ax_r, reference)
        ax_r.set_ylabel(f"gain (dB re 1 {reference_unit})" if reference_unit else "gain (dB)")
        if reference_title:
            ax_r.set_title(reference_title, fontsize=9, loc="left")
    w_all = np.concatenate([_finite(c.w_rad_s) for c in (*curves, *reference)] or [np.array([1.0, 10.0])])
    w_all = w_all[w_all > 0]
    decades = math.log10(w_all.max() / w_all.min()) if w_all.size else 2.0
    for ax in axes:
        frequency_axis(ax, decades)
        ax.grid(True, which="major", alpha=0.35)
        ax.grid(True, which="minor", alpha=0.12)
        for w in (marks or {}).values():
            if w is not None and math.isfinite(w):
                ax.axvline(w, color="0.4", linestyle=":", linewidth=1)
    axes[-1].set_xlabel("frequency w (rad/s)")
    handles, labels = [], []
    for ax in (ax_g, *axes[2:]):          # the phase panel repeats the gain panel's curves
        h, lab = ax.get_legend_handles_labels()
        handles += h
        labels += [textwrap.fill(x, LEGEND_WIDTH, subsequent_indent="    ") for x in lab]
    if labels:
        fig.legend(handles, labels, loc="outside lower center", fontsize=8, ncols=1, frameon=False)
    rows = _mark_labels(fig, ax_g, marks or {})
    n_rows = 1 + max([int(round((t.xyann[1] - 3) / 11)) for t in rows], default=-1)
    if title:
        ax_g.set_title(title, fontsize=10, pad=6 + 11 * n_rows)
    return fig


def save_bode(stem: str | Path, curves: Sequence[Curve], *, title: str = "",
              marks: Mapping[str, float] | None = None, gain_unit: str = "", reference: Sequence[Curve] = (),
              reference_title: str = "", reference_unit: str = "") -> list[Path]:
    """Write ``<stem>.png`` and ``<stem>.svg`` (see :func:`bode_figure`); returns the paths."""
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    fig = bode_figure(curves, title=title, marks=marks, gain_unit=gain_unit, reference=reference,
                      reference_title=reference_title, reference_unit=reference_unit)
    out = [stem.with_suffix(".png"), stem.with_suffix(".svg")]
    fig.savefig(out[0], dpi=120)
    fig.savefig(out[1])
    plt.close(fig)
    return out


def input_unit(input: str, units: str | None) -> str:
    """Unit of a plant input: torque in the parameter set's system (oz-in or N m), V, or duty (1 = 100 %)."""
    return {"torque": "oz-in" if units == "oz-in" else "N m", "voltage": "V", "duty": "duty"}.get(input, input)


def transfer_unit(output: str, input_unit: str) -> str:
    """The unit of output/input for a gain axis: e.g. ("position[0]", "oz-in") -> "rad/(oz-in)"."""
    base = output.split("[")[0]
    out = {"position": "rad", "velocity": "rad/s", "acceleration": "rad/s^2", "current": "A"}.get(base, base)
    if input_unit in ("", "1"):
        return out
    if input_unit == out:
        return f"{out}/{input_unit}"
    return f"{out}/({input_unit})" if any(ch in input_unit for ch in " -/*^") else f"{out}/{input_unit}"


__all__ = ["Curve", "bode_figure", "save_bode", "transfer_unit", "input_unit", "phase_step_deg", "frequency_axis",
           "phase_axis"]
