"""The compiled sample loop (torsion.kernel) gives the numbers of the sample-by-sample path.

Every law (p/PD, notch, lowpass, re, re_digital with and without its observer, smc, modal, the
SMC's small-signal form) on every input mode it drives (torque, voltage, duty), with and
without an input delay and a drive lag, at every injection point (plant input, reference,
controller output), and the analyzer's weak loop: a short stepped-sine sweep through
``simulate_sweep`` compiled and with ``compiled=False`` (the same law functions and plant step
in the interpreter, sample by sample, as a node runs them) must give the same result, the same
abort reason when a guard trips, and the same recorded command and output to 1e-12 of the
signal's largest magnitude; a step response through ``torsion.laws.simulate`` likewise.

The tolerance is relative to the largest |value| of a signal (a sample near a zero crossing has
no relative precision of its own). In practice the two agree to the bit: the interpreter runs the
same functions on Python floats, in the same order, and numba compiles them without fastmath.
"""
from __future__ import annotations

import dataclasses
import math
import subprocess
import sys

import numpy as np
import pytest

from torsion import params as params_mod
from torsion.fr import SweepPlan, gains_for
from torsion.fr.simulate import simulate_sweep
from torsion.laws.base import Reference
from torsion.laws.config import build_law
from torsion.laws.simulate import simulate
from torsion.model import ChainModel

REL = 1e-12


def _plant(delay_s: float = 0.0, drive_pole: float = 0.0) -> params_mod.DriveParams:
    p = params_mod.load("lofaro2008")
    if drive_pole:
        p = p.with_motor(dataclasses.replace(p.motor, drive_pole_rad_s=drive_pole))
    return p.replace(delay_s=delay_s) if delay_s else p


# (name, config, plant input, period s, delay s, drive pole rad/s)
CASES = [
    ("p-torque", {"law": "p", "kp": 0.3, "kd": 0.01}, "torque", 1e-3, 0.0, 0.0),
    ("p-torque-delay", {"law": "p", "kp": 0.3, "kd": 0.01}, "torque", 1e-3, 1.5e-3, 0.0),
    ("p-voltage", {"law": "p", "kp": 2.0, "kd": 0.05, "mode": "voltage"}, "voltage", 1e-3, 0.0, 0.0),
    ("p-duty-lag-delay", {"law": "p", "kp": 0.1, "kd": 0.002, "mode": "duty"}, "duty", 1e-3, 4e-4, 3000.0),
    ("notch-torque", {"law": "notch", "kp": 0.3, "kd": 0.01}, "torque", 1e-3, 0.0, 0.0),
    ("lowpass-torque-delay", {"law": "lowpass", "kp": 0.3, "kd": 0.01}, "torque", 1e-3, 2e-3, 0.0),
    ("re-voltage", {"law": "re"}, "voltage", 2e-6, 0.0, 0.0),
    ("re_digital-voltage", {"law": "re_digital", "observer": "off"}, "voltage", 1e-4, 0.0, 0.0),
    ("re_digital-observer", {"law": "re_digital", "observer": "on"}, "voltage", 1e-4, 0.0, 0.0),
    ("re_digital-duty-delay", {"law": "re_digital", "observer": "on", "mode": "duty", "delay_s": 1.5e-4},
     "duty", 1e-4, 1.5e-4, 0.0),
    ("smc-torque", {"law": "smc"}, "torque", 1e-4, 0.0, 0.0),
    ("smc-torque-delay", {"law": "smc", "lam": 10000.0}, "torque", 1e-4, 1e-4, 0.0),
    ("modal-torque", {"law": "modal", "gamma": [-100.0, -40000.0], "decay_1_s": 5.0}, "torque", 1e-3, 0.0, 0.0),
]


def _law(cfg):
    return build_law({"params": "lofaro2008", **cfg})


def _plan(dt, injection, w):
    per = 2 * math.pi / w
    return SweepPlan(dt_s=dt, frequencies_rad_s=(w,), amplitude=0.01, injection=injection, refine=False,
                     settle_s=min(2 * per, 600 * dt), settle_periods=1.0, measure_periods=2, settle_tol=0.0,
                     output_limit=50.0, max_settle_s=1.0)


def _same(a, b, what):
    assert a.shape == b.shape, what
    scale = max(float(np.max(np.abs(b))) if b.size else 0.0, 1e-300)
    assert float(np.max(np.abs(a - b))) <= REL * scale if a.size else True, what


def _compare(model, plan, **kw):
    c, rc = simulate_sweep(model, plan, record=True, **kw)
    if "controller" in kw:
        kw["controller"].reset()
    r, rr = simulate_sweep(model, plan, record=True, compiled=False, **kw)
    assert (c.status, c.reason) == (r.status, r.reason)
    assert len(c.points) == len(r.points)
    for pc, pr in zip(c.points, r.points):
        assert abs(pc.estimate.response - pr.estimate.response) <= REL * abs(pr.estimate.response)
        assert pc.spec.settle_samples == pr.spec.settle_samples
    for name in ("k", "excitation", "command", "output", "point_index", "measuring", "w_rad_s"):
        _same(np.asarray(getattr(rc, name), float), np.asarray(getattr(rr, name), float), name)
    return c


@pytest.mark.parametrize("injection", ["plant_input", "reference", "controller_output"])
@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_sweep_compiled_equals_sample_by_sample(case, injection):
    name, cfg, inp, dt, delay, pole = case
    model = ChainModel(_plant(delay, pole), inp)
    law = _law(cfg)
    w = min(150.0, 0.05 * math.pi / dt)
    _compare(model, _plan(dt, injection, w), controller=law)


@pytest.mark.parametrize("inp,delay", [("torque", 0.0), ("voltage", 2.5e-3), ("duty", 0.0)])
def test_weak_loop_sweep_compiled_equals_sample_by_sample(inp, delay):
    p = _plant(delay)
    model = ChainModel(p, inp)
    plan = SweepPlan(dt_s=1e-3, frequencies_rad_s=(60.0, 140.0), amplitude=0.05, refine=False, settle_s=0.3,
                     settle_tol=1e-3, measure_periods=3, max_settle_s=2.0)
    res = _compare(model, plan, loop=gains_for(p, 20.0, input=inp))
    assert res.status == "complete"


def test_guards_trip_at_the_same_sample_with_the_same_reason():
    """An unstable P loop (negative gain) diverges: the divergence guard, then the output limit with a
    low limit; both paths stop at the same sample with the same words."""
    model = ChainModel(_plant(), "torque")
    plan = SweepPlan(dt_s=1e-3, frequencies_rad_s=(50.0,), amplitude=0.01, injection="reference", refine=False,
                     settle_s=2.0, settle_tol=0.0, divergence_growth=3.0)
    res = _compare(model, plan, controller=_law({"law": "p", "kp": -0.3}))
    assert res.status == "aborted" and "diverging" in res.reason
    plan = dataclasses.replace(plan, output_limit=0.02, divergence_growth=1e9)
    res = _compare(model, plan, controller=_law({"law": "p", "kp": -0.3}))
    assert res.status == "aborted" and "output_limit" in res.reason
    plan = SweepPlan(dt_s=1e-3, frequencies_rad_s=(50.0,), amplitude=0.5, refine=False, settle_s=0.2,
                     command_limit=0.4)
    res = _compare(model, plan, loop=gains_for(_plant(), 20.0))
    assert res.status == "aborted" and "command_limit" in res.reason


def test_adaptive_settling_decides_the_same():
    """SMC at 1e-4 s with adaptive settling: the settled test runs on the same samples both ways."""
    model = ChainModel(_plant(), "torque")
    plan = SweepPlan(dt_s=1e-4, frequencies_rad_s=(150.0, 300.0), amplitude=0.01, injection="reference",
                     refine=False, settle_s=0.02, settle_periods=2.0, measure_periods=3, settle_tol=1e-3,
                     max_settle_s=0.5, output_limit=100.0)
    res = _compare(model, plan, controller=_law({"law": "smc"}))
    assert res.status == "complete"
    assert any(p.spec.settle_samples > 200 for p in res.points)   # settling was extended


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_step_response_compiled_equals_sample_by_sample(case):
    name, cfg, inp, dt, delay, pole = case
    model = ChainModel(_plant(delay, pole), inp)
    law = _law(cfg)
    steps = 3000 if dt >= 1e-4 else 20000

    def ref(t):
        return Reference(0.05 if t > 5 * dt else 0.0, 0.0, 0.0)
    a = simulate(model, law, dt, steps, ref)
    law.reset()
    b = simulate(model, law, dt, steps, ref, compiled=False)
    for k in ("t_s", "position", "velocity", "command", "reference"):
        _same(a[k], b[k], k)


def test_smc_diagnostics_come_from_the_array_the_kernel_writes():
    law = _law({"law": "smc"})
    model = ChainModel(_plant(), "torque")
    simulate(model, law, 1e-4, 500, lambda t: Reference(0.01, 0.0, 0.0))
    d = law.diagnostics
    assert set(d) == {"s", "phi_eff", "u_hat", "Q", "error_rad"}
    assert d["phi_eff"] >= law.phi and d == dict(zip(law.DIAGNOSTICS, law.diag.tolist()))


def test_importing_the_core_compiles_nothing():
    """import torsion, torsion.laws, torsion.fr (what a node imports) does not import numba."""
    code = ("import sys, torsion, torsion.laws, torsion.fr, torsion.sim, torsion.laws.supervisor; "
            "print('numba' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
