"""Scan MCAP files record by record and repair bags whose writer was killed (ROS-free).

:func:`scan` walks a (possibly truncated) MCAP file with the mcap library's
record parsers, checks every chunk's CRC and finds the end of the last
complete data record. :func:`repair_file` truncates what follows (a partial
chunk) and appends what a closed file has: the ``rosbag2`` metadata record,
DataEnd, the summary (schemas, channels, statistics, chunk and metadata
indexes, summary offsets) and the footer, all serialized by ``mcap.records``.
It works in place, so it also closes a file on a full disk (the truncated
partial chunk makes room). :func:`repair` does that for every file of a bag
and rebuilds ``metadata.yaml`` from the chunks, as ``ros2 bag reindex`` does.
"""
from __future__ import annotations

import io
import os
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.data_stream import ReadDataStream, RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Message,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.stream_reader import get_chunk_data_stream
from rosbags.interfaces import Qos

from . import metadata as md
from .errors import BagFormatError, BagMetadataError

MAGIC = b"\x89MCAP0\r\n"
#: opcode, length, summary_start, summary_offset_start, summary_crc; then the closing magic
FOOTER_LEN = 1 + 8 + 8 + 8 + 4


def summary_crc_problem(tail: bytes, file_size: int) -> str:
    """Why the summary CRC of a closed file does not match ('' when it does or the file has none).

    ``tail``: the file's last bytes, from at least its footer's ``summary_start`` to the end.
    """
    if len(tail) < FOOTER_LEN + 8:
        return "no footer"
    footer = tail[-8 - FOOTER_LEN:-8]
    summary_start = int.from_bytes(footer[9:17], "little")
    crc = int.from_bytes(footer[25:29], "little")
    if crc == 0 or summary_start == 0:
        return ""
    begin = len(tail) - (file_size - summary_start)
    if not 0 <= begin <= len(tail) - 8 - FOOTER_LEN:
        return f"its footer points the summary at byte {summary_start}, outside the file"
    if zlib.crc32(tail[begin:-8 - 4]) != crc:
        return "its summary does not match the summary CRC (corrupt bytes after the data)"
    return ""


@dataclass
class ScanResult:
    path: Path
    size: int = 0
    header: Header | None = None
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    chunk_indexes: list[ChunkIndex] = field(default_factory=list)
    metadata: list[tuple[MetadataIndex, Metadata]] = field(default_factory=list)
    counts: dict[int, int] = field(default_factory=dict)  # channel id -> messages
    message_count: int = 0
    start_ns: int = 0
    end_ns: int = 0
    #: offset just after the last complete data-section record worth keeping
    good_end: int = 8
    #: message indexes to write after good_end (the last chunk's, if its own were cut off)
    missing_indexes: list[MessageIndex] = field(default_factory=list)
    complete: bool = False
    problem: str = ""

    @property
    def counts_by_topic(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for cid, n in self.counts.items():
            ch = self.channels.get(cid)
            if ch is not None:
                out[ch.topic] = out.get(ch.topic, 0) + n
        return out

    def _definition(self, opcode: int, stream: ReadDataStream) -> bool:
        """Read a Schema or Channel record (whether in a chunk or not); False for any other opcode."""
        if opcode == Opcode.SCHEMA:
            s = Schema.read(stream)
            self.schemas[s.id] = s
        elif opcode == Opcode.CHANNEL:
            c = Channel.read(stream)
            self.channels[c.id] = c
        else:
            return False
        return True

    def _message(self, msg: Message) -> None:
        if self.message_count == 0:
            self.start_ns = self.end_ns = msg.log_time
        else:
            self.start_ns = min(self.start_ns, msg.log_time)
            self.end_ns = max(self.end_ns, msg.log_time)
        self.message_count += 1
        self.counts[msg.channel_id] = self.counts.get(msg.channel_id, 0) + 1


def _parse_chunk(res: ScanResult, chunk: Chunk) -> dict[int, MessageIndex]:
    """Account for a chunk's records; return the message indexes it implies. Raises on corruption."""
    stream, length = get_chunk_data_stream(chunk, validate_crc=True)
    indexes: dict[int, MessageIndex] = {}
    msgs: list[Message] = []
    while stream.count < length:
        offset = stream.count
        opcode = stream.read1()
        rec_len = stream.read8()
        if res._definition(opcode, stream):
            pass
        elif opcode == Opcode.MESSAGE:
            m = Message.read(stream, rec_len)
            msgs.append(m)
            index = indexes.setdefault(m.channel_id, MessageIndex(channel_id=m.channel_id, records=[]))
            index.records.append((m.log_time, offset))
        else:
            stream.read(rec_len)
    for m in msgs:
        res._message(m)
    return indexes


def scan(path: str | os.PathLike[str], limit: int | None = None) -> ScanResult:
    """Read an MCAP file sequentially and describe what of it is intact.

    ``limit``: treat the file as if it ended at this byte offset.

    Raises:
        BagFormatError: not an MCAP file (bad magic).
    """
    path = Path(path)
    res = ScanResult(path)
    with open(path, "rb") as fh:
        data = fh.read() if limit is None else fh.read(limit)
    res.size = len(data)
    if data[:8] != MAGIC:
        raise BagFormatError(f"{path} is not an MCAP file (it does not start with the MCAP magic)")
    pos = 8
    last_chunk: ChunkIndex | None = None
    expected_idx: dict[int, MessageIndex] = {}
    in_summary = False
    while True:
        if pos + 9 > len(data):
            res.problem = "file ends without a footer" if pos == len(data) else f"partial record at byte {pos}"
            break
        opcode = data[pos]
        length = int.from_bytes(data[pos + 1:pos + 9], "little")
        end = pos + 9 + length
        if end > len(data):
            res.problem = (f"record (opcode 0x{opcode:02x}) at byte {pos} is cut off "
                           f"({len(data) - pos} of {9 + length} bytes)")
            break
        stream = ReadDataStream(io.BytesIO(data[pos + 9:end]))
        try:
            if opcode == Opcode.FOOTER:
                Footer.read(stream)
                res.complete = data[end:end + 8] == MAGIC and in_summary and end + 8 == len(data)
                if not res.complete:
                    res.problem = "footer without DataEnd or closing magic"
                elif crc_problem := summary_crc_problem(data, len(data)):
                    res.complete, res.problem = False, crc_problem  # good_end is the DataEnd: rebuild the summary
                break
            if in_summary:
                pos = end
                continue
            if opcode == Opcode.HEADER:
                res.header = Header.read(stream)
            elif res._definition(opcode, stream):
                pass
            elif opcode == Opcode.MESSAGE:
                res._message(Message.read(stream, length))
            elif opcode == Opcode.CHUNK:
                chunk = Chunk.read(stream)
                # a chunk is only kept once it parsed and its CRC matched
                snapshot = (dict(res.schemas), dict(res.channels), dict(res.counts), res.message_count,
                            res.start_ns, res.end_ns)
                try:
                    expected_idx = _parse_chunk(res, chunk)
                except Exception as err:  # noqa: BLE001 - any decode failure means a corrupt chunk
                    (res.schemas, res.channels, res.counts, res.message_count, res.start_ns,
                     res.end_ns) = snapshot
                    res.problem = f"chunk at byte {pos} is corrupt ({err})"
                    break
                last_chunk = ChunkIndex(
                    message_start_time=chunk.message_start_time, message_end_time=chunk.message_end_time,
                    chunk_start_offset=pos, chunk_length=9 + length, message_index_offsets={},
                    message_index_length=0, compression=chunk.compression, compressed_size=len(chunk.data),
                    uncompressed_size=chunk.uncompressed_size)
                res.chunk_indexes.append(last_chunk)
                res.missing_indexes = list(expected_idx.values())
            elif opcode == Opcode.MESSAGE_INDEX:
                mi = MessageIndex.read(stream)
                if last_chunk is not None:
                    last_chunk.message_index_offsets[mi.channel_id] = pos
                    last_chunk.message_index_length += 9 + length
                    res.missing_indexes = [m for m in res.missing_indexes if m.channel_id != mi.channel_id]
            elif opcode == Opcode.METADATA:
                meta = Metadata.read(stream)
                res.metadata.append((MetadataIndex(offset=pos, length=9 + length, name=meta.name), meta))
            elif opcode == Opcode.DATA_END:
                in_summary = True
                res.good_end = pos
                pos = end
                continue
        except Exception as err:  # noqa: BLE001 - a record that does not parse ends the intact part
            res.problem = f"record (opcode 0x{opcode:02x}) at byte {pos} does not parse ({err})"
            break
        pos = end
        res.good_end = pos
    if res.header is None and not res.problem:
        res.problem = "no MCAP header record"
    return res


def repair_file(path: str | os.PathLike[str], *, limit: int | None = None,
                serialized_metadata: str | None = None) -> ScanResult:
    """Close an MCAP file whose writer died: truncate the partial tail, append summary and footer.

    A complete file is left as it is. ``limit`` cuts the file at that offset
    first (to drop chunks when even the summary does not fit). ``serialized_metadata`` (the rosbag2
    metadata YAML) is embedded as the ``rosbag2`` metadata record if the file
    has none; by default it is built from the file itself.

    Returns:
        the scan of what was kept.
    Raises:
        BagFormatError: not an MCAP file, or not even its header is intact.
        OSError: the file cannot be written.
    """
    res = scan(path, limit)
    if res.complete:
        return res
    if res.header is None:
        raise BagFormatError(f"{path}: not even the MCAP header is intact ({res.problem}); nothing to repair")
    if not any(meta.name == "rosbag2" for _, meta in res.metadata):
        text = serialized_metadata if serialized_metadata is not None else \
            md.dumps(bag_info_from_scans([res], Path(path).parent), top_key=False)
        res.metadata.append((MetadataIndex(offset=0, length=0, name="rosbag2"),
                             Metadata(name="rosbag2", metadata={"serialized_metadata": text})))
    with open(path, "r+b") as fh:
        fh.truncate(res.good_end)
        fh.seek(res.good_end)
        data = RecordBuilder()
        for mi in res.missing_indexes:
            if res.chunk_indexes:
                res.chunk_indexes[-1].message_index_offsets[mi.channel_id] = res.good_end + data.count
            before = data.count
            mi.write(data)
            if res.chunk_indexes:
                res.chunk_indexes[-1].message_index_length += data.count - before
        for idx, meta in res.metadata:
            if idx.length == 0:  # not yet in the file
                idx.offset = res.good_end + data.count
                before = data.count
                meta.write(data)
                idx.length = data.count - before
        DataEnd(data_section_crc=0).write(data)
        summary_start = res.good_end + data.count
        summary = RecordBuilder()
        offsets: list[SummaryOffset] = []

        def group(opcode: Opcode, records: list[Any]) -> None:
            if not records:
                return
            start = summary.count
            for r in records:
                r.write(summary)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + start,
                                         group_length=summary.count - start))

        group(Opcode.SCHEMA, list(res.schemas.values()))
        group(Opcode.CHANNEL, list(res.channels.values()))
        group(Opcode.STATISTICS, [Statistics(
            attachment_count=0, channel_count=len(res.channels), channel_message_counts=dict(res.counts),
            chunk_count=len(res.chunk_indexes), message_count=res.message_count,
            message_end_time=res.end_ns, message_start_time=res.start_ns, metadata_count=len(res.metadata),
            schema_count=len(res.schemas))])
        group(Opcode.CHUNK_INDEX, res.chunk_indexes)
        group(Opcode.METADATA_INDEX, [idx for idx, _ in res.metadata])
        summary_offset_start = summary_start + summary.count
        for o in offsets:
            o.write(summary)
        summary_bytes = summary.end()
        crc = zlib.crc32(summary_bytes)
        crc = zlib.crc32(bytes([Opcode.FOOTER]) + (20).to_bytes(8, "little") + summary_start.to_bytes(8, "little")
                         + summary_offset_start.to_bytes(8, "little"), crc)
        footer = RecordBuilder()
        Footer(summary_start=summary_start, summary_offset_start=summary_offset_start, summary_crc=crc).write(footer)
        fh.write(data.end() + summary_bytes + footer.end() + MAGIC)
        fh.flush()
    res.complete = True
    return res


def _qos_of(channel: Channel) -> list[Qos]:
    text = channel.metadata.get("offered_qos_profiles", "")
    try:
        return md.to_qos_list(text) if text else []
    except Exception:  # noqa: BLE001 - an unreadable QoS string is kept out rather than fatal
        return []


def bag_info_from_scans(scans: list[ScanResult], folder: Path) -> md.BagInfo:
    """metadata.yaml contents rebuilt from the chunks of each file."""
    from .msgdefs import MessageTypes

    topics: dict[str, md.TopicInfo] = {}
    types: MessageTypes | None = None
    files = []
    for res in scans:
        for cid, ch in res.channels.items():
            schema = res.schemas.get(ch.schema_id)
            msgtype = schema.name if schema else ""
            t = topics.get(ch.topic)
            if t is None:
                h = ch.metadata.get("topic_type_hash", "")
                if not h and msgtype:
                    types = types or MessageTypes()
                    try:
                        h = types.rihs01(msgtype)
                    except Exception:  # noqa: BLE001 - a type unknown here keeps an empty hash
                        h = ""
                t = topics[ch.topic] = md.TopicInfo(ch.topic, msgtype, h, _qos_of(ch), 0, ch.message_encoding)
            t.count += res.counts.get(cid, 0)
        rel = os.path.relpath(res.path, folder)
        files.append(md.FileInfo(rel, res.start_ns, res.end_ns, res.message_count))
    return md.BagInfo(topics=list(topics.values()), files=files)


def _file_index(p: Path) -> tuple[int, str]:
    stem = p.stem
    tail = stem.rsplit("_", 1)[-1]
    return (int(tail) if tail.isdigit() else 1 << 30, p.name)


#: the space a BagWriter holds in the bag folder while writing (see torsion.bag.writer); a killed writer leaves it
RESERVE_NAME = ".reserve"


def _metadata_problem(folder: Path, info: md.BagInfo) -> tuple[str, dict[str, Any] | None]:
    """Why ``folder/metadata.yaml`` does not describe the files as scanned ('' when it does), and its content."""
    try:
        prev = md.load(folder)
    except BagMetadataError as err:
        return ("missing" if not (folder / "metadata.yaml").is_file() else str(err)), None
    want = md.build(info)
    for key in ("relative_file_paths", "message_count", "starting_time", "duration"):
        if prev.get(key) != want[key]:
            return f"its {key} differs from the files'", prev
    if [(f.get("path"), f.get("message_count")) for f in prev.get("files") or []] != \
            [(f["path"], f["message_count"]) for f in want["files"]]:
        return "its files differ", prev
    have = {(t["topic_metadata"]["name"], t["topic_metadata"]["type"], t.get("message_count"))
            for t in prev.get("topics_with_message_count") or []}
    if have != {(t["topic_metadata"]["name"], t["topic_metadata"]["type"], t["message_count"])
                for t in want["topics_with_message_count"]}:
        return "its topics or counts differ from the files'", prev
    return "", prev


def repair(bag: str | os.PathLike[str]) -> dict[str, Any]:
    """Repair a bag folder (every .mcap, then metadata.yaml) or a lone .mcap file.

    Complete files are left as they are; ``metadata.yaml`` is rebuilt from the
    chunks only when it is missing, unreadable or does not match the files. A
    ``.reserve`` file a killed writer left in the folder is removed.

    Returns a report: per file ``path``, ``was_complete``, ``problem``,
    ``messages``, ``bytes_dropped``; and ``message_count``, ``complete`` (every
    file was complete and metadata.yaml matched: nothing was changed but a
    leftover .reserve), ``metadata_written``, ``metadata_problem`` (why it was
    rebuilt), ``reserve_removed``.

    Raises:
        BagFormatError: no MCAP files, or a file that is not MCAP.
    """
    bag = Path(bag)
    if bag.is_file():
        paths, folder = [bag], None
    elif bag.is_dir():
        paths = sorted(bag.glob("*.mcap"), key=_file_index)
        folder = bag
        if not paths:
            raise BagFormatError(f"{bag} is not a bag folder: it holds no .mcap file; nothing to repair")
    else:
        raise BagFormatError(f"{bag} does not exist")
    report: dict[str, Any] = {"bag": str(bag), "files": []}
    scans = []
    for p in paths:
        before = scan(p)
        res = repair_file(p)
        scans.append(res)
        report["files"].append({"path": str(p), "was_complete": before.complete, "problem": before.problem,
                                "messages": res.message_count,
                                "bytes_dropped": 0 if before.complete else before.size - before.good_end})
    report["message_count"] = sum(s.message_count for s in scans)
    report.update(metadata_written=False, metadata_problem="", reserve_removed=False)
    if folder is not None:
        info = bag_info_from_scans(scans, folder)
        problem, prev = _metadata_problem(folder, info)
        if problem:
            if prev is not None:
                info.custom_data = dict(prev.get("custom_data") or {})
                info.compression_format = prev.get("compression_format", "")
                info.compression_mode = prev.get("compression_mode", "")
            for res in scans:      # custom_data the writer also keeps as MCAP records (a run's recipe)
                for _, meta in res.metadata:
                    key = md.CUSTOM_DATA_RECORDS.get(meta.name)
                    if key is not None and key in meta.metadata:
                        info.custom_data.setdefault(meta.name, meta.metadata[key])
            md.write(folder, info)
            report.update(metadata_written=True, metadata_problem=problem)
        reserve = folder / RESERVE_NAME
        if reserve.is_file():
            reserve.unlink()
            report["reserve_removed"] = True
    report["complete"] = all(f["was_complete"] for f in report["files"]) and not report["metadata_written"]
    return report


__all__ = ["ScanResult", "scan", "summary_crc_problem", "FOOTER_LEN", "repair_file", "repair", "bag_info_from_scans",
           "RESERVE_NAME"]
