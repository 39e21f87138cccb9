"""Fuzzed bags: a recorded bag cut at any byte, or with bytes flipped anywhere, read and repaired.

Reading (``info`` and every message decoded) gives either exactly the recorded messages or a BagError
(BagFormatError, BagTruncatedError: one line, says to run ``torsion bag repair`` where that helps). Repair
(``torsion bag repair``) gives either a BagFormatError (nothing to repair: the MCAP magic or header is gone) or
a bag that opens and decodes, holding only recorded messages, in order; after a cut, the first k of them with
every chunk closed before the cut (a closed chunk is never lost). A second repair finds nothing to do.
"""
from __future__ import annotations

import functools
import shutil
import tempfile
from pathlib import Path

import pytest
from bagmsgs import T0_NS, make_types, state_cdr
from fuzzing import examples
from hypothesis import given, settings
from hypothesis import strategies as st

from torsion.bag import BagError, BagFormatError, BagWriter, info, read_messages, repair, scan

N_MESSAGES = 120
CHUNK = 2048


@functools.cache
def _recorded() -> dict[str, tuple[bytes, list[tuple[int, bytes]], list[int]]]:
    """Per compression: the closed .mcap's bytes, its messages (log time, cdr) and each chunk's end offset."""
    types = make_types()
    out = {}
    for comp in ("", "zstd"):
        with tempfile.TemporaryDirectory(prefix="torsion-fuzz-bag-") as tmp:
            bag = Path(tmp) / f"rec{comp or 'none'}"
            w = BagWriter(bag, types=types, chunk_size=CHUNK, chunk_interval_s=1e9, compression=comp)
            w.add_topic("/state", "torsion_msgs/msg/State")
            msgs = [(T0_NS + k * 1000, state_cdr(types, k)) for k in range(N_MESSAGES)]
            for t, cdr in msgs:
                w.write("/state", t, cdr)
            w.close()
            f = next(bag.glob("*.mcap"))
            s = scan(f)
            assert s.complete and len(s.chunk_indexes) >= 4
            ends = [c.chunk_start_offset + c.chunk_length for c in s.chunk_indexes]
            out[comp] = (f.read_bytes(), msgs, ends)
    return out


@pytest.fixture(scope="module")
def recorded():
    return _recorded()


def _read_all(path: Path) -> list[tuple[int, bytes]]:
    info(path)
    got = []
    for m in read_messages(path):
        m.message  # noqa: B018 - decodes
        got.append((m.log_time_ns, bytes(m.cdr)))
    return got


def _check_read(path: Path, msgs) -> None:
    try:
        got = _read_all(path)
    except BagError as err:
        assert "\n" not in str(err)
        return
    assert got == msgs, "a corrupted bag read without an error gave other messages"


def _check_repair(path: Path, msgs) -> list[tuple[int, bytes]] | None:
    try:
        repair(path)
    except BagFormatError as err:
        assert "\n" not in str(err)
        return None
    got = _read_all(path)
    idx = [msgs.index(m) for m in got]  # only recorded messages (ValueError otherwise)
    assert idx == sorted(idx), "repaired messages out of order"
    assert repair(path)["complete"], "a second repair still found something to do"
    return got


def _as_bag(tmp_path_factory, data: bytes, folder: bool) -> Path:
    d = tmp_path_factory.mktemp("fz")
    f = d / "b_0.mcap"
    f.write_bytes(data)
    return d if folder else f


@settings(max_examples=examples(60))
@given(comp=st.sampled_from(["", "zstd"]), frac=st.floats(0.0, 1.0), folder=st.booleans())
def test_cut_bag(tmp_path_factory, comp, frac, folder):
    data, msgs, ends = _recorded()[comp]
    cut = int(frac * len(data))
    path = _as_bag(tmp_path_factory, data[:cut], folder)
    _check_read(path, msgs)
    got = _check_repair(path, msgs)
    if cut < 8:
        assert got is None
        return
    if got is not None:
        assert got == msgs[:len(got)], "after a cut the kept messages are not the first ones"
        closed = sum(1 for e in ends if e <= cut)
        s = scan(path if path.is_file() else next(path.glob("*.mcap")))
        assert len(s.chunk_indexes) >= closed, f"cut at {cut}: {closed} closed chunks, {len(s.chunk_indexes)} kept"


@settings(max_examples=examples(80))
@given(comp=st.sampled_from(["", "zstd"]), flips=st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(0, 7)),
                                                          min_size=1, max_size=3), folder=st.booleans())
def test_flipped_bag(tmp_path_factory, comp, flips, folder):
    data, msgs, _ = _recorded()[comp]
    bad = bytearray(data)
    for frac, bit in flips:
        bad[min(int(frac * len(bad)), len(bad) - 1)] ^= 1 << bit
    path = _as_bag(tmp_path_factory, bytes(bad), folder)
    _check_read(path, msgs)
    _check_repair(path, msgs)


def test_repair_of_a_folder_bag_keeps_its_metadata_readable(tmp_path_factory, recorded):
    data, msgs, ends = recorded[""]
    path = _as_bag(tmp_path_factory, data[:ends[1] + 10], True)
    got = _check_repair(path, msgs)
    assert got is not None and len(got) >= 1
    shutil.rmtree(path)


@pytest.mark.parametrize("where", ["schema", "statistics"])
def test_flip_in_the_summary_is_found_and_repaired(tmp_path_factory, recorded, where):
    """Found by test_flipped_bag: repair took a file with a corrupt summary for complete (it skipped the
    summary records), while the reader failed on it or read the corrupt copy: repair now checks the footer's
    summary CRC and rebuilds the summary; the reader checks it too."""
    data, msgs, _ = recorded[""]
    summary_start = int.from_bytes(data[-8 - 29 + 9:-8 - 29 + 17], "little")
    bad = bytearray(data)
    at = data.index(b"torsion_msgs/msg/State", summary_start) + 2 if where == "schema" else \
        data.index(bytes([0x0B]), summary_start) + 9 + 8  # statistics: message_count
    bad[at] ^= 0x01
    path = _as_bag(tmp_path_factory, bytes(bad), False)
    with pytest.raises(BagFormatError, match="summary"):
        _read_all(path)
    assert not scan(path).complete
    assert _check_repair(path, msgs) == msgs
