"""Fuzzed command gate (torsion.gate) and the rig driver's policy over it (torsion.rig.driver.gate).

Commands with NaN, infinities, huge, subnormal and signed-zero values, any mode, stale and future sample
indices. What holds for every sequence: the gate never raises; what it applies is finite and within the
limit; a rejected command applies 0 (the safe state) and does not answer the pending sample; an accepted
one in range is applied bit for bit (subnormals included); every command lands in exactly one counter.
The driver's gate, also with faults, recoveries and the clock advancing: the drive is disabled while a
port is down, after ``command_timeout_s`` without a valid command, and for commands older than the
last fault or reconnect.
"""
from __future__ import annotations

import math

from fuzzing import examples
from hypothesis import given, settings
from hypothesis import strategies as st

from torsion.gate import MODE_OF_INPUT, CommandGate
from torsion.rig.driver.config import DriverConfig
from torsion.rig.driver.gate import MODE_DUTY, RigGate
from torsion.rig.driver.samples import DriverCounters

VALUES = (st.floats(allow_nan=True, allow_infinity=True)
          | st.sampled_from([math.nan, -math.nan, math.inf, -math.inf, 5e-324, -5e-324, 2.2e-308, 0.0, -0.0,
                             1e308, -1.7976931348623157e308, 1.0, -1.0, 1.0000000000000002])
          | st.floats(-2.0, 2.0))
MODES = st.integers(-3, 5) | st.integers(-(2**31), 2**31)
INDICES = st.integers(-3, 40) | st.integers(-(2**63), 2**63 - 1)


@settings(max_examples=examples(500))
@given(input=st.sampled_from(sorted(MODE_OF_INPUT)), limit=st.sampled_from([0.0, 0.5, 1.0, 3.0, 1e300]),
       cmds=st.lists(st.tuples(MODES, VALUES, INDICES, st.none() | INDICES), max_size=40))
def test_plant_gate(input, limit, cmds):
    g = CommandGate(input, limit)
    accepted = 0
    for mode, value, idx, pending in cmds:
        v = g.check(mode, value, idx, None if pending is None else (pending, pending))
        assert math.isfinite(v.value)
        if not v.accepted:
            assert v.value == 0.0 and v.reason
            if pending is not None and idx != pending or mode != g.mode:
                assert not v.advance, "a command for another sample or mode must not answer the pending one"
            continue
        accepted += 1
        assert mode == g.mode and (pending is None or idx == pending) and math.isfinite(value)
        if g.limit > 0:
            assert abs(v.value) <= g.limit
        if g.limit <= 0 or abs(value) <= g.limit:
            assert v.value == value and math.copysign(1, v.value) == math.copysign(1, value) and not v.reason
        else:
            assert v.value == math.copysign(g.limit, value)
    c = g.counters
    assert accepted == c.accepted and c.commands == len(cmds)
    if input == "duty":
        assert 0 < g.limit <= 1.0


OPS = st.one_of(
    st.tuples(st.just("publish"), st.integers(1, 3)),
    st.tuples(st.just("command"), MODES | st.just(MODE_DUTY), VALUES, st.integers(-5, 5) | INDICES),
    st.tuples(st.just("advance"), st.floats(0.0, 0.3)),
    st.tuples(st.just("fault")), st.tuples(st.just("recovered")))


@settings(max_examples=examples(500))
@given(duty_limit=st.sampled_from([1.0, 0.5, 5e-324]), ops=st.lists(OPS, max_size=60))
def test_driver_gate(duty_limit, ops):
    cfg = DriverConfig(duty_limit=duty_limit, command_timeout_s=0.1)
    cfg.validate()
    now = [0.0]
    c = DriverCounters()
    g = RigGate(cfg, c, lambda: now[0])
    for op in ops:
        if op[0] == "publish":
            g.latest_index += op[1]
        elif op[0] == "advance":
            now[0] += op[1]
        elif op[0] == "fault":
            g.fault("port gone")
        elif op[0] == "recovered":
            g.recovered()
        else:
            _, mode, value, rel = op
            idx = g.latest_index + rel if -5 <= rel <= 5 else rel
            before = (g.duty, g.last_valid_s)
            why = g.command(mode, value, idx)
            ok = mode == MODE_DUTY and math.isfinite(value) and g.epoch_index <= idx <= g.latest_index
            assert (why == "") == ok, (op, why)
            if ok:
                assert g.duty == max(-duty_limit, min(duty_limit, value)) and g.last_valid_s == now[0]
            else:
                assert (g.duty, g.last_valid_s) == before, "a refused command changed the drive"
        enabled, duty = g.want()
        assert math.isfinite(duty) and abs(duty) <= duty_limit
        if g.faulted or g.last_valid_s is None or now[0] - g.last_valid_s > cfg.command_timeout_s:
            assert (enabled, duty) == (False, 0.0)
        else:
            assert enabled and duty == g.duty
    n = g.command_counts()
    assert n["accepted_commands"] + n["rejected_commands"] + n["stale_commands"] == n["commands"]
    assert n["commands"] == sum(op[0] == "command" for op in ops)
