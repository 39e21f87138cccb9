"""Read rosbag2 MCAP bags (a bag folder or a lone ``.mcap``), ROS-free.

    from torsion.bag import read_messages, info, field_arrays

    for m in read_messages("bags/run1", topics=["state"]):
        m.topic, m.msgtype, m.log_time_ns, m.publish_time_ns, m.cdr   # raw
        m.message                                                     # decoded (rosbags)

    a = field_arrays("bags/run1", "state", ["sample_index", "position[0]"])
    a["sample_index"], a["position[0]"], a["log_time_ns"], a["publish_time_ns"]

Messages are decoded with a rosbags typestore built from the bag's own
schemas (no installed message package needed). Files are checked when the bag
is opened: a folder needs a valid ``metadata.yaml`` (version 9, all keys
rosbag2 needs) and every file it names; each MCAP file needs its footer and
summary (a killed recorder's file lacks them: :class:`BagTruncatedError` says
to run ``torsion bag repair``).
"""
from __future__ import annotations

import os
import re
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from mcap.reader import SeekingReader
from rosbags.typesys.store import Typestore

from . import metadata as md
from .errors import BagError, BagFormatError, BagTruncatedError
from .msgdefs import typestore_from_schemas
from .repair import FOOTER_LEN, MAGIC, summary_crc_problem


def _check_mcap(path: Path) -> None:
    """Magic at both ends, and the summary CRC its footer names."""
    try:
        size = path.stat().st_size
        with open(path, "rb") as fh:
            head = fh.read(8)
            fh.seek(max(0, size - 8))
            tail = fh.read(8)
            if head != MAGIC:
                raise BagFormatError(f"{path} is not an MCAP file (no MCAP magic at its start)")
            if size < 16 + FOOTER_LEN or tail != MAGIC:
                raise BagTruncatedError(f"{path} is truncated: it ends without the MCAP footer ({size} bytes), "
                                        f"e.g. its recorder was killed; run 'torsion bag repair {path}'")
            fh.seek(size - 8 - FOOTER_LEN + 9)
            summary_start = int.from_bytes(fh.read(8), "little")
            fh.seek(summary_start if 8 <= summary_start < size else size - 8 - FOOTER_LEN)
            crc_problem = summary_crc_problem(fh.read(), size)
    except OSError as err:
        raise BagFormatError(f"cannot read {path}: {err.strerror}") from err
    if crc_problem:
        raise BagFormatError(f"{path} is corrupt: {crc_problem}; run 'torsion bag repair {path}'")


def _one_line(err: BaseException) -> str:
    return " ".join(f"{type(err).__name__}: {err}".split())


class BagMessage:
    """One recorded message: raw CDR with both times; ``message`` decodes it on first use."""

    __slots__ = ("topic", "msgtype", "log_time_ns", "publish_time_ns", "cdr", "_store", "_decoded")

    def __init__(self, topic: str, msgtype: str, log_time_ns: int, publish_time_ns: int, cdr: bytes,
                 store: Typestore) -> None:
        self.topic = topic
        self.msgtype = msgtype
        self.log_time_ns = log_time_ns
        self.publish_time_ns = publish_time_ns
        self.cdr = cdr
        self._store = store
        self._decoded: Any = None

    @property
    def message(self) -> Any:
        if self._decoded is None:
            self._decoded = self._store.deserialize_cdr(self.cdr, self.msgtype)
        return self._decoded

    def __iter__(self) -> Iterator[Any]:
        return iter((self.topic, self.msgtype, self.log_time_ns, self.publish_time_ns, self.cdr, self.message))

    def __repr__(self) -> str:
        return (f"BagMessage({self.topic!r}, {self.msgtype!r}, log_time_ns={self.log_time_ns}, "
                f"publish_time_ns={self.publish_time_ns}, {len(self.cdr)} bytes)")


class Bag:
    """An opened bag: its files, its metadata.yaml (for folders) and a typestore of its schemas."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self.metadata: dict[str, Any] | None = None
        if self.path.is_dir():
            self.metadata = md.load(self.path)
            self.files = [self.path / p for p in self.metadata["relative_file_paths"]]
            missing = [str(p) for p in self.files if not p.is_file()]
            if missing:
                raise BagFormatError(f"{self.path}/metadata.yaml names file(s) that are not there: {missing}")
        elif self.path.is_file():
            self.files = [self.path]
        else:
            raise BagFormatError(f"{self.path} does not exist")
        self._summaries = []
        schemas: dict[str, tuple[str, str, str]] = {}
        for f in self.files:
            _check_mcap(f)
            with open(f, "rb") as fh:
                try:
                    summary = SeekingReader(fh).get_summary()
                except Exception as err:  # noqa: BLE001 - any failure here means a broken footer/summary
                    raise BagTruncatedError(f"{f}: the MCAP summary cannot be read ({_one_line(err)}); "
                                            f"run 'torsion bag repair'") from err
            if summary is None:
                raise BagTruncatedError(f"{f} has no MCAP summary; run 'torsion bag repair'")
            self._summaries.append(summary)
            try:
                for s in summary.schemas.values():
                    schemas.setdefault(s.name, (s.name, s.encoding, s.data.decode()))
            except UnicodeDecodeError as err:
                raise BagFormatError(f"{f}: a schema is not UTF-8 text ({_one_line(err)})") from err
        self.typestore = typestore_from_schemas(schemas.values())

    def topics(self) -> dict[str, dict[str, Any]]:
        """name -> {type, count, type_hash, offered_qos_profiles} from the MCAP summaries."""
        out: dict[str, dict[str, Any]] = {}
        for summary in self._summaries:
            counts = summary.statistics.channel_message_counts if summary.statistics else {}
            for cid, ch in summary.channels.items():
                schema = summary.schemas.get(ch.schema_id)
                t = out.setdefault(ch.topic, {"type": schema.name if schema else "", "count": 0,
                                              "type_hash": ch.metadata.get("topic_type_hash", ""),
                                              "serialization_format": ch.message_encoding,
                                              "offered_qos_profiles": ch.metadata.get("offered_qos_profiles", "")})
                t["count"] += counts.get(cid, 0)
        return out

    def resolve(self, topic: str) -> str:
        """``topic`` as named in the bag: 'state' finds '/state' and vice versa."""
        names = self.topics()
        if topic in names:
            return topic
        alt = topic[1:] if topic.startswith("/") else "/" + topic
        return alt if alt in names else topic

    def time_range_ns(self) -> tuple[int, int]:
        stats = [s.statistics for s in self._summaries if s.statistics and s.statistics.message_count]
        if not stats:
            return 0, 0
        return min(s.message_start_time for s in stats), max(s.message_end_time for s in stats)

    def messages(self, topics: Iterable[str] | str | None = None, start_ns: int | None = None,
                 end_ns: int | None = None) -> Iterator[BagMessage]:
        """Messages in log-time order (per file, files in order), log time in [start_ns, end_ns)."""
        if isinstance(topics, str):
            topics = [topics]
        topics = [self.resolve(t) for t in topics] if topics is not None else None
        store = self.typestore
        for f in self.files:
            with open(f, "rb") as fh:
                reader = SeekingReader(fh, validate_crcs=True)  # a flipped bit must not pass as data
                it = reader.iter_messages(topics=topics, starting_at=start_ns, ending_before=end_ns,
                                          log_time_order=True)
                while True:
                    try:
                        schema, channel, msg = next(it)
                    except StopIteration:
                        break
                    except Exception as err:  # noqa: BLE001 - a chunk that does not decode or check
                        raise BagFormatError(f"{f}: a chunk is corrupt ({_one_line(err)}); 'torsion bag repair "
                                             f"{f}' keeps the chunks before it") from err
                    yield BagMessage(channel.topic, schema.name if schema else "", msg.log_time,
                                     msg.publish_time, msg.data, store)


def open_bag(path: str | os.PathLike[str]) -> Bag:
    return Bag(path)


def read_messages(bag: str | os.PathLike[str] | Bag, topics: Iterable[str] | str | None = None,
                  start_ns: int | None = None, end_ns: int | None = None) -> Iterator[BagMessage]:
    """Every message of ``bag`` (a folder, a lone .mcap or an opened :class:`Bag`), optionally some topics."""
    b = bag if isinstance(bag, Bag) else Bag(bag)
    return b.messages(topics, start_ns, end_ns)


def info(bag: str | os.PathLike[str]) -> dict[str, Any]:
    """What ``ros2 bag info`` shows, as a dict (see ``torsion bag info --json``)."""
    b = Bag(bag)
    start, end = b.time_range_ns()
    topics = b.topics()
    meta = b.metadata or {}
    return {
        "path": str(b.path),
        "version": meta.get("version"),
        "storage_identifier": meta.get("storage_identifier", "mcap"),
        "ros_distro": meta.get("ros_distro"),
        "files": [{"path": str(f), "size_bytes": f.stat().st_size,
                   "chunks": len(s.chunk_indexes),
                   "compression": sorted({c.compression or "none" for c in s.chunk_indexes}),
                   "message_count": s.statistics.message_count if s.statistics else 0}
                  for f, s in zip(b.files, b._summaries)],
        "size_bytes": sum(f.stat().st_size for f in b.files),
        "start_ns": start,
        "end_ns": end,
        "duration_s": (end - start) / 1e9,
        "message_count": sum(t["count"] for t in topics.values()),
        "metadata_message_count": meta.get("message_count"),
        "custom_data": meta.get("custom_data") or {},
        "topics": [{"name": name, **t} for name, t in topics.items()],
    }


_FIELD = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)(?:\[(-?\d+)\])?$")


def _getter(path: str) -> Callable[[Any], Any]:
    steps: list[tuple[str, int | None]] = []
    for part in path.split("."):
        m = _FIELD.match(part)
        if not m:
            raise BagError(f"field path {path!r}: {part!r} is not name or name[index]")
        steps.append((m.group(1), None if m.group(2) is None else int(m.group(2))))

    def get(msg: Any) -> Any:
        v = msg
        for name, idx in steps:
            v = getattr(v, name)
            if idx is not None:
                v = v[idx]
        return v
    return get


def field_arrays(bag: str | os.PathLike[str] | Bag, topic: str, fields: Sequence[str]) -> dict[str, np.ndarray]:
    """numpy arrays of fields of one topic, e.g. ``["sample_index", "position[0]", "header.stamp.sec"]``.

    Always included: ``log_time_ns`` and ``publish_time_ns`` (int64).
    ``header.stamp`` as a field gives the stamp in ns (int64).

    Raises:
        BagError: a field path that does not exist in the message type, or a topic not in the bag.
    """
    b = bag if isinstance(bag, Bag) else Bag(bag)
    topic = b.resolve(topic)
    if topic not in b.topics():
        raise BagError(f"topic {topic!r} is not in {b.path}; it has {sorted(b.topics())}")
    getters: list[Callable[[Any], Any]] = []
    for f in fields:
        if f.endswith("stamp") and "[" not in f:
            base = _getter(f)

            def stamp_ns(msg: Any, base: Callable[[Any], Any] = base) -> int:
                s = base(msg)
                return int(s.sec) * 1_000_000_000 + int(s.nanosec)
            getters.append(stamp_ns)
        else:
            getters.append(_getter(f))
    cols: list[list[Any]] = [[] for _ in fields]
    log, pub = [], []
    for m in b.messages([topic]):
        msg = m.message
        for col, g in zip(cols, getters):
            try:
                col.append(g(msg))
            except (AttributeError, IndexError) as err:
                raise BagError(f"field {fields[cols.index(col)]!r} of {m.msgtype} on {topic!r}: {err}") from err
        log.append(m.log_time_ns)
        pub.append(m.publish_time_ns)
    out = {f: np.asarray(c) for f, c in zip(fields, cols)}
    out["log_time_ns"] = np.asarray(log, dtype=np.int64)
    out["publish_time_ns"] = np.asarray(pub, dtype=np.int64)
    return out


__all__ = ["Bag", "BagMessage", "open_bag", "read_messages", "info", "field_arrays"]
