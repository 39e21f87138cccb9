"""A killed writer loses at most its open chunk, and repair makes the bag readable again; a full disk
(a small tmpfs, or a file size limit) gives a clear error and keeps every finished chunk."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import uuid
from pathlib import Path

import pytest
from bagmsgs import T0_NS, state_cdr, types  # noqa: F401 (types: fixture)
from rosbags.highlevel import AnyReader

from torsion.bag import BagTruncatedError, BagWriteError, BagWriter, info, read_messages, repair, scan
from torsion.cli import main as cli

HERE = Path(__file__).resolve().parent
CHUNK = 16 * 1024


def _state_size(types) -> int:
    return len(state_cdr(types, 1))


def _child(code: str) -> subprocess.Popen:
    prog = textwrap.dedent(f"""
        import sys, time, json, os, signal, resource
        sys.path.insert(0, {str(HERE)!r})
        from bagmsgs import make_types, state_cdr, T0_NS
        from torsion.bag import BagWriter, BagWriteError
        types = make_types()
    """) + textwrap.dedent(code)
    return subprocess.Popen([sys.executable, "-c", prog], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _indices(bag) -> list[int]:
    return [m.message.sample_index for m in read_messages(bag)]


@pytest.mark.parametrize("compression", ["", "zstd"])
def test_kill_9_then_repair_loses_at_most_the_open_chunk(tmp_path, types, compression):
    bag = tmp_path / "killed"
    n = 3000
    p = _child(f"""
        w = BagWriter({str(bag)!r}, types=types, chunk_size={CHUNK}, chunk_interval_s=1e9, compression={compression!r})
        w.add_topic("/state", "torsion_msgs/msg/State")
        for k in range({n}):
            w.write("/state", T0_NS + k * 1000, state_cdr(types, k))
        print("written", flush=True)
        time.sleep(60)
    """)
    assert p.stdout.readline().strip() == "written", p.stderr.read()
    os.kill(p.pid, signal.SIGKILL)
    p.wait(10)
    assert not (bag / "metadata.yaml").exists()
    with pytest.raises(BagTruncatedError):
        info(bag / "killed_0.mcap")
    before = scan(bag / "killed_0.mcap")
    assert not before.complete
    assert cli(["bag", "repair", str(bag)]) == 0
    ks = _indices(bag)
    per_chunk = CHUNK // (_state_size(types) + 31) + 1  # message record overhead 31 bytes
    assert ks == list(range(len(ks))), "kept messages are not the contiguous first ones"
    assert n - per_chunk <= len(ks) < n
    with AnyReader([bag]) as r:
        assert sum(1 for _ in r.messages()) == len(ks)
    res = info(bag)
    assert res["metadata_message_count"] == res["message_count"] == len(ks)
    # a second repair finds nothing to do
    again = repair(bag)
    assert again["files"][0]["was_complete"] and again["message_count"] == len(ks)


def test_chunk_interval_bounds_what_a_kill_loses(tmp_path, types):
    """With a slow topic the chunk is closed by time: after the interval, a kill loses nothing written before."""
    bag = tmp_path / "slow"
    p = _child(f"""
        w = BagWriter({str(bag)!r}, types=types, chunk_size=1 << 30, chunk_interval_s=0.2)
        w.add_topic("/state", "torsion_msgs/msg/State")
        for k in range(20):
            w.write("/state", T0_NS + k * 1000, state_cdr(types, k))
            time.sleep(0.03)
        time.sleep(0.25)
        w.write("/state", T0_NS + 10**9, state_cdr(types, 20))   # closes the chunk holding 0..20
        print("written", flush=True)
        time.sleep(60)
    """)
    assert p.stdout.readline().strip() == "written", p.stderr.read()
    os.kill(p.pid, signal.SIGKILL)
    p.wait(10)
    repair(bag)
    assert _indices(bag) == list(range(21))


def _check_full(bag: Path, err_text: str, written: int, types) -> None:
    assert "failed" in err_text
    kept = info(bag)["message_count"]
    assert f"keeps {kept} of {written} messages" in err_text
    ks = _indices(bag)
    assert ks == list(range(kept))
    assert written - (CHUNK // _state_size(types) + 2) <= kept < written
    assert (bag / "metadata.yaml").is_file()


def test_disk_full_on_small_tmpfs(tmp_path, types):
    mnt = Path(f"/tmp/torsion-bag-tmpfs-{uuid.uuid4().hex[:8]}")
    mnt.mkdir()
    try:
        r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=512k", "tmpfs", str(mnt)],
                           capture_output=True, text=True)
        if r.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here ({r.stderr.strip()}); the RLIMIT_FSIZE test covers disk full")
        try:
            bag = mnt / "full"
            written = 0
            with pytest.raises(BagWriteError, match="disk full") as exc:
                w = BagWriter(bag, types=types, chunk_size=CHUNK)
                w.add_topic("/state", "torsion_msgs/msg/State")
                for k in range(100_000):
                    w.write("/state", T0_NS + k * 1000, state_cdr(types, k))
                    written += 1
            written += 1  # the write that failed had been accepted into the open chunk
            _check_full(bag, str(exc.value), written, types)
            with pytest.raises(BagWriteError, match="disk full"):
                w.write("/state", T0_NS, state_cdr(types, 0))  # the writer stays failed, says why
        finally:
            subprocess.run(["umount", str(mnt)], check=False)
    finally:
        mnt.rmdir()


def test_disk_full_as_file_size_limit(tmp_path, types):
    bag = tmp_path / "limited"
    p = _child(f"""
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (300_000, resource.RLIM_INFINITY))
        w = BagWriter({str(bag)!r}, types=types, chunk_size={CHUNK})
        w.add_topic("/state", "torsion_msgs/msg/State")
        n = 0
        try:
            for k in range(100_000):
                n += 1
                w.write("/state", T0_NS + k * 1000, state_cdr(types, k))
        except BagWriteError as err:
            print(json.dumps({{"written": n, "error": str(err), "errno": err.errno}}), flush=True)
    """)
    out, errout = p.communicate(timeout=60)
    assert out.strip(), errout
    res = json.loads(out)
    assert "file size limit reached" in res["error"]
    _check_full(bag, res["error"], res["written"], types)
