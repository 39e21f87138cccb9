"""Plant simulation core: the command gate and the held-input stepping."""
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from torsion import params
from torsion.errors import ParameterError
from torsion.gate import CommandGate
from torsion.model import ChainModel
from torsion.sim import PlantSim


def test_gate_accepts_applies_and_counts():
    g = CommandGate("torque", limit=0.5)
    assert g.check(0, 0.25, 3, (3, 3)).value == 0.25 and g.check(0, 0.25, 3, (3, 3)).kind == ""
    v = g.check(0, 2.0, 3, (3, 3))
    assert v.accepted and v.value == 0.5 and "saturated" in v.reason and g.counters.saturated == 1
    assert v.kind == "saturated"
    v = g.check(0, -2.0, 3, (3, 3))
    assert v.value == -0.5 and g.counters.saturated == 2


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_gate_non_finite_is_rejected_and_zero_applied(value):
    g = CommandGate("torque")
    v = g.check(0, value, 7, (7, 7))
    assert not v.accepted and v.value == 0.0 and v.advance and "non-finite" in v.reason and v.kind == "non-finite"
    assert g.counters.rejected == 1


def test_gate_wrong_index_and_mode():
    g = CommandGate("voltage")
    v = g.check(1, 1.0, 9, (7, 7))
    assert not v.advance and "future sample 9" in v.reason and g.counters.rejected == 1 and v.kind == "future"
    v = g.check(1, 1.0, 5, (7, 7))
    assert not v.advance and "stale" in v.reason and g.counters.stale == 1 and v.kind == "stale"
    v = g.check(0, 1.0, 7, (7, 7))
    assert not v.advance and "plant input is voltage" in v.reason and g.counters.rejected == 2 and v.kind == "mode"


def test_gate_window_of_samples():
    """The rig's policy: any sample from the last fault (3) to the latest published (6) is answered."""
    g = CommandGate("duty", 0.5)
    assert [g.check(2, 0.1, i, (3, 6)).kind for i in (2, 3, 6, 7)] == ["stale", "", "", "future"]
    assert "expected samples 3..6" in g.check(2, 0.1, 9, (3, 6)).reason
    assert g.check(2, 0.1, -(2**63), None).accepted          # no window: any index
    c = g.counters
    assert (c.accepted, c.rejected, c.stale, c.commands) == (3, 2, 1, 6)


def test_gate_duty_is_limited_to_one():
    g = CommandGate("duty")
    assert g.check(2, 1.5, 0, (0, 0)).value == 1.0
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
    # the one number check (torsion.checks.number): a float literal is the number, anything else one line
    assert PlantSim(mdl, "1e-3").T == 1e-3
    with pytest.raises(ParameterError, match=r"^parameter 'control_period_s' must be finite, got nan$"):
        PlantSim(mdl, float("nan"))
    with pytest.raises(ParameterError, match=r"^parameter 'command_limit' must be a number, got 'high'$"):
        CommandGate("torque", limit="high")


def test_measurement_is_c_x_plus_d_u_with_the_held_input():
    """One measurement for every caller: positions and velocities of the state, accelerations and torque
    with the input held over the last step, the terminal voltage applied (duty x supply)."""
    p = params.load("lofaro2008")
    sim = PlantSim(ChainModel(p, "duty"), 1e-3)
    sim.step(0.5)
    meas = sim.measurement()
    y = sim.model.C @ sim.x + sim.model.D[:, 0] * 0.5
    assert_allclose(np.concatenate([meas.position, meas.velocity, meas.acceleration]), y[:6], rtol=0, atol=0)
    assert meas.current == y[6] and meas.current > 0 and meas.torque == y[7]
    assert meas.voltage == 0.5 * p.motor.supply_voltage
    tq = PlantSim(ChainModel(p, "torque"), 1e-3)
    tq.step(0.01)
    m = tq.measurement()
    assert math.isnan(m.current) and math.isnan(m.voltage) and m.torque == 0.01
    assert m.acceleration[0] == pytest.approx(tq.split(tq.outputs())["acceleration"][0], rel=0, abs=0)


def sum_in_order(row, x):
    acc = 0.0
    for a, b in zip(row.tolist(), x.tolist()):
        acc += a * b
    return acc


def test_disabled_plant_has_an_open_bridge_and_coasts():
    """Disabled: no input reaches the chain and the motor current is held at zero; the mechanics
    coast from where they are (the rig emulator's drive while not enabled)."""
    p = params.load("lofaro2008")
    model = ChainModel(p, "duty")
    sim = PlantSim(model, 1e-4)
    sim.hold(1.0)
    sim.advance(200)                       # spin up
    x0 = sim.x.copy()
    sim.hold(1.0, enabled=False)
    assert sim.u == 0.0 and not sim.enabled
    sim.advance(1)
    Ad = model.discretize(1e-4).Ad
    # Ad x0 summed in index order (the plant's ZOH step, torsion.sim.plant.zoh_step), bit for bit
    want = np.array([sum_in_order(Ad[i], x0) for i in range(x0.size)])
    want[2 * p.m:] = 0.0
    assert_allclose(sim.x, want, rtol=0, atol=0)
    assert sim.measurement().current == 0.0 and sim.k == 201
    sim.step(1.0)                           # step ignores the input while disabled
    assert sim.u == 0.0 and sim.measurement().current == 0.0
    sim.hold(1.0, enabled=True)
    sim.advance(1)
    assert sim.measurement().current > 0.0


def test_injection_points_form_the_command_and_the_pair():
    from torsion.sim import CONTROLLER_OUTPUT, PLANT_INPUT, REFERENCE, injection
    r, y, c = 0.3, 2.0, -0.7
    assert PLANT_INPUT.reference(r).position == 0.0 and PLANT_INPUT.command(r, c) == c + r
    assert PLANT_INPUT.pair(r, y, c + r, c) == (c + r, y)
    ref = REFERENCE.reference(r, 1.0, -2.0)
    assert (ref.position, ref.velocity, ref.acceleration) == (r, 1.0, -2.0) and REFERENCE.command(r, c) == c
    assert REFERENCE.pair(r, y, c, c) == (r, y) and not REFERENCE.uses_command
    assert CONTROLLER_OUTPUT.command(r, c) == c + r and CONTROLLER_OUTPUT.pair(r, y, c + r, c) == (c + r, -c)
    # from a recording (excitation e and command u only): the controller's command is u - e, and
    # minus it is exactly e - u
    e, u = np.array([0.1, -0.25, 3e-7]), np.array([0.4, 1e-9, -2.0])
    _, out = CONTROLLER_OUTPUT.recorded_pair(e, None, u)
    assert np.array_equal(out, e - u)
    assert [injection(n).code for n in ("plant_input", "reference", "controller_output")] == [0, 1, 2]
    with pytest.raises(ParameterError, match="injection must be one of"):
        injection("torque")
