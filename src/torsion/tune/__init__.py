"""Robust tuning over a plant set (``torsion tune``), ROS-free.

- :mod:`loops`: one linear law's campaign figures on many plants, cheap to ask again;
- :mod:`space`: the gains a law kind varies, as a bounded vector;
- :mod:`search`: the worst-case tuning (scipy's differential evolution over a growing subset);
- :mod:`report`: what it writes (the design file, tune.json, report.md, tune.png).

:func:`starting_design` is today's design of each kind on the nominal plant (the rule of ``torsion
design notch --pd``; PD by the same rule without the notch; the shipped low-pass), the one a tuning
starts from and is compared with.
"""
from __future__ import annotations

from typing import Any

from torsion.model import ChainModel
from torsion.params import DriveParams


def starting_design(kind: str, nominal: DriveParams, params_ref: str, *, mode: str, dt_s: float,
                    crossover_rad_s: float = 0.0, phase_margin_deg: float = 45.0) -> dict[str, Any]:
    """Today's design of ``kind`` for the nominal plant, as a controller config (build_law keys):
    PD (+ notch at the nominal w_r, +-4 %) with ``phase_margin_deg`` at ``crossover_rad_s``
    (default w_ar/4 of the nominal set, as ``torsion design notch``); low-pass: the shipped config's
    gains (kp 0.3, kd 0.05, corner 120 rad/s, order 4)."""
    mdl = ChainModel(nominal, mode)
    wc = crossover_rad_s or mdl.w_ar_rad_s / 4
    if kind == "notch":
        from torsion.laws.notch import design_notch
        n = design_notch(mdl, dt_s, crossover_rad_s=wc, phase_margin_deg=phase_margin_deg, velocity=True)
        return {"law": "notch", "params": params_ref, "mode": mode, "period_s": float(dt_s), "kp": n.kp,
                "kd": n.kd, "notch_w_rad_s": n.w0_rad_s, "notch_width": n.width, "notch_depth": n.depth}
    if kind == "pd":
        from torsion.laws.p import design_pd
        p = design_pd(mdl, dt_s, crossover_rad_s=wc, phase_margin_deg=phase_margin_deg)
        return {"law": "p", "params": params_ref, "mode": mode, "kp": p.kp, "kd": p.kd}
    return {"law": "lowpass", "params": params_ref, "mode": mode, "kp": 0.3, "kd": 0.05, "cutoff_w_rad_s": 120.0,
            "order": 4}
