"""BagWriter -> torsion.bag reader and rosbags AnyReader: same bytes, counts, types, times; the layout
rosbag2 (Jazzy) needs: metadata.yaml v9 keys, schemas with full definitions, channel metadata, summary."""
from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from bagmsgs import T0_NS, clock_cdr, command_cdr, state_cdr, types  # noqa: F401 (types: fixture)
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader

from torsion.bag import BagWriter, field_arrays, info, read_messages
from torsion.bag.metadata import REQUIRED_KEYS, TOPIC_KEYS
from torsion.bag.msgdefs import DELIMITER

N = 3000


def _write(types, path, **opts):
    sent = []  # (topic, log_ns, publish_ns, cdr)
    with BagWriter(path, types=types, **opts) as bag:
        bag.add_topic("/state", "torsion_msgs/msg/State")
        bag.add_topic("/command", "torsion_msgs/Command", qos={"reliability": "best_effort", "depth": 5})
        for k in range(N):
            log = T0_NS + k * 1_000_000 + 17
            c = state_cdr(types, k)
            bag.write("/state", log, c)
            sent.append(("/state", log, log, c))  # publish time = log time unless given (rosbag2's writer)
            if k == N // 2:  # a topic that appears mid-run
                bag.add_topic("/clock", "rosgraph_msgs/msg/Clock")
            if k > N // 2:
                cc = clock_cdr(types, k * 1_000_000)
                bag.write("/clock", log + 1, cc, publish_time_ns=k)
                sent.append(("/clock", log + 1, k, cc))
            cm = command_cdr(types, k, 0.25 * k)
            bag.write("/command", log + 2, cm, publish_time_ns=log - 5)
            sent.append(("/command", log + 2, log - 5, cm))
    return sent


@pytest.mark.parametrize("compression", ["", "zstd"])
def test_round_trip_same_bytes_counts_types_times(tmp_path, types, compression):
    path = tmp_path / "run"
    sent = _write(types, path, compression=compression, chunk_size=64 * 1024)
    got = [(m.topic, m.log_time_ns, m.publish_time_ns, m.cdr) for m in read_messages(path)]
    assert sorted(got) == sorted(sent)
    assert len(got) == len(sent)
    # rosbags (independent rosbag2 reader) sees the same messages, types and hashes
    with AnyReader([path]) as r:
        conns = {c.topic: c for c in r.connections}
        assert {t: c.msgtype for t, c in conns.items()} == {
            "/state": "torsion_msgs/msg/State", "/command": "torsion_msgs/msg/Command",
            "/clock": "rosgraph_msgs/msg/Clock"}
        assert conns["/state"].digest == types.rihs01("torsion_msgs/msg/State")
        rb = sorted((c.topic, t, bytes(raw)) for c, t, raw in r.messages())
        assert rb == sorted((t, log, c) for t, log, _, c in sent)
        k = [r.deserialize(raw, c.msgtype).sample_index for c, t, raw in r.messages(connections=[conns["/state"]])]
        assert k == list(range(N))
    # chunks really are compressed when asked
    with open(path / "run_0.mcap", "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert {c.compression for c in summary.chunk_indexes} == {compression}
    assert len(summary.chunk_indexes) > 3


def test_layout_rosbag2_needs(tmp_path, types):
    path = tmp_path / "run"
    _write(types, path)
    doc = yaml.safe_load((path / "metadata.yaml").read_text())
    meta = doc["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    assert set(REQUIRED_KEYS) <= set(meta)
    assert meta["relative_file_paths"] == ["run_0.mcap"]
    assert meta["compression_format"] == "" and meta["compression_mode"] == ""
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    assert counts == {"/state": N, "/command": N, "/clock": N - N // 2 - 1}
    assert meta["message_count"] == sum(counts.values())
    for t in meta["topics_with_message_count"]:
        tm = t["topic_metadata"]
        assert set(TOPIC_KEYS) <= set(tm)
        assert tm["serialization_format"] == "cdr"
        assert tm["type_description_hash"] == types.rihs01(tm["type"])
        assert isinstance(tm["offered_qos_profiles"], list) and tm["offered_qos_profiles"][0]["history"] == "keep_last"
    cmd_qos = next(t for t in meta["topics_with_message_count"] if t["topic_metadata"]["name"] == "/command")
    assert cmd_qos["topic_metadata"]["offered_qos_profiles"][0]["reliability"] == "best_effort"
    assert cmd_qos["topic_metadata"]["offered_qos_profiles"][0]["depth"] == 5
    assert meta["duration"]["nanoseconds"] == (N - 1) * 1_000_000 + 2
    assert meta["starting_time"]["nanoseconds_since_epoch"] == T0_NS + 17

    with open(path / "run_0.mcap", "rb") as fh:
        reader = make_reader(fh)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary.statistics.message_count == meta["message_count"]
        assert summary.statistics.message_start_time == T0_NS + 17
        for ch in summary.channels.values():
            assert ch.message_encoding == "cdr"
            assert ch.metadata["topic_type_hash"].startswith("RIHS01_")
            assert yaml.safe_load(ch.metadata["offered_qos_profiles"])[0]["durability"] == "volatile"
        schemas = {s.name: s for s in summary.schemas.values()}
        state = schemas["torsion_msgs/msg/State"]
        assert state.encoding == "ros2msg"
        text = state.data.decode()
        # the .msg file itself (comments and all), then each dependency once
        assert text.startswith("# Full state of the coupled drive")
        assert text.count(f"{DELIMITER}\nMSG: std_msgs/Header\n") == 1
        assert text.count(f"{DELIMITER}\nMSG: builtin_interfaces/Time\n") == 1
        assert "uint32 nanosec" in text
        metas = {m.name: m.metadata for m in reader.iter_metadata()}
        embedded = yaml.safe_load(metas["rosbag2"]["serialized_metadata"])
        assert embedded["version"] == 9 and embedded["message_count"] == meta["message_count"]


def test_info_and_field_arrays(tmp_path, types):
    path = tmp_path / "run"
    _write(types, path)
    res = info(path)
    assert {t["name"]: (t["type"], t["count"]) for t in res["topics"]} == {
        "/state": ("torsion_msgs/msg/State", N), "/command": ("torsion_msgs/msg/Command", N),
        "/clock": ("rosgraph_msgs/msg/Clock", N - N // 2 - 1)}
    assert res["duration_s"] == pytest.approx(((N - 1) * 1_000_000 + 2) / 1e9, abs=1e-12)
    a = field_arrays(path, "state", ["sample_index", "position[0]", "position[-1]", "header.stamp"])
    np.testing.assert_array_equal(a["sample_index"], np.arange(N))
    np.testing.assert_allclose(a["position[0]"], np.sin(np.arange(N) * 0.01), rtol=0, atol=0)
    np.testing.assert_allclose(a["position[-1]"], 0.5 * np.arange(N), rtol=0, atol=0)
    np.testing.assert_array_equal(a["header.stamp"], np.arange(N) * 1_000_000)
    np.testing.assert_array_equal(a["publish_time_ns"], a["log_time_ns"])  # the stamp stays in the message
    np.testing.assert_array_equal(a["log_time_ns"], T0_NS + np.arange(N) * 1_000_000 + 17)
    c = field_arrays(path, "/command", ["state_index", "value"])
    np.testing.assert_array_equal(c["state_index"], np.arange(N))
    assert math.isclose(c["value"][-1], 0.25 * (N - 1))


def test_decoded_message_of_every_type(tmp_path, types):
    path = tmp_path / "run"
    _write(types, path)
    seen = {}
    for m in read_messages(path):
        seen.setdefault(m.msgtype, m.message)
    assert seen["torsion_msgs/msg/State"].units == "oz-in"
    assert seen["torsion_msgs/msg/Command"].value == 0.0
    assert seen["rosgraph_msgs/msg/Clock"].clock.sec == (N // 2 + 1) // 1000
