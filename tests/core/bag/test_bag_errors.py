"""Bad input gives clear errors: truncated file, folder without metadata.yaml, wrong version, missing key,
not an MCAP file, misuse of the writer; and splitting keeps every message."""
from __future__ import annotations

import shutil

import pytest
import yaml
from bagmsgs import T0_NS, state_cdr, types  # noqa: F401 (types: fixture)
from rosbags.highlevel import AnyReader

from torsion.bag import (
    BagError,
    BagFormatError,
    BagMetadataError,
    BagTruncatedError,
    BagTypeError,
    BagWriter,
    info,
    read_messages,
)


def _bag(types, path, n=500, **opts):
    with BagWriter(path, types=types, **opts) as bag:
        bag.add_topic("/state", "torsion_msgs/msg/State")
        for k in range(n):
            bag.write("/state", T0_NS + k * 1_000_000, state_cdr(types, k))
    return path


def test_truncated_file(tmp_path, types):
    bag = _bag(types, tmp_path / "b")
    f = bag / "b_0.mcap"
    f.write_bytes(f.read_bytes()[:-100])
    with pytest.raises(BagTruncatedError, match=r"b_0.mcap is truncated.*torsion bag repair"):
        info(bag)
    with pytest.raises(BagTruncatedError, match="truncated"):
        list(read_messages(f))


def test_folder_without_metadata(tmp_path, types):
    bag = _bag(types, tmp_path / "b")
    (bag / "metadata.yaml").unlink()
    with pytest.raises(BagMetadataError, match="has no metadata.yaml"):
        info(bag)
    # the lone file still opens
    assert info(bag / "b_0.mcap")["message_count"] == 500


@pytest.mark.parametrize("version", [8, 10, "nine"])
def test_wrong_version(tmp_path, types, version):
    bag = _bag(types, tmp_path / "b")
    doc = yaml.safe_load((bag / "metadata.yaml").read_text())
    doc["rosbag2_bagfile_information"]["version"] = version
    (bag / "metadata.yaml").write_text(yaml.safe_dump(doc))
    with pytest.raises(BagMetadataError, match=f"metadata version {version!r} is not supported"):
        info(bag)


@pytest.mark.parametrize("key", ["files", "ros_distro", "custom_data", "topics_with_message_count"])
def test_missing_key(tmp_path, types, key):
    bag = _bag(types, tmp_path / "b")
    doc = yaml.safe_load((bag / "metadata.yaml").read_text())
    del doc["rosbag2_bagfile_information"][key]
    (bag / "metadata.yaml").write_text(yaml.safe_dump(doc))
    with pytest.raises(BagMetadataError, match=rf"\['{key}'\] missing"):
        info(bag)


def test_not_mcap_and_missing_file(tmp_path, types):
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all, just text")
    with pytest.raises(BagFormatError, match="is not an MCAP file"):
        info(junk)
    bag = _bag(types, tmp_path / "b")
    (bag / "b_0.mcap").unlink()
    with pytest.raises(BagFormatError, match="names file.*not there"):
        info(bag)
    with pytest.raises(BagFormatError, match="does not exist"):
        info(tmp_path / "nothing")


def test_writer_misuse(tmp_path, types):
    bag = _bag(types, tmp_path / "b")
    with pytest.raises(BagError, match="exists already"):
        BagWriter(bag, types=types)
    with BagWriter(tmp_path / "c", types=types) as w:
        with pytest.raises(BagTypeError, match="was not added"):
            w.write("/nope", 1, b"\x00\x01\x00\x00")
        with pytest.raises(BagTypeError, match="no definition"):
            w.add_topic("/x", "nosuch_msgs/msg/X")
    with pytest.raises(BagError, match="is closed"):
        w.write("/nope", 1, b"")
    with pytest.raises(BagError, match="compression"):
        BagWriter(tmp_path / "d", compression="lz5")


@pytest.mark.parametrize("split", [{"max_file_size": 100_000}, {"max_file_duration_s": 0.3}])
def test_split_keeps_every_message(tmp_path, types, split):
    n = 2000
    bag = _bag(types, tmp_path / "b", n=n, chunk_size=16 * 1024, **split)
    res = info(bag)
    assert len(res["files"]) >= 3
    assert [f["path"].rsplit("/", 1)[-1] for f in res["files"]] == [f"b_{i}.mcap" for i in range(len(res["files"]))]
    assert res["message_count"] == n
    if "max_file_size" in split:
        # each file ends after the chunk that crossed the limit
        assert all(f["size_bytes"] < 100_000 + 16 * 1024 + 10_000 for f in res["files"])
    else:
        meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        assert all(f["duration"]["nanoseconds"] <= 0.3e9 for f in meta["files"])
        assert sum(f["message_count"] for f in meta["files"]) == n
    ks = [m.message.sample_index for m in read_messages(bag)]
    assert ks == list(range(n))
    with AnyReader([bag]) as r:
        assert sum(1 for _ in r.messages()) == n
    shutil.rmtree(bag)


def test_a_split_bounds_the_writers_memory(tmp_path, types):
    """An open MCAP file's writer holds an index entry per chunk until the file closes; a split is what
    bounds that on a long recording, so a finished file's writer must go (each was kept, and a 60-minute
    1 kHz soak grew ~0.1 MiB a minute). 12,000 messages in 100-message chunks (120 chunks), files of 1 s
    of log time (12 files): the tracked objects after the last split are those of the first files, not
    ten times as many."""
    import gc
    st = state_cdr(types, 0)
    with BagWriter(tmp_path / "b", types=types, chunk_size=len(st) * 100, max_file_duration_s=1.0) as bag:
        bag.add_topic("/state", "torsion_msgs/msg/State")
        counts = []
        for k in range(12_000):
            bag.write("/state", T0_NS + k * 1_000_000, st)
            if k in (2_500, 11_500):
                gc.collect()
                counts.append(len(gc.get_objects()))
    assert len(info(tmp_path / "b")["files"]) >= 12
    # 90 more chunks written between the two counts; an index kept per chunk is several objects each
    assert counts[1] - counts[0] < 60, counts
