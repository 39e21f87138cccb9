"""Plant simulation core: the command gate and the held-input stepping."""
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from torsion import params
from torsion.errors import ParameterError
from torsion.model import ChainModel
from torsion.sim import CommandGate, PlantSim


def test_gate_accepts_applies_and_counts():
    g = CommandGate("torque", limit=0.5)
    assert g.check(0, 0.25, 3, 3).value == 0.25
    v = g.check(0, 2.0, 3, 3)
    assert v.accepted and v.value == 0.5 and "saturated" in v.reason and g.counters.saturated == 1
    v = g.check(0, -2.0, 3, 3)
    assert v.value == -0.5 and g.counters.saturated == 2


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_gate_non_finite_is_rejected_and_zero_applied(value):
    g = CommandGate("torque")
    v = g.check(0, value, 7, 7)
    assert not v.accepted and v.value == 0.0 and v.advance and "non-finite" in v.reason
    assert g.counters.rejected == 1


def test_gate_wrong_index_and_mode():
    g = CommandGate("voltage")
    v = g.check(1, 1.0, 9, 7)
    assert not v.advance and "future sample 9" in v.reason and g.counters.rejected == 1
    v = g.check(1, 1.0, 5, 7)
    assert not v.advance and "stale" in v.reason and g.counters.stale == 1
    v = g.check(0, 1.0, 7, 7)
    assert not v.advance and "plant input is voltage" in v.reason and g.counters.rejected == 2


def test_gate_duty_is_limited_to_one():
    g = CommandGate("duty")
    assert g.check(2, 1.5, 0, 0).value == 1.0
    with pytest.raises(ParameterError, match="command_limit"):
        CommandGate("torque", limit=-1.0)


def test_plant_sim_matches_zoh_and_substeps():
    mdl = ChainModel(params.load("lofaro2008"))
    sim = PlantSim(mdl, 1e-3, 1e-4)
    assert sim.n_sub == 10
    sub = sim.substates(0.01)
    sim.step(0.01)
    assert_allclose(sub[-1], sim.x, rtol=1e-10, atol=1e-15)     # 10 ZOH sub-steps == one ZOH step
    y = sim.split(sim.outputs())
    # acceleration output = J^-1 (T - C w - K th) with the held torque
    J, C, K = mdl.J, mdl.Cmat, mdl.K
    m = 2
    acc = np.linalg.solve(J, np.array([0.01, 0.0]) - C @ sim.x[m:] - K @ sim.x[:m])
    assert_allclose(y["acceleration"], acc, rtol=1e-12)
    assert y["torque"] == 0.01 and math.isnan(y["current"])
    assert sim.k == 1 and sim.t_ns == 1_000_000


def test_plant_sim_rejects_bad_steps():
    mdl = ChainModel(params.load("lofaro2008"))
    with pytest.raises(ParameterError, match="must divide"):
        PlantSim(mdl, 1e-3, 3e-4)
    with pytest.raises(ParameterError, match="control_period_s"):
        PlantSim(mdl, 0.0)
