"""torsion.figures: the shared per-loop figures (report rows and campaign members)."""
from __future__ import annotations

import numpy as np
import pytest

from torsion import figures as F
from torsion.laws import build_law
from torsion.params import load


@pytest.mark.parametrize("delay_s", [0.0, 1.5e-3])
def test_exact_step_equals_the_lockstep_loop(delay_s):
    """The strided closed-form step response is the sample-by-sample lockstep loop (torsion.laws.simulate),
    also with an input delay (the sampled loop's delayed-command states: its own output and command rows)."""
    import dataclasses

    from torsion.laws.base import Reference
    from torsion.laws.simulate import simulate
    from torsion.model import ChainModel
    p = dataclasses.replace(load("lofaro2008"), delay_s=delay_s)
    law = build_law({"law": "notch", "kp": 0.3, "kd": 0.01})
    r = F._step_linear(p, law, 1e-3, 0.1, "position[0]", max_duration_s=6.0, head=1500)
    k = np.rint(r["t_s"] / 1e-3).astype(int)
    assert k[-1] >= 5999 and np.any(np.diff(k) > 1)            # the strided tail is exercised
    law.reset()
    sim = simulate(ChainModel(p), law, 1e-3, int(k[-1]) + 1, lambda _t: Reference(position=0.1))
    y, u = sim["position"][k, 0], sim["command"][k]
    assert np.max(np.abs(r["y"] - y)) <= 1e-9 * np.max(np.abs(y))
    assert np.max(np.abs(r["u"] - u)) <= 1e-9 * np.max(np.abs(u))
    s = F.step_figures(p, law, 1e-3, amplitude=0.1, max_duration_s=30.0)
    assert 0 < s["settling_time_s"] < s["step_duration_s"]
    assert s["max_abs_command"] == pytest.approx(np.max(np.abs(u)), rel=1e-9)   # the step's first command


def test_swept_and_analytic_tr_figures_agree():
    """The stepped-sine estimate of a linear loop measures its exact sampled response, once each
    point settles over ~5 time constants of the loop's slowest pole (1.1 s here: the P+D rigid-body
    mode); with the default 0.2 s its leakage moved the TR change by 0.11 dB."""
    p = load("lofaro2008")
    law = build_law({"law": "notch", "kp": 0.3, "kd": 0.01})
    ol = F.open_loop_figures(p, "analytic")
    a = F.tr_figures(F.analytic_response(p, law, 1e-3), ol, 25)
    s = F.tr_figures(F.swept_response(p, law, 1e-3, F.SweepSettings(settle_s=6.0)), ol, 25)
    assert s["measured_points"] > 100
    assert s["tr_mag_change_db"] == pytest.approx(a["tr_mag_change_db"], abs=0.1)
    assert s["tr_phase_change_deg"] == pytest.approx(a["tr_phase_change_deg"], abs=1.0)
    assert s["closed_loop_slope_order"] == a["closed_loop_slope_order"]
