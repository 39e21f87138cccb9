"""The player's schedule (timing, rate, as fast as possible, start offset, loop, selection, remapping,
/clock) and the ``torsion bag info/repair`` CLI."""
from __future__ import annotations

import json

import numpy as np
import pytest
from bagmsgs import T0_NS, clock_cdr, command_cdr, state_cdr, types  # noqa: F401 (types: fixture)

from torsion.bag import BagError, BagWriter, Player
from torsion.cli import main as cli

N = 200
DT_NS = 5_000_000  # 5 ms between states


@pytest.fixture
def bag(tmp_path, types):
    path = tmp_path / "b"
    with BagWriter(path, types=types, chunk_size=8 * 1024) as w:
        w.add_topic("/state", "torsion_msgs/msg/State")
        w.add_topic("/command", "torsion_msgs/msg/Command")
        w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
        for k in range(N):
            t = T0_NS + k * DT_NS
            w.write("/state", t, state_cdr(types, k))
            w.write("/clock", t, clock_cdr(types, k))
            if k % 2 == 0:
                w.write("/command", t + 1000, command_cdr(types, k, 1.0))
    return path


def _msgs(events):
    return [e for e in events if e.kind == "message"]


def test_original_timing_and_rate(bag):
    ev = _msgs(Player(bag, clock=False).events())
    assert len(ev) == 2 * N + N // 2  # /clock recorded and played when the player makes none
    st = [e for e in ev if e.topic == "/state"]
    np.testing.assert_allclose([e.wall_s for e in st], np.arange(N) * DT_NS / 1e9, atol=1e-12)
    fast = list(_msgs(Player(bag, rate=2.5, topics=["/state"]).events()))
    np.testing.assert_allclose([e.wall_s for e in fast], np.arange(N) * DT_NS / 1e9 / 2.5, atol=1e-12)
    assert all(e.wall_s == 0.0 for e in Player(bag, rate=0).events())  # as fast as possible
    assert [e.cdr for e in fast] == [e.cdr for e in st]
    walls = [e.wall_s for e in Player(bag).events()]
    assert walls == sorted(walls)


def test_start_offset_selection_remap(bag, types):
    p = Player(bag, topics=["state"], remap={"/state": "/replay/state"}, start_offset_s=0.5)
    ev = _msgs(p.events())
    assert {e.topic for e in ev} == {"/replay/state"}
    first = int(0.5e9 // DT_NS)
    assert ev[0].cdr == state_cdr(types, first) and len(ev) == N - first
    assert ev[0].wall_s == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(BagError, match=r"topic\(s\) \['/nope'\] not in"):
        Player(bag, topics=["/nope"])


def test_loop_repeats_after_the_end(bag):
    it = Player(bag, topics=["/state"], loop=True, clock=False).events()
    ev = [next(it) for _ in range(2 * N + 3)]
    assert [e.cdr for e in ev[N:2 * N]] == [e.cdr for e in ev[:N]]
    span = (N - 1) * DT_NS / 1e9
    assert ev[N].wall_s > ev[N - 1].wall_s and ev[N].wall_s == pytest.approx(span + 0.01)


def test_clock_events(bag):
    p = Player(bag, topics=["/state"], clock=True, clock_period_s=0.012)
    ev = list(p.events())
    clocks = [e for e in ev if e.kind == "clock"]
    assert all(c.topic == "" for c in clocks)
    times = np.array([c.bag_time_ns for c in clocks])
    assert times[0] == T0_NS and np.all(np.diff(times) >= 12_000_000 - 1)
    assert np.all(np.diff(times) <= 15_000_000)  # next state after a full period
    # each /clock comes before the messages it covers
    for i, e in enumerate(ev):
        if e.kind == "message":
            last_clock = max(c.bag_time_ns for c in ev[:i] if c.kind == "clock")
            assert 0 <= e.bag_time_ns - last_clock < 12_000_000
    assert "/clock" not in {t.bag_name for t in p.topics}  # the recorded /clock is not replayed too


def test_cli_info_json_and_repair(bag, capsys):
    assert cli(["bag", "info", str(bag), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert {t["name"]: (t["type"], t["count"]) for t in res["topics"]} == {
        "/state": ("torsion_msgs/msg/State", N), "/command": ("torsion_msgs/msg/Command", N // 2),
        "/clock": ("rosgraph_msgs/msg/Clock", N)}
    assert res["duration_s"] == pytest.approx((N - 1) * DT_NS / 1e9, abs=1e-12)  # last state after last command
    assert cli(["bag", "info", str(bag)]) == 0
    text = capsys.readouterr().out
    assert "Topic: /state" in text and "Count: 200" in text
    f = bag / "b_0.mcap"
    f.write_bytes(f.read_bytes()[: f.stat().st_size * 2 // 3])
    assert cli(["bag", "info", str(bag)]) == 2
    assert "truncated" in capsys.readouterr().err
    assert cli(["bag", "repair", str(bag), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert not rep["files"][0]["was_complete"] and rep["metadata_written"]
    assert 0 < rep["message_count"] < 2 * N + N // 2
    assert cli(["bag", "info", str(bag), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["message_count"] == rep["message_count"]
