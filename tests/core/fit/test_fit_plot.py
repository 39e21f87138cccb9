"""fit.png read back as an engineer reads it: the gain axis in dB re 1 rad/(N m), decades and the 2x/5x
frequencies labelled, phase ticks on the 45-deg grid, the fitted w_ar / w_r named in the legend, the
legend below the panels and no text on the data, no absolute path anywhere in the figure."""
from __future__ import annotations

import numpy as np
import pytest
from synth import SETS, synthetic

from torsion import plots
from torsion.fit import Space, fit
from torsion.fit.report import plot


@pytest.fixture(scope="module")
def fit_figure(tmp_path_factory):
    mapping, band, dt = SETS["servo-si"]
    truth, data = synthetic(mapping, band, dt, seed=1)
    res = fit(data, Space(2), units=truth.units)
    figs = []
    mp = pytest.MonkeyPatch()
    mp.setattr(plots.plt, "close", figs.append)          # keep the figure plot() would close
    path = plot(res, tmp_path_factory.mktemp("fit") / "fit.png")
    mp.undo()
    fig = figs[0]
    fig.canvas.draw()
    yield fig, path, res
    plots.plt.close(fig)


def _labels(ax, which="x"):
    axis = ax.xaxis if which == "x" else ax.yaxis
    lo, hi = ax.get_xlim() if which == "x" else ax.get_ylim()
    return [(t.get_loc(), t.label1.get_text()) for t in axis.get_major_ticks()
            if lo <= t.get_loc() <= hi and t.label1.get_visible() and t.label1.get_text()]


def test_png_written(fit_figure):
    _, path, _ = fit_figure
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_gain_axis_unit_and_labelled_ticks(fit_figure):
    fig, _, _ = fit_figure
    ag, ap = fig.axes[0], fig.axes[1]
    assert ag.get_ylabel() == "gain (dB re 1 rad/(N m))"
    assert {"2", "5", "10", "20", "50", "100", "200", "500", "1000"} <= {t for _, t in _labels(fig.axes[2])}
    locs = [loc for loc, _ in _labels(ap, "y")]
    assert len(locs) >= 4 and np.allclose(np.diff(locs), 45.0)


def test_legend_below_the_panels_names_the_fitted_frequencies(fit_figure):
    fig, _, res = fit_figure
    r = fig.canvas.get_renderer()
    assert all(ax.get_legend() is None for ax in fig.axes)          # no legend inside a panel
    assert len(fig.legends) == 1
    leg = fig.legends[0]
    texts = [t.get_text() for t in leg.get_texts()]
    assert any(t == f"fitted w_ar: {res.antiresonances_rad_s[0]:.2f} rad/s" for t in texts), texts
    assert any(t.startswith("fitted w_r: ") for t in texts), texts
    box = leg.get_window_extent(r)
    assert not any(box.overlaps(ax.get_window_extent(r)) for ax in fig.axes)
    # no text placed inside a panel (a note on the data): only titles and tick labels there
    assert all(not ax.texts for ax in fig.axes)


def test_no_absolute_path_in_the_figure(fit_figure):
    fig, _, _ = fit_figure
    texts = [t.get_text() for leg in fig.legends for t in leg.get_texts()]
    texts += [ax.get_title() for ax in fig.axes]
    assert texts and not any("/" in t.replace("rad/s", "").replace("rad/(", "") for t in texts), texts
