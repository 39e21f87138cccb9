"""Log-time order across topics, publish time as rosbag2 writes it, no .reserve left behind, and what
``torsion bag repair`` says of a complete bag.

The recorder node drains one DDS subscription after the other; a topic drained later holds messages
received before the last ones of the topic drained first. Written as taken, log times jump back
between topics by as much as the recorder lagged (issue: up to 473 ms). Here the node's drain
pattern is replayed on :class:`torsion.bag.Recorder` with lags up to 0.5 s, and the file is read
front to back record by record (``mcap.stream_reader.StreamReader``, as rosbag2's and Foxglove's
sequential readers do)."""
from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
from bagmsgs import T0_NS, clock_cdr, command_cdr, file_order, state_cdr, types  # noqa: F401 (types: fixture)

from torsion.bag import BagWriter, Recorder, info, read_messages, repair
from torsion.cli import main as cli

HERE = Path(__file__).resolve().parent


def _stream(types, seconds: float = 3.0, seed: int = 1):
    """Three topics as DDS delivers them: (topic, receive ns, source ns, cdr), each topic in order."""
    msgs = []
    for k in range(int(seconds * 1000)):  # /state at 1 kHz, /command right after, /clock at 100 Hz
        t = T0_NS + k * 1_000_000
        msgs.append(("/state", t + 40_000, t + 10_000, state_cdr(types, k)))
        msgs.append(("/command", t + 90_000, t + 60_000, command_cdr(types, k, 0.1 * k)))
        if k % 10 == 0:
            msgs.append(("/clock", t + 20_000, t + 5_000, clock_cdr(types, k * 1_000_000)))
    msgs.sort(key=lambda m: m[1])
    # wake-ups of the recorder: mostly every ms or two, now and then a lag of up to 0.5 s (a loaded host)
    rng = random.Random(seed)
    wakes, t = [], T0_NS
    while t < msgs[-1][1] + 1_000_000:
        t += rng.choice([1_000_000] * 20 + [2_000_000] * 5 + [rng.randrange(50, 500) * 1_000_000])
        wakes.append(t)
    return msgs, wakes


def _replay(msgs, wakes, take, drained=lambda woke_ns: None) -> None:
    """The node's loop: at each wake-up, drain the topics one after the other (each drain takes 0.3 ms
    per message, so a topic drained later also yields what arrived meanwhile), then ``drained``."""
    queues = {t: [m for m in msgs if m[0] == t] for t in ("/state", "/command", "/clock")}
    for woke in wakes:
        now = woke
        for topic in ("/state", "/command", "/clock"):  # the wait set's order
            q = queues[topic]
            if not q or q[0][1] > woke:  # not ready when the wait returned
                continue
            while q and q[0][1] <= now:
                take(*q.pop(0))
                now += 300_000
        drained(woke)


def test_recorder_writes_log_time_order_across_topics(tmp_path, types):
    msgs, wakes = _stream(types)
    # as the node used to write them: as taken; that stream jumps back by up to the lag
    plain = tmp_path / "plain"
    with BagWriter(plain, types=types) as w:
        for t in ("/state", "/command", "/clock"):
            w.add_topic(t, {"/state": "torsion_msgs/msg/State", "/command": "torsion_msgs/msg/Command",
                            "/clock": "rosgraph_msgs/msg/Clock"}[t])
        _replay(msgs, wakes, lambda topic, log, src, cdr: w.write(topic, log, cdr, src))
    back = -np.diff([log for _, log, _ in file_order(plain)]).min()
    assert back > 100_000_000, f"the replayed stream should jump back (by {back} ns): the test would prove nothing"

    bag = tmp_path / "ordered"
    rec = Recorder(str(bag), ["/state:torsion_msgs/msg/State", "/command:torsion_msgs/msg/Command",
                              "/clock:rosgraph_msgs/msg/Clock"], types=types, chunk_size=16 * 1024)
    for name, msgtype in rec.typed.items():
        rec.add_topic(name, msgtype, [])
    held = []  # after each wake-up: how far before the wait's return the oldest held message was received

    def drained(woke):
        rec.drained(woke)
        oldest = rec.writer.oldest_held_ns
        held.append(0 if oldest is None else woke - oldest)

    _replay(msgs, wakes, lambda topic, log, src, cdr: rec.record(topic, cdr, log, src), drained)
    rec.close()
    got = file_order(bag)
    logs = np.array([log for _, log, _ in got])
    assert np.all(np.diff(logs) >= 0), f"log time jumps back by {-np.diff(logs).min()} ns"
    assert len(got) == len(msgs) == rec.stats.messages and rec.stats.late == 0
    assert sorted(logs) == sorted(m[1] for m in msgs)
    # publish time = the DDS source timestamp (rosbag2 Jazzy's recorder), not the header stamp
    by_log = {m[1]: m[2] for m in msgs}
    assert all(pub == by_log[log] for _, log, pub in got)
    # what stays held after a wake-up is what arrived at most hold_s (50 ms) before it, whatever the lag
    assert 0 < max(held) <= 50_000_000
    # every reader sees the same: the library's reader, per topic, and info's counts
    assert [m.log_time_ns for m in read_messages(bag)] == sorted(logs.tolist())
    assert {t["name"]: t["count"] for t in info(bag)["topics"]} == rec.stats.per_topic == {
        "/state": 3000, "/command": 3000, "/clock": 300}


def test_order_window_without_release(tmp_path, types):
    """Without ``release`` the window bounds what is held; a message older than what was written is
    still written (nothing dropped) and counted."""
    bag = tmp_path / "w"
    with BagWriter(bag, types=types, order_window_s=0.010) as w:
        w.add_topic("/a", "rosgraph_msgs/msg/Clock")
        w.add_topic("/b", "rosgraph_msgs/msg/Clock")
        for k in range(200):  # /b arrives 5 ms behind /a: within the window
            w.write("/a", T0_NS + k * 1_000_000, clock_cdr(types, k))
            if k >= 5:
                w.write("/b", T0_NS + (k - 5) * 1_000_000 + 1, clock_cdr(types, k))
            assert w.held_count <= 20  # the last 10-11 ms of /a and 5-6 ms of /b
        w.write("/b", T0_NS, clock_cdr(types, 0))  # 199 ms late: beyond the window
    assert w.late_messages == 1
    logs = [log for _, log, _ in file_order(bag)]
    assert len(logs) == 200 + 195 + 1
    assert sum(1 for a, b in zip(logs, logs[1:]) if b < a) == 1  # only the late one


def test_no_reserve_left_after_close_or_after_repair(tmp_path, types):
    done = tmp_path / "done"
    with BagWriter(done, types=types) as w:
        assert (done / ".reserve").is_file()  # held while writing, for the summary on a full disk
        w.add_topic("/state", "torsion_msgs/msg/State")
        w.write("/state", T0_NS, state_cdr(types, 0))
    assert sorted(p.name for p in done.iterdir()) == ["done_0.mcap", "metadata.yaml"]
    killed = tmp_path / "killed"
    prog = textwrap.dedent(f"""
        import sys, time
        sys.path.insert(0, {str(HERE)!r})
        from bagmsgs import make_types, state_cdr, T0_NS
        from torsion.bag import BagWriter
        types = make_types()
        w = BagWriter({str(killed)!r}, types=types, chunk_size=4096)
        w.add_topic("/state", "torsion_msgs/msg/State")
        for k in range(500):
            w.write("/state", T0_NS + k, state_cdr(types, k))
        print("written", flush=True)
        time.sleep(60)
    """)
    p = subprocess.Popen([sys.executable, "-c", prog], stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "written"
    finally:
        os.kill(p.pid, signal.SIGKILL)
        p.wait(10)
    assert (killed / ".reserve").is_file()
    rep = repair(killed)
    assert rep["reserve_removed"] and rep["metadata_written"] and not rep["complete"]
    assert sorted(q.name for q in killed.iterdir()) == ["killed_0.mcap", "metadata.yaml"]


def test_repair_of_a_complete_bag_says_one_thing(tmp_path, types, capsys):
    bag = tmp_path / "ok"
    with BagWriter(bag, types=types, max_file_size=20_000, chunk_size=4096) as w:
        w.add_topic("/state", "torsion_msgs/msg/State")
        for k in range(300):
            w.write("/state", T0_NS + k * 1000, state_cdr(types, k))
    files = sorted(bag.glob("*.mcap"))
    assert len(files) > 1
    before = {p.name: p.read_bytes() for p in bag.iterdir()}
    assert cli(["bag", "repair", str(bag)]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert out == [f"{bag}: complete, {len(files)} files and metadata.yaml left as is: 300 messages"]
    assert {p.name: p.read_bytes() for p in bag.iterdir()} == before  # nothing was touched
    rep = repair(bag)
    assert rep["complete"] and not rep["metadata_written"] and not rep["reserve_removed"]
    # files complete, metadata.yaml gone: only that is rebuilt, and said so
    (bag / "metadata.yaml").unlink()
    assert cli(["bag", "repair", str(bag)]) == 0
    out = capsys.readouterr().out
    assert "left as is" not in out and "metadata.yaml rebuilt (missing): 300 messages" in out
    assert all(f"{p}: complete; " in out for p in files)
    assert (bag / "metadata.yaml").read_bytes() == before["metadata.yaml"]
