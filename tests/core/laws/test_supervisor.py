"""The controller core around the law: limits, faults, divergence, lockstep reference hold."""
import math

import pytest

from torsion.errors import TorsionError
from torsion.laws.supervisor import DISABLED, FAULT, RUNNING, Supervisor


def _sup(**kw):
    return Supervisor("p", {"law": "p", "kp": 2.0, **kw})


def _state(sup, k, pos=0.0, dt=1e-3):
    return sup.on_state(k, dt, [pos, 0.0], [0.0, 0.0], [0.0, 0.0])


def test_limit_clips_and_counts():
    s = _sup(command_limit=0.5)
    s.on_reference(0, 1.0, 0.0, 0.0)
    d = _state(s, 0)
    assert d.value == 0.5 and d.saturated and s.saturated == 1


@pytest.mark.parametrize("bad", ["reference", "state", "dt"])
def test_non_finite_inputs_fault_to_zero(bad):
    s = _sup()
    s.on_reference(0, 0.1, 0.0, 0.0)
    assert _state(s, 0).value == pytest.approx(0.2)
    if bad == "reference":
        s.on_reference(1, math.nan, 0.0, 0.0)
        d = _state(s, 1)
    elif bad == "state":
        d = _state(s, 1, pos=math.inf)
    else:
        d = _state(s, 1, dt=0.0)
    assert d.value == 0.0 and d.changed and s.state == FAULT and d.log
    assert {"reference": "non-finite reference", "state": "non-finite measurement",
            "dt": "dt_s must be > 0"}[bad] in s.reason
    s.on_reference(2, 0.1, 0.0, 0.0)
    d = _state(s, 2)          # latched: zero until re-enabled
    assert d.value == 0.0 and not d.changed
    s.enable(False)
    assert s.state == DISABLED and _state(s, 3).value == 0.0
    s.enable(True)
    assert s.state == RUNNING and _state(s, 4).value == pytest.approx(0.2)


def test_divergence_faults_on_position_and_command():
    s = _sup(divergence_position_rad=1.0)
    assert _state(s, 0, pos=0.9).value != 0.0
    d = _state(s, 1, pos=-1.5)
    assert d.value == 0.0 and s.state == FAULT and "|position[0]| = 1.5" in s.reason
    s = _sup(divergence_command=1.0)
    s.on_reference(0, 1.0, 0.0, 0.0)
    assert _state(s, 0).value == 0.0 and "|command| = 2" in s.reason


def test_reference_lockstep_holds_the_state():
    s = _sup(reference_lockstep=True)
    assert _state(s, 0) is None                    # no reference for sample 0 yet
    d = s.on_reference(0, 0.25, 0.0, 0.0)
    assert d.sample_index == 0 and d.value == pytest.approx(0.5)
    assert _state(s, 1) is None
    assert s.on_reference(5, 0.0, 0.0, 0.0).sample_index == 1
    assert _state(s, 2).value == 0.0               # held reference index 5 >= 2: answered at once


def test_reference_lockstep_answers_each_state_with_its_own_reference():
    """A stall: References k..k+3 arrive before State k is taken; each State gets its own, not the newest."""
    s = _sup(reference_lockstep=True)
    for k in range(4):
        s.on_reference(k, 0.1 * (k + 1), 0.0, 0.0)
    assert [_state(s, k).value for k in range(4)] == pytest.approx([0.2, 0.4, 0.6, 0.8])
    assert _state(s, 4) is None                    # still waits for Reference 4
    assert s.on_reference(4, 1.0, 0.0, 0.0).value == pytest.approx(2.0)


def test_bad_limits_rejected():
    with pytest.raises(TorsionError, match="command_limit"):
        _sup(command_limit=-1.0)


def test_a_state_sent_again_gets_the_same_answer_and_the_law_steps_once():
    """A lockstep plant re-sends the State it waits on when its answer was lost: the notch's filter
    must not run a sample ahead, so every later command is the one of a run without the repeat."""
    from torsion.laws import read_node_yaml
    from torsion_testing import ROOT
    cfg = read_node_yaml(ROOT / "torsion_control" / "config" / "notch.yaml")
    once, twice = Supervisor("notch", cfg), Supervisor("notch", cfg)
    for s in (once, twice):
        s.on_reference(0, 0.01, 0.0, 0.0)
    a, b = [], []
    for k in range(40):
        pos = 0.001 * math.sin(0.3 * k)
        a.append(_state(once, k, pos).value)
        b.append(_state(twice, k, pos).value)
        if k == 7:
            again = _state(twice, k, pos)
            assert again.value == b[-1] and again.sample_index == 7 and not again.changed
    assert a == b and twice.steps == once.steps == 40
