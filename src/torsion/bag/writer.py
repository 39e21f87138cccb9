"""Write rosbag2 bags (metadata version 9, MCAP storage) from raw CDR, ROS-free.

Usage (a node's callback, a script with arrays, a test)::

    from torsion.bag import BagWriter

    with BagWriter("bags/run1") as bag:              # creates bags/run1/ (must not exist)
        bag.add_topic("state", "torsion_msgs/msg/State", qos=CONTROL_QOS)
        bag.write("state", log_time_ns, cdr_bytes)   # publish time = log time
        bag.write("state", log_time_ns, cdr_bytes, publish_time_ns=t_ns)
    # on close: summary + statistics in each .mcap, metadata.yaml written

``add_topic(name, msgtype, qos=None)``: ``msgtype`` is ``pkg/msg/Type`` (or
``pkg/Type``); ``qos`` one profile or a list (an rclpy ``QoSProfile``, a
rosbag2-style mapping, or a rosbags ``Qos``; default reliable, volatile,
keep-last 100). The full message definition and the RIHS01 type hash come from
:class:`torsion.bag.msgdefs.MessageTypes` (installed ``.msg``/``.json`` files).
Topics may be added at any time, also after messages were written.

``write(topic, log_time_ns, cdr, publish_time_ns=None)``: ``cdr`` is the
serialized message exactly as it went over DDS (encapsulation header first).
``log_time_ns`` is the receive time (ns since the epoch, or simulated time);
``publish_time_ns`` is when it was sent (the recorder gives the DDS source
timestamp, as rosbag2 does) and defaults to ``log_time_ns``, as in rosbag2's
``Writer.write(topic, data, time)``. A header stamp stays in the message.

Order: messages are written in the order given, and should be given in
log-time order, so that a reader going front to back through a file sees log
times that never decrease. A stream that is only nearly in order (several DDS
subscriptions drained one after the other) is put in order with
``order_window_s`` > 0: messages are then held and written in log-time order
once ``release(until_ns)`` says nothing older will come, or once a message
``order_window_s`` newer has arrived (checked each eighth of the window); ``flush()`` and ``close()`` write all that
is held. A message older than one already written is still written (nothing
is dropped) and counted in ``late_messages``.

Options: ``chunk_size`` (bytes of uncompressed messages per MCAP chunk),
``chunk_interval_s`` (a chunk is closed at least this often, so a killed
writer loses at most that much), ``compression`` ('' or 'zstd': zstd chunks),
``max_file_size`` (bytes) and ``max_file_duration_s`` (split into
``<name>_1.mcap``, ...; 0 = never), ``custom_data`` (metadata.yaml's map), ``mcap_metadata`` (MCAP
metadata records, name -> string map, written at the start of every ``.mcap`` file, so a killed
writer's files keep them), ``reserve_bytes`` (a file
``.reserve`` of this size is held in the bag folder while writing and deleted
on a full disk, so that the summary and metadata.yaml still fit; deleted on
close too, and by ``torsion bag repair`` when a killed writer left it),
``order_window_s`` (above).

Layout (what ``ros2 bag info/play`` and Foxglove expect, docs/bag-format.md):
folder ``<name>/`` with ``metadata.yaml`` and ``<name>_0.mcap`` (profile
``ros2``); schemas ``pkg/msg/Type`` / ``ros2msg`` with full definitions;
channels ``cdr`` with metadata ``offered_qos_profiles`` and
``topic_type_hash``; a ``rosbag2`` metadata record (``serialized_metadata``);
chunk indexes, message indexes, statistics and summary offsets. Connections
are managed by ``rosbags.rosbag2.Writer`` (path checks, QoS serialization,
duplicate detection); the MCAP files by :mod:`torsion.bag.storage_mcap`, the
``mcap`` library's ``Writer`` plugged in as rosbags' storage backend (why not
rosbags' own: see there).

Crash safety: the file is written with unbuffered ``os.write`` calls, one per
record group, so what the kernel has is exactly the closed chunks plus at most
a partial last one (and what was held for ordering); ``torsion.bag.repair``
rebuilds the summary and
metadata.yaml from the chunks. A failed write (disk full, file size limit)
raises :class:`BagWriteError` after truncating the partial chunk and closing
the file with a summary and metadata.yaml: every message of every closed chunk
is kept, and the error says how many were lost.
"""
from __future__ import annotations

import bisect
import collections
import contextlib
import errno
import os
import signal
from functools import partial
from pathlib import Path
from types import TracebackType
from typing import Any, cast

from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Rosbag2Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
from rosbags.rosbag2.errors import WriterError

from . import metadata as md
from .errors import BagError, BagTypeError, BagWriteError
from .msgdefs import MessageTypes
from .repair import RESERVE_NAME, repair_file, scan
from .storage_mcap import McapStorage, StorageOptions


class _Rosbag2Writer(Rosbag2Writer):
    """rosbags' rosbag2 writer with the mcap-library storage (see module docstring)."""


class BagWriter:
    """A rosbag2 bag being written (see the module docstring for the API and the layout)."""

    def __init__(self, path: str | os.PathLike[str], *, chunk_size: int = 256 * 1024,
                 chunk_interval_s: float = 1.0, compression: str = "",
                 max_file_size: int = 0, max_file_duration_s: float = 0.0,
                 custom_data: dict[str, str] | None = None,
                 mcap_metadata: dict[str, dict[str, str]] | None = None,
                 types: MessageTypes | None = None, reserve_bytes: int = 64 * 1024,
                 order_window_s: float = 0.0) -> None:
        if compression not in ("", "zstd"):
            raise BagError(f"compression {compression!r} is not one of '', 'zstd'")
        if chunk_size <= 0 or chunk_interval_s <= 0:
            raise BagError(f"chunk_size ({chunk_size}) and chunk_interval_s ({chunk_interval_s}) must be > 0")
        self.path = Path(path)
        self.types = types or MessageTypes()
        if not order_window_s >= 0:
            raise BagError(f"order_window_s ({order_window_s}) must be >= 0")
        self._opts = StorageOptions(int(chunk_size), float(chunk_interval_s), compression, int(max_file_size),
                                    int(max_file_duration_s * 1e9),
                                    {str(k): {str(a): str(b) for a, b in v.items()} for k, v in
                                     (mcap_metadata or {}).items()})
        if "rosbag2" in self._opts.metadata:
            raise BagError("mcap_metadata: 'rosbag2' is the writer's own record (rosbag2's metadata)")
        try:
            self._rb = _Rosbag2Writer(self.path, version=md.VERSION, storage_plugin=StoragePlugin.MCAP)
        except WriterError as err:
            raise BagError(str(err)) from err
        self._rb.STORAGE_PLUGINS = {  # a partial of a StorageWriter class
            StoragePlugin.MCAP: partial(McapStorage, options=self._opts)}  # type: ignore[dict-item]

        if compression == "zstd":
            self._rb.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        for k, v in (custom_data or {}).items():
            self._rb.set_custom_data(str(k), str(v))
        self._topics: dict[str, tuple[int, md.TopicInfo]] = {}
        self._order_window_ns = int(order_window_s * 1e9)
        # held for ordering, per connection, each queue in log-time order:
        # (log, seq, connection id, topic info, publish time, cdr)
        self._held: dict[int, collections.deque[tuple[int, int, int, md.TopicInfo, int, bytes | memoryview]]] = {}
        self._n_held = 0
        self._seq = 0
        self._newest_ns = -(1 << 63)           # newest log time given while holding
        self._window_check_ns = -(1 << 63)     # next newest log time at which the window is applied
        self._last_ns = -(1 << 63)             # log time of the last message written
        #: messages written although one with a later log time was already in the file
        self.late_messages = 0
        self._storage: McapStorage | None = None
        self._closed = False
        self.error: BagWriteError | None = None
        self._reserve: Path | None = None
        self._open(int(reserve_bytes))

    # -- API ---------------------------------------------------------------------
    def add_topic(self, name: str, msgtype: str, qos: Any = None) -> None:
        """Register a topic (see module docstring). Raises BagTypeError for an unknown type."""
        self._check_open()
        if name in self._topics:
            if self._topics[name][1].msgtype != self.types.ensure(msgtype):
                raise BagTypeError(f"topic {name!r} already added with type {self._topics[name][1].msgtype}")
            return
        msgtype = self.types.ensure(msgtype)
        profiles = md.to_qos_list(qos)
        rihs01 = self.types.rihs01(msgtype)
        try:
            conn = self._rb.add_connection(name, msgtype, msgdef=self.types.definition(msgtype), rihs01=rihs01,
                                           offered_qos_profiles=profiles)
        except OSError as err:
            self._fail(err)
        self._topics[name] = (conn.id, md.TopicInfo(name, msgtype, rihs01, profiles))

    def has_topic(self, name: str) -> bool:
        return name in self._topics

    def write(self, topic: str, log_time_ns: int, cdr: bytes | memoryview,
              publish_time_ns: int | None = None) -> None:
        """Append one message (see module docstring). Raises BagWriteError when the disk is full."""
        try:
            conn_id, tinfo = self._topics[topic]
        except KeyError:
            self._check_open()
            raise BagTypeError(f"topic {topic!r} was not added (add_topic first)") from None
        log = int(log_time_ns)
        pub = log if publish_time_ns is None else int(publish_time_ns)
        if not self._order_window_ns and not self._n_held:
            self._put(conn_id, tinfo, log, pub, cdr, 0)
            return
        self._check_open()
        q = self._held.get(conn_id)
        if q is None:
            q = self._held[conn_id] = collections.deque()
        entry = (log, self._seq, conn_id, tinfo, pub, cdr)
        self._seq += 1
        if q and log < q[-1][0]:  # out of order within its topic too (rare): keep the queue sorted
            bisect.insort(q, entry)
        else:
            q.append(entry)
        self._n_held += 1
        if log > self._newest_ns:
            self._newest_ns = log
            if self._order_window_ns and log >= self._window_check_ns:
                self._window_check_ns = log + self._order_window_ns // 8
                self.release(log - self._order_window_ns)

    def release(self, until_ns: int | None = None) -> None:
        """Write every held message with log time <= ``until_ns`` (all of them: None), in log-time order."""
        if not self._n_held:
            return
        out = []
        for q in self._held.values():
            while q and (until_ns is None or q[0][0] <= until_ns):
                out.append(q.popleft())
        if len(self._held) > 1:
            out.sort()  # sorted runs, one per topic: about linear; (log, seq) decide, seq is unique
        self._n_held -= len(out)
        left = len(out)
        for log, _, conn_id, tinfo, pub, cdr in out:
            left -= 1
            self._put(conn_id, tinfo, log, pub, cdr, left)

    def _put(self, conn_id: int, tinfo: md.TopicInfo, log: int, pub: int, cdr: bytes | memoryview,
             queued: int) -> None:
        st = cast(McapStorage, self._storage)  # None once closed: the AttributeError below says so
        pending = 1 + queued + self._n_held  # until counted, a failure loses these (this one, the held)
        try:
            st.write_message(conn_id, log, pub, cdr)
            tinfo.count += 1
            pending -= 1
            if log < self._last_ns:
                self.late_messages += 1
            else:
                self._last_ns = log
            if st.should_split():
                st.split(self._serialized())
                md.write(self.path, self.info())
        except OSError as err:
            self._fail(err, pending)
        except AttributeError:
            self._check_open()
            raise

    def flush(self) -> None:
        """Write what is held and close the open chunk now (its messages are then safe from a kill)."""
        self._check_open()
        self.release()
        try:
            cast(McapStorage, self._storage).flush_chunk()
        except OSError as err:
            self._fail(err)

    def info(self) -> md.BagInfo:
        """What the bag holds so far (counts per topic and per file)."""
        files = [f.info for f in (self._storage.files if self._storage else [])]
        return md.BagInfo(topics=[t for _, t in self._topics.values()], files=files,
                          custom_data=dict(self._rb.custom_data))

    @property
    def message_count(self) -> int:
        """Messages written (not counting those held for ordering)."""
        return sum(t.count for _, t in self._topics.values())

    @property
    def held_count(self) -> int:
        """Messages held for ordering, not yet written."""
        return self._n_held

    @property
    def oldest_held_ns(self) -> int | None:
        """Log time of the oldest message held for ordering (None: none held)."""
        return min((q[0][0] for q in self._held.values() if q), default=None)

    def counts(self) -> dict[str, int]:
        """Messages written per topic."""
        return {name: t.count for name, (_, t) in self._topics.items()}

    @property
    def files(self) -> list[Path]:
        return [f.path for f in self._storage.files] if self._storage else []

    def close(self) -> None:
        """Finish the open file (summary, statistics) and write metadata.yaml. Idempotent."""
        if self._closed:
            return
        st = self._storage
        if st is not None and st.file is not None:
            self.release()
        self._closed = True
        if st is None or st.file is None:
            return
        try:
            st.finish_file(self._serialized())
            md.write(self.path, self.info())
            self._drop_reserve()
        except OSError as err:
            self._closed = False
            self._fail(err)

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self.error is None:
            self.close()

    # -- internals -------------------------------------------------------------------
    def _open(self, reserve_bytes: int) -> None:
        try:
            self._rb.open()
            self._make_reserve(reserve_bytes)
        except WriterError as err:
            raise BagError(str(err)) from err
        except OSError as err:
            raise BagWriteError(err.errno, f"cannot create bag {self.path}: {err.strerror}") from err
        self._storage = cast("McapStorage | None", self._rb.storage)  # the plugin registered above

    def _recount(self) -> None:
        st = cast(McapStorage, self._storage)
        for conn_id, t in self._topics.values():
            cid = st.channel_id(conn_id)
            t.count = sum(f.counts.get(cid, 0) for f in st.files)

    def _serialized(self) -> str:
        return md.dumps(self.info(), top_key=False)

    def _check_open(self) -> None:
        if self.error is not None:
            raise self.error
        if self._closed or self._storage is None:
            raise BagError(f"bag {self.path} is closed")

    def _fail(self, err: OSError, pending: int = 0) -> None:
        """A write failed: keep every closed chunk, close the file with a summary, raise BagWriteError.

        The reserve file is deleted first, to make room for the summary and
        metadata.yaml. If they still do not fit (a per-file size limit), the
        last chunk is dropped, then the one before, until they fit; the error
        says how many messages were lost in all.
        """
        st = cast(McapStorage, self._storage)
        f = st.file
        written = self.message_count + pending  # pending: the message whose write failed
        self._drop_reserve()
        note = ""
        limit = None
        if f is not None:
            st.abandon_file()
            while True:
                try:
                    result = repair_file(f.path, limit=limit)
                    f.info.count, f.info.start_ns, f.info.end_ns = result.message_count, result.start_ns, result.end_ns
                    f.counts = {cid: result.counts.get(cid, 0) for cid in f.counts}
                    self._recount()
                    md.write(self.path, self.info())
                    break
                except OSError as rerr:
                    again = scan(f.path, limit)
                    if not again.chunk_indexes:
                        note = (f"; closing the file failed too ({rerr.strerror}): "
                                f"run 'torsion bag repair {self.path}' when there is space")
                        break
                    limit = again.chunk_indexes[-1].chunk_start_offset
        kept = self.message_count
        self._closed = True
        reason = "disk full" if err.errno in (errno.ENOSPC, errno.EDQUOT) else \
            "file size limit reached" if err.errno == errno.EFBIG else (err.strerror or str(err))
        self.error = BagWriteError(
            err.errno, f"writing bag {self.path} failed: {reason}; the bag is closed and keeps "
                       f"{kept} of {written} messages ({written - kept} lost: the unfinished chunk"
                       f"{' and chunks dropped to fit the summary' if limit is not None else ''}){note}")
        raise self.error from err

    def _make_reserve(self, size: int) -> None:
        if size <= 0:
            return
        path = self.path / RESERVE_NAME
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        try:
            try:
                os.posix_fallocate(fd, 0, size)
            except OSError as err:
                if err.errno in (errno.ENOSPC, errno.EFBIG, errno.EDQUOT):
                    raise
                os.write(fd, b"\0" * size)
        finally:
            os.close(fd)
        self._reserve = path

    def _drop_reserve(self) -> None:
        if self._reserve is not None:
            with contextlib.suppress(OSError):
                self._reserve.unlink()
            self._reserve = None


def ignore_sigxfsz() -> None:
    """Make a file-size limit (RLIMIT_FSIZE) an EFBIG error instead of killing the process."""
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)


__all__ = ["BagWriter", "ignore_sigxfsz"]
