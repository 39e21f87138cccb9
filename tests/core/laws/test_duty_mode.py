"""Duty-cycle output (the rig's MVP 2001 is driven open loop in PWM duty)."""
import numpy as np

from torsion import params
from torsion.laws.base import Measurement, Reference
from torsion.laws.closed_loop import sampled_loop
from torsion.laws.config import build_law
from torsion.model import ChainModel


def test_p_law_in_duty_mode_closes_the_duty_driven_loop():
    law = build_law({"law": "p", "kp": 0.05, "kd": 0.001, "mode": "duty"})
    assert law.mode == "duty"
    mdl = ChainModel(params.load("lofaro2008"), "duty")
    cl = sampled_loop(mdl, law, 0.007)       # the thesis' 7 ms RS-232 loop
    assert cl.stable and np.max(np.abs(cl.poles_z)) < 1.0, "kp 0.05 duty/rad with kd 0.001 is stable at 7 ms"
    # duty law output for a 1 rad error is kp (duty per rad)
    u = law.step(Measurement.of([0.0, 0.0], [0.0, 0.0]), Reference(position=1.0), 0.007)
    assert abs(u - 0.05) < 1e-12
