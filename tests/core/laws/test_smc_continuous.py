"""Eq. 56 as written (sign()), in continuous time: the event-located exact solution is the limit
of the literal law simulated with ever smaller steps, and halving its event grid moves nothing."""
import math

import numpy as np
import pytest

from torsion import params as params_mod
from torsion.fr import SweepPlan
from torsion.fr.continuous import sweep_continuous
from torsion.laws.smc import SMCLaw
from torsion.laws.smc_continuous import ContinuousSMC
from torsion.model import ChainModel


def _setup(ratio):
    p = params_mod.load(f"lofaro2008-jl{round(ratio * 0.0023, 9):g}")
    return ChainModel(p, "torque"), SMCLaw(p.inertias[0], sum(p.inertias), 0.3, 30000.0)


def _literal(model, law, w, a, h, dt, n):
    """Eq. 56 evaluated every h (sign() as written, held over h), plant exact ZOH: th_a every dt."""
    d = model.discretize(h)
    x = np.zeros(model.n_states)
    per = int(round(dt / h))
    out = np.empty(n)
    for j in range(n * per):
        t = j * h
        if j % per == 0:
            out[j // per] = x[0]
        xd, vd, ad = a * math.sin(w * t), a * w * math.cos(w * t), -a * w * w * math.sin(w * t)
        e, ev = x[0] - xd, x[2] - vd
        s = ev + law.lam * e
        uh = law.j_hat * (ad + law.r_ave * x[2] - law.lam * ev)
        q = law.j_hat * law.beta * (law.eta + law.r_x * abs(x[2])) + (law.beta - 1.0) * abs(uh)
        x = d.Ad @ x + d.Bd * (uh - q * math.copysign(1.0, s))
    return out


def test_the_exact_solution_is_the_limit_of_the_literal_law():
    """Near TR (129 rad/s, ratio 1.435, where the switches are frequent), 0.05 s from rest: the
    literal law's error against the event solution halves with its step (first order: a relay
    sampled at h switches up to h late) and is a few 1e-7 rad at h = 0.5 us."""
    model, law = _setup(1.435)
    dt, n, w, a = 1e-4, 500, 129.0, 0.01
    sim = ContinuousSMC(model, law, dt, substeps=8)
    sim.start_point(w, a)
    exact = np.empty(n)
    for k in range(n):
        exact[k] = sim.theta_a
        sim.advance()
    assert sim.events > 5
    err = [float(np.max(np.abs(_literal(model, law, w, a, h, dt, n) - exact))) for h in (1e-6, 5e-7)]
    print(f"events {sim.events}; max |literal - exact|: h 1 us {err[0]:.3g} rad, h 0.5 us {err[1]:.3g} rad")
    assert 1.6 < err[0] / err[1] < 2.5
    assert err[1] < 1e-4 * a


def test_halving_the_event_grid_moves_nothing():
    model, law = _setup(1.435)
    plan = SweepPlan(dt_s=1e-4, frequencies_rad_s=(129.0, 201.0), amplitude=0.01, injection="reference",
                     refine=False, settle_periods=2.0, settle_s=0.02, measure_periods=3, max_settle_s=1.0)
    got = []
    for sub in (4, 8):
        res, sim = sweep_continuous(model, law, plan, substeps=sub)
        assert res.status == "complete", res.reason
        got.append(np.array([(p.gain_db, p.phase_deg) for p in res.points]))
    print("substeps 4 vs 8:", got[0].tolist(), got[1].tolist())
    assert np.max(np.abs(got[0][:, 0] - got[1][:, 0])) < 1e-3
    assert np.max(np.abs(got[0][:, 1] - got[1][:, 1])) < 1e-2


def test_it_slides_and_tracks_where_the_sliding_condition_holds():
    """A light load (ratio 0.01): the apparent inertia stays inside [J_a, J_a + J_L] and the
    solution slides on s = 0 most of the time; tracking is then exact to 1e-3 dB."""
    model, law = _setup(0.01)
    plan = SweepPlan(dt_s=1e-4, frequencies_rad_s=(20.0,), amplitude=0.01, injection="reference", refine=False,
                     settle_periods=2.0, settle_s=0.02, measure_periods=3)
    res, sim = sweep_continuous(model, law, plan, substeps=4)
    assert res.status == "complete"
    assert sim.slide_time_s / sim.time_s > 0.5
    assert abs(res.points[0].gain_db) < 1e-3 and abs(res.points[0].phase_deg) < 1e-2


def test_refuses_what_it_cannot_solve():
    from torsion.errors import LawError
    p = params_mod.load("lofaro2008")
    with pytest.raises(LawError, match="torque"):
        ContinuousSMC(ChainModel(p, "voltage"), SMCLaw(0.0023, 0.0056), 1e-4)
