"""rosbags storage backend that writes MCAP through the ``mcap`` library (cf. rosbags' ``storage_mcap.py``).

:class:`McapStorage` is plugged into ``rosbags.rosbag2.Writer`` in place of
rosbags' own MCAP backend, which omits the channels' ``topic_type_hash``,
stores log time as publish time, has a fixed 1 MiB chunk, buffers in user
space and cannot split files. Per bag folder it writes ``<name>_0.mcap``,
``<name>_1.mcap``, ... (profile ``ros2``): schemas ``pkg/msg/Type`` /
``ros2msg`` (full definitions), channels ``cdr`` with metadata
``offered_qos_profiles`` and ``topic_type_hash``, chunks (optionally zstd),
message and chunk indexes, statistics, the ``rosbag2`` metadata record and
summary offsets; a new file repeats every schema and channel.

Crash safety: :class:`_FdStream` hands every record group to the kernel with
an unbuffered ``os.write``, so what a killed process leaves is exactly the
closed chunks plus at most a partial last one (``torsion.bag.repair`` closes
such a file). Chunks are closed by size (``chunk_size``) and at least every
``chunk_interval_s``.
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from importlib.metadata import version as _pkg_version
from pathlib import Path
from typing import cast

from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from rosbags.interfaces import Connection
from rosbags.rosbag2.enums import CompressionMode

from . import metadata as md

LIBRARY = f"torsion-bag (mcap {_pkg_version('mcap')}, rosbags {_pkg_version('rosbags')})"


class _FdStream:
    """Unbuffered binary sink for mcap.Writer: every write goes to the kernel at once."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self.pos = 0

    def write(self, data: bytes | memoryview) -> int:
        view = memoryview(data)
        while view.nbytes:
            n = os.write(self.fd, view)
            self.pos += n
            view = view[n:]
        return len(data)

    def tell(self) -> int:
        return self.pos

    def flush(self) -> None:
        pass

    def close(self) -> None:
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1


@dataclass
class StorageOptions:
    """How the files are written (BagWriter's options of the same names)."""

    chunk_size: int
    chunk_interval_s: float
    compression: str
    max_file_size: int
    max_file_duration_ns: int
    #: MCAP metadata records (name -> string map) written at the start of every file
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)


class _McapFile:
    """One ``<name>_<i>.mcap`` being written through mcap.Writer."""

    def __init__(self, path: Path, opts: StorageOptions) -> None:
        self.path = path
        self.stream = _FdStream(path)
        self.writer = McapWriter(self.stream,  # type: ignore[arg-type]  # duck-typed: mcap calls write/tell/flush
                                 chunk_size=opts.chunk_size,
                                 compression=CompressionType.ZSTD if opts.compression == "zstd"
                                 else CompressionType.NONE)
        self.writer.start(profile="ros2", library=LIBRARY)
        for name, data in opts.metadata.items():   # first: a killed writer's file still has them
            self.writer.add_metadata(name, data)
        self.info = md.FileInfo(path.name)
        self.counts: dict[int, int] = {}
        self.chunk_started = time.monotonic()


class McapStorage:
    """rosbags storage plugin (its ``StorageWriter`` protocol) on top of the mcap library.

    Beyond the protocol, BagWriter calls :meth:`write_message` (log and
    publish time apart), :meth:`should_split` / :meth:`split`,
    :meth:`flush_chunk`, :meth:`finish_file` and, after a failed write,
    :meth:`abandon_file`.
    """

    def __init__(self, path: Path, compression: CompressionMode, *, options: StorageOptions) -> None:
        self.folder = Path(path)
        self.opts = options
        if compression == CompressionMode.STORAGE:
            self.opts.compression = "zstd"
        self.schemas: dict[str, tuple[str, str]] = {}  # msgtype -> (encoding, text)
        self.channels: list[tuple[Connection, dict[str, str]]] = []
        self.files: list[_McapFile] = []
        self.file: _McapFile | None = None
        self._schema_ids: dict[str, int] = {}
        self._channel_ids: dict[int, int] = {}  # connection id -> channel id in the current file
        self._open_next()

    # -- rosbags protocol ----------------------------------------------------------
    def add_msgtype(self, connection: Connection) -> None:
        enc = "ros2msg" if connection.msgdef.format.name == "MSG" else "ros2idl"
        self.schemas[connection.msgtype] = (enc, connection.msgdef.data)
        self._register_schema(connection.msgtype)

    def add_connection(self, connection: Connection, offered_qos_profiles: str) -> None:
        meta = {"offered_qos_profiles": offered_qos_profiles, "topic_type_hash": connection.digest}
        self.channels.append((connection, meta))
        self._register_channel(connection, meta)

    def write(self, connection: Connection, timestamp: int, data: bytes | memoryview) -> None:
        self.write_message(connection.id, timestamp, timestamp, data)

    def close(self, version: int, metadata: str) -> None:  # pragma: no cover - BagWriter closes
        raise NotImplementedError("BagWriter closes the storage with finish_file()")

    def abort(self) -> None:
        if self.file is not None:
            self.file.stream.close()

    # -- files -------------------------------------------------------------------
    def _open_next(self) -> None:
        path = self.folder / f"{self.folder.name}_{len(self.files)}.mcap"
        self.file = _McapFile(path, self.opts)
        self.files.append(self.file)
        self._schema_ids.clear()
        self._channel_ids.clear()
        for msgtype in self.schemas:
            self._register_schema(msgtype)
        for conn, meta in self.channels:
            self._register_channel(conn, meta)

    def _register_schema(self, msgtype: str) -> None:
        enc, text = self.schemas[msgtype]
        self._schema_ids[msgtype] = self._current().writer.register_schema(msgtype, enc, text.encode())

    def _register_channel(self, conn: Connection, meta: dict[str, str]) -> None:
        f = self._current()
        cid = f.writer.register_channel(conn.topic, "cdr", self._schema_ids[conn.msgtype], meta)
        self._channel_ids[conn.id] = cid
        f.counts.setdefault(cid, 0)

    def _current(self) -> _McapFile:
        """The file being written (None only after finish_file/abandon_file, when nothing writes)."""
        return cast(_McapFile, self.file)

    def write_message(self, conn_id: int, log_time_ns: int, publish_time_ns: int, data: bytes | memoryview) -> None:
        f = self._current()
        cid = self._channel_ids[conn_id]
        f.writer.add_message(cid, log_time_ns, data, publish_time_ns)  # type: ignore[arg-type]  # any buffer: mcap only takes len() and writes it
        info = f.info
        if info.count == 0:
            info.start_ns = info.end_ns = log_time_ns
        elif log_time_ns < info.start_ns:
            info.start_ns = log_time_ns
        elif log_time_ns > info.end_ns:
            info.end_ns = log_time_ns
        info.count += 1
        f.counts[cid] += 1
        now = time.monotonic()
        if now - f.chunk_started >= self.opts.chunk_interval_s:
            f.writer.flush()
            f.chunk_started = now

    def channel_id(self, conn_id: int) -> int:
        """The MCAP channel id of a rosbags connection in the current file."""
        return self._channel_ids.get(conn_id, conn_id)

    def flush_chunk(self) -> None:
        """Close the open chunk now (its messages are then on disk, safe from a kill)."""
        self._current().writer.flush()

    def abandon_file(self) -> _McapFile | None:
        """After a failed write: close the current file's descriptor as it is and forget it."""
        f, self.file = self.file, None
        if f is not None:
            f.stream.close()
        return f

    def should_split(self) -> bool:
        f = self.file
        if f is None or f.info.count == 0:
            return False
        if self.opts.max_file_size and f.stream.pos >= self.opts.max_file_size:
            return True
        return bool(self.opts.max_file_duration_ns and
                    f.info.end_ns - f.info.start_ns >= self.opts.max_file_duration_ns)

    def finish_file(self, serialized_metadata: str) -> None:
        f = self._current()
        f.writer.add_metadata("rosbag2", {"serialized_metadata": serialized_metadata})
        f.writer.finish()
        f.stream.close()
        # the finished file's writer goes: it holds an index entry per chunk written (~400 B each, two
        # chunks a second at 1 kHz: 3 MiB an hour), which a split is there to bound; path, info and
        # counts stay
        f.writer = cast(McapWriter, None)
        self.file = None

    def split(self, serialized_metadata: str) -> None:
        self.finish_file(serialized_metadata)
        self._open_next()


__all__ = ["McapStorage", "StorageOptions", "LIBRARY"]
