"""The sweep session (torsion.fr.session.AnalyzerSession): the analyzer node's per-sample work, ROS-free.

- controller_output: State k and the controller's command for k are joined in either order (DDS
  delivers the two topics independently); both orders give the sweep ``simulate_sweep`` gives, to
  1e-12 of the response (the same samples, the same arithmetic);
- a State republished by a paused lockstep plant gets the last answer again (``repeat``), an older
  one nothing; a first State whose dt is not the plan's aborts the sweep and says both;
- a plant fault marks the point in progress and is logged once per status name and point.
"""
from __future__ import annotations

import numpy as np
import pytest

from torsion.fr import SweepMachine, SweepPlan, gains_for
from torsion.fr.session import AnalyzerSession
from torsion.fr.simulate import simulate_sweep
from torsion.laws.base import Reference
from torsion.laws.config import build_law
from torsion.model import ChainModel
from torsion.params import load
from torsion.sim import PlantSim

DT_S = 1e-3


def _plan(injection: str = "controller_output") -> SweepPlan:
    return SweepPlan(dt_s=DT_S, frequencies_rad_s=(60.0, 150.0), amplitude=0.01, injection=injection, refine=False,
                     settle_s=0.1, settle_periods=1.0, measure_periods=2, settle_tol=0.0)


def _by_hand(controller_first: bool):
    """A controller_output sweep of a PD loop on lofaro2008, the session fed as the node feeds it."""
    model, law = ChainModel(load("lofaro2008"), "torque"), build_law({"params": "lofaro2008", "law": "p", "kp": 0.3,
                                                                      "kd": 0.01})
    sim, plan = PlantSim(model, DT_S), _plan()
    ses = AnalyzerSession(SweepMachine(plan, input_name="command"), plan.injection, "position[0]")
    k = 0
    while not ses.machine.finished and k < 100_000:
        meas = sim.measurement()
        c = float(law.step(meas, Reference(), DT_S))
        if controller_first:
            assert ses.controller(k, c) is None       # State k not in yet
            u = ses.state(k, meas, DT_S).command
        else:
            assert ses.state(k, meas, DT_S).command is None     # the controller's command not in yet
            u = ses.controller(k, c)
        sim.step(u)
        k += 1
    return ses.machine.result


@pytest.mark.parametrize("controller_first", [False, True], ids=["state_first", "controller_first"])
def test_controller_output_joins_state_and_command_in_either_order(controller_first):
    res = _by_hand(controller_first)
    ref, _ = simulate_sweep(ChainModel(load("lofaro2008"), "torque"), _plan(), compiled=False,
                            controller=build_law({"params": "lofaro2008", "law": "p", "kp": 0.3, "kd": 0.01}))
    assert res.status == ref.status == "complete" and len(res.points) == len(ref.points) == 2
    for a, b in zip(res.points, ref.points):
        assert abs(a.estimate.response - b.estimate.response) <= 1e-12 * abs(b.estimate.response), (a, b)


def test_a_republished_state_gets_the_last_answer_and_an_older_one_nothing():
    model = ChainModel(load("lofaro2008"), "torque")
    sim = PlantSim(model, DT_S)
    ses = AnalyzerSession(SweepMachine(_plan("plant_input")), "plant_input", "position[0]")
    answers = []
    for k in range(3):
        answers.append(ses.state(k, sim.measurement(), DT_S))
        sim.step(answers[-1].command)
    again = ses.state(2, sim.measurement(), DT_S)
    assert again.repeat and (again.k, again.command, again.excitation) == (2, answers[2].command, answers[2].excitation)
    assert ses.state(1, sim.measurement(), DT_S) is None
    assert ses.machine.next_sample == 3      # nothing fed twice


def test_a_first_state_at_another_period_aborts_and_says_both():
    ses = AnalyzerSession(SweepMachine(_plan("plant_input")), "plant_input", "position[0]")
    a = ses.state(0, PlantSim(ChainModel(load("lofaro2008"), "torque"), 2e-3).measurement(), 2e-3)
    assert a.idle and a.command == 0.0
    res = ses.machine.result
    assert res.status == "aborted" and "State.dt_s = 0.002 s" in res.reason and "control_period_s = 0.001 s" in res.reason
    assert ses.exit_code == 3


def test_a_plant_fault_marks_the_point_and_is_logged_once_per_name_and_point():
    sim = PlantSim(ChainModel(load("lofaro2008"), "torque"), DT_S)
    ses = AnalyzerSession(SweepMachine(_plan("plant_input")), "plant_input", "position[0]")
    assert ses.plant_fault("rig/drive", "not answering") is None      # before the first sample: nothing to mark
    lines = []
    k = 0
    while not ses.machine.finished:
        a = ses.state(k, sim.measurement(), DT_S)
        if a.point is not None and a.point.index == 0 and 50 <= k < 60:
            lines.append(ses.plant_fault("rig/drive", "not answering"))
        sim.step(a.command)
        k += 1
    assert [ln for ln in lines if ln] == ["point 0 disturbed, measured again: rig/drive: not answering"]
    pts = {p.spec.index: p for p in ses.machine.result.points}
    assert pts[0].faults == ("rig/drive: not answering",) and pts[0].remeasured >= 1
    assert pts[1].faults == () and pts[1].remeasured == 0
    assert np.isfinite(pts[0].estimate.gain_db)


def test_a_plant_fault_holds_the_point_until_the_plant_is_ok_again():
    """The rig driver says ERROR while its drive is down and OK once it is back: the point in progress
    is not measured in between (a window opened on a stopped loop would take its divergence reference
    from it), then measured once, as a clean point is (the same plant, the same samples after the
    fault: its gain within 0.05 dB of the sampled model's)."""
    model = ChainModel(load("lofaro2008"), "torque")
    clock = [0.0]
    sim = PlantSim(model, DT_S)
    loop = gains_for(load("lofaro2008"), 20.0)     # the weak loop: the free plant does not drift while held
    ses = AnalyzerSession(SweepMachine(_plan("plant_input")), "plant_input", "position[0]", loop=loop,
                          clock=lambda: clock[0])
    k, held, done_at = 0, [], None
    while not ses.machine.finished:
        clock[0] = k * DT_S           # the wall clock, at the simulated rate
        a = ses.state(k, sim.measurement(), DT_S)
        if k == 30:
            ses.plant_fault("rig/loop", "fault: drive not answering; duty 0, drive disabled")
        if 30 <= k < 2000 and k % 500 == 0:       # repeated while it lasts (diagnostics_period_s)
            ses.plant_fault("rig/loop", "fault: drive not answering; duty 0, drive disabled")
        if k == 2000:
            ses.plant_ok("rig/loop")
        if 31 <= k <= 2000:
            held.append(ses.machine.results == [] and a.point is not None and not a.measuring)
        for kind, ev in ses.machine.pop_events():
            if kind == "point" and ev.spec.index == 0:
                done_at = k
        sim.step(a.command)
        k += 1
    assert all(held), "a point was measured while the plant was faulted"
    pts = {p.spec.index: p for p in ses.machine.result.points}
    assert pts[0].remeasured == 1 and pts[0].faults and done_at > 2000
    from torsion.fr.compare import model_response
    w = pts[0].w_rad_s
    g_model = 20 * np.log10(abs(model_response(model, np.array([w]), dt_s=DT_S)[0]))
    assert abs(pts[0].estimate.gain_db - g_model) < 0.05, (pts[0].estimate.gain_db, g_model)


def test_a_fault_the_plant_does_not_repeat_holds_no_longer_than_fault_hold_s():
    """A fault said once and never cleared holds the point FAULT_HOLD_S (wall, here the simulated
    clock), not for ever: the sweep ends, later than a clean one by at least the hold and at most the
    hold plus three clean sweeps (the re-measured point settles 3 times its plan)."""
    from torsion.fr.session import FAULT_HOLD_S

    def sweep(fault_at: int | None, cap: int) -> tuple[int, AnalyzerSession]:
        clock = [0.0]
        sim = PlantSim(ChainModel(load("lofaro2008"), "torque"), DT_S)
        ses = AnalyzerSession(SweepMachine(_plan("plant_input")), "plant_input", "position[0]",
                              clock=lambda: clock[0])
        k = 0
        while not ses.machine.finished and k < cap:
            clock[0] = k * DT_S
            a = ses.state(k, sim.measurement(), DT_S)
            if k == fault_at:
                ses.plant_fault("other/plant", "ERROR once, never OK")
            sim.step(a.command)
            k += 1
        return k, ses

    k_clean, _ = sweep(None, 1_000_000)
    hold = FAULT_HOLD_S / DT_S            # 2,500 samples at 1 ms
    k, ses = sweep(30, int(30 + hold + 4 * k_clean))
    assert ses.machine.finished, f"still held after {k} samples"
    assert ses.machine.result.points[0].remeasured == 1
    assert k_clean + hold < k <= 30 + hold + 3 * k_clean, (k, k_clean)
