"""Bode figures read back before saving: units on the gain axis, labelled decade and 2x/5x frequency
ticks, phase ticks on the 45-deg grid, marks' labels and the legend off the data and off each other, a
closed loop on its own scale against its prediction with the open loop in a separate panel, and no
absolute paths in legends."""
from __future__ import annotations

import numpy as np
import pytest

from torsion import plots
from torsion.model import ChainModel
from torsion.params import load


def _labels(ax, which="x"):
    axis = ax.xaxis if which == "x" else ax.yaxis
    lo, hi = ax.get_xlim() if which == "x" else ax.get_ylim()
    return [(t.get_loc(), t.label1.get_text()) for t in axis.get_major_ticks()
            if lo <= t.get_loc() <= hi and t.label1.get_visible() and t.label1.get_text()]


def _renderer(fig):
    fig.canvas.draw()
    return fig.canvas.get_renderer()


@pytest.fixture(scope="module")
def open_loop_fig():
    m = ChainModel(load("lofaro2008"))
    w = np.geomspace(20, 1000, 400)
    g = m.frequency_response(w)
    c = plots.Curve(w, 20 * np.log10(np.abs(g)), np.degrees(np.unwrap(np.angle(g))) - 360, "model")
    meas = plots.Curve(w[::20], c.gain_db[::20], c.phase_deg[::20], "measured", marker="o", line="")
    fig = plots.bode_figure([meas, c], title="lofaro2008 open loop th_a/T", marks={"w_ar": 129.1, "w_r": 201.44},
                            gain_unit=plots.transfer_unit("position[0]", "oz-in"))
    yield fig
    plots.plt.close(fig)


def test_gain_axis_has_the_transfer_functions_unit(open_loop_fig):
    assert open_loop_fig.axes[0].get_ylabel() == "gain (dB re 1 rad/(oz-in))"
    assert open_loop_fig.axes[1].get_ylabel() == "phase (deg)"
    assert open_loop_fig.axes[1].get_xlabel() == "frequency w (rad/s)"


def test_decades_and_2x_5x_ticks_are_labelled(open_loop_fig):
    _renderer(open_loop_fig)
    got = {txt for _, txt in _labels(open_loop_fig.axes[1])}
    assert {"20", "50", "100", "200", "500", "1000"} <= got, got


def test_phase_ticks_every_45_deg(open_loop_fig):
    _renderer(open_loop_fig)
    locs = [loc for loc, _ in _labels(open_loop_fig.axes[1], "y")]
    assert len(locs) >= 4 and np.allclose(np.diff(locs), 45.0)


def test_marks_and_legend_sit_off_the_data_and_off_each_other(open_loop_fig):
    fig = open_loop_fig
    r = _renderer(fig)
    axes_boxes = [ax.get_window_extent(r) for ax in fig.axes]
    marks = [t for t in fig.axes[0].texts if t.get_text().startswith(("w_ar", "w_r"))]
    assert [t.get_text() for t in marks] == ["w_ar 129.1", "w_r 201.4"]
    boxes = [t.get_window_extent(r) for t in marks]
    assert not boxes[0].overlaps(boxes[1])
    title = fig.axes[0].title.get_window_extent(r)
    for b in boxes:
        assert not any(b.overlaps(a) for a in axes_boxes)          # above the plot area, not on data
        assert not b.overlaps(title)
    leg = fig.legends[0].get_window_extent(r)
    assert not any(leg.overlaps(a) for a in axes_boxes)


def test_close_marks_are_staggered_not_overlapping():
    w = np.geomspace(1000, 2000, 50)
    c = plots.Curve(w, np.zeros_like(w), np.zeros_like(w), "flat")
    fig = plots.bode_figure([c], marks={"w_ar": 1546.4, "w_r": 1554.1}, title="ratio 0.01")
    r = _renderer(fig)
    boxes = [t.get_window_extent(r) for t in fig.axes[0].texts]
    assert len(boxes) == 2 and not boxes[0].overlaps(boxes[1])
    assert not any(b.overlaps(fig.axes[0].title.get_window_extent(r)) for b in boxes)
    plots.plt.close(fig)


def test_closed_loop_gets_its_own_scale_and_the_open_loop_its_own_panel():
    """A +-0.3 dB closed-loop feature fills its axis; the plant is in a third panel with its unit."""
    w = np.geomspace(20, 1000, 300)
    g = -0.3 * np.exp(-np.log(w / 141.0) ** 2 / 0.01)
    ph = 3.0 * np.exp(-np.log(w / 141.0) ** 2 / 0.01)
    m = ChainModel(load("lofaro2008"))
    ol = m.frequency_response(w)
    fig = plots.bode_figure([plots.Curve(w, g, ph, "measured", "o", ""), plots.Curve(w, g, ph, "predicted")],
                            gain_unit=plots.transfer_unit("position[0]", "rad"),
                            reference=[plots.Curve(w, 20 * np.log10(np.abs(ol)), np.angle(ol), "plant")],
                            reference_unit=plots.transfer_unit("position[0]", "oz-in"),
                            reference_title="open-loop plant, for reference")
    _renderer(fig)
    lo, hi = fig.axes[0].get_ylim()
    assert hi - lo <= 1.2 and 0.3 / (hi - lo) > 0.25                # the feature is a quarter of the axis
    assert fig.axes[0].get_ylabel() == "gain (dB re 1 rad/rad)"
    assert len(fig.axes) == 3 and fig.axes[2].get_ylabel() == "gain (dB re 1 rad/(oz-in))"
    rlo, rhi = fig.axes[2].get_ylim()
    assert rhi - rlo > 50                                           # the plant is not on the closed loop's axis
    step = np.diff([loc for loc, _ in _labels(fig.axes[1], "y")])
    assert np.allclose(step, step[0]) and 45.0 % step[0] == 0       # a divisor of 45 for a small phase range
    plots.plt.close(fig)


def test_torsion_bode_closed_loop_png(tmp_path, monkeypatch):
    """torsion bode on a closed-loop (reference) bag with --law: measured against the predicted sampled
    closed loop, the plant in its own panel, no absolute path in any legend, the PNG written."""
    from torsion.cli.bode import analyse, write_outputs
    from torsion.fr import SweepPlan
    from torsion.fr.offline import write_recording_bag
    from torsion.fr.simulate import simulate_sweep
    from torsion.laws import build_law, read_node_yaml
    from torsion_testing import ROOT
    cfg_file = ROOT / "torsion_control" / "config" / "p.yaml"
    law = build_law(read_node_yaml(cfg_file))
    plan = SweepPlan(dt_s=1e-3, frequencies_rad_s=(30.0, 120.0, 210.0), amplitude=0.01, settle_s=0.3,
                     refine=False, injection="reference")
    _, rec = simulate_sweep(ChainModel(load("lofaro2008")), plan, controller=law, record=True)
    bag = tmp_path / "p_closed"
    write_recording_bag(rec, bag, dt_s=1e-3, injection="reference")
    res = analyse(str(bag), model_name="lofaro2008", law=str(cfg_file))
    assert max(abs(p["gain_error_db"]) for p in res["points"]) < 0.05   # the PD's r' is in the prediction
    figs = []
    monkeypatch.setattr(plots.plt, "close", figs.append)
    files = write_outputs(res, tmp_path / "out")
    fig = figs[0]
    texts = [t.get_text() for leg in fig.legends for t in leg.get_texts()]
    assert any(t.startswith("measured") for t in texts)
    assert any(t.startswith("predicted: sampled closed loop") and "(p.yaml)" in t for t in texts), texts
    assert not any(str(tmp_path) in t or str(ROOT) in t or " /" in t for t in texts), texts
    assert len(fig.axes) == 3 and "rad/rad" in fig.axes[0].get_ylabel()
    png = tmp_path / "out" / "bode.png"
    assert png in files and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    monkeypatch.undo()
    plots.plt.close(fig)
