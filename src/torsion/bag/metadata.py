"""rosbag2 ``metadata.yaml`` (version 9) and QoS profiles, ROS-free.

What rosbag2 (Jazzy) requires is in docs/bag-format.md; :func:`build` produces
exactly those keys, :func:`load` reads and validates them. QoS profiles use
rosbags' :class:`rosbags.interfaces.Qos` and its v9 serializer
(``dump_qos_v9``), so the YAML is the one ``ros2 bag`` writes.
"""
from __future__ import annotations

import contextlib
import enum
import io
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final, TypeVar

import yaml
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos

from .errors import BagMetadataError

VERSION: Final = 9
STORAGE_ID = "mcap"
ROS_DISTRO = "jazzy"
#: rmw's infinite duration as rosbag2 writes it
INFINITE = QosTime(9223372036, 854775807)
_E = TypeVar("_E", bound=enum.Enum)

REQUIRED_KEYS = ("version", "storage_identifier", "duration", "starting_time", "message_count",
                 "topics_with_message_count", "compression_format", "compression_mode",
                 "relative_file_paths", "files", "custom_data", "ros_distro")
TOPIC_KEYS = ("name", "type", "serialization_format", "offered_qos_profiles", "type_description_hash")


def default_qos(depth: int = 100, reliable: bool = True, transient_local: bool = False) -> Qos:
    return Qos(QosHistory.KEEP_LAST, int(depth),
               QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
               QosDurability.TRANSIENT_LOCAL if transient_local else QosDurability.VOLATILE,
               INFINITE, INFINITE, QosLiveliness.AUTOMATIC, INFINITE, False)


def _enum(enum_cls: type[_E], value: Any, what: str) -> _E:
    if isinstance(value, enum_cls):
        return value
    if isinstance(value, int):
        return enum_cls(value)
    name = getattr(value, "name", value)
    try:
        return enum_cls.__members__[str(name).upper()]
    except KeyError:
        raise BagMetadataError(f"QoS {what} {value!r} is not one of {sorted(enum_cls.__members__)}") from None


def _time(value: Any) -> QosTime:
    if value is None:
        return INFINITE
    if isinstance(value, QosTime):
        return value
    if isinstance(value, Mapping):
        return QosTime(int(value["sec"]), int(value["nsec"]))
    ns = getattr(value, "nanoseconds", None)  # rclpy Duration (duck-typed: no rclpy import)
    if ns is not None:
        if ns <= 0 or ns >= 9223372036854775807:
            return INFINITE
        return QosTime(int(ns // 1_000_000_000), int(ns % 1_000_000_000))
    raise BagMetadataError(f"QoS duration {value!r} is neither {{sec, nsec}} nor a Duration")


def to_qos(profile: Any) -> Qos:
    """One QoS profile from a rosbags Qos, a rosbag2-style mapping (missing keys get
    defaults) or an rclpy ``QoSProfile`` (duck-typed)."""
    if isinstance(profile, Qos):
        return profile
    d = default_qos()
    if isinstance(profile, Mapping):
        get = profile.get
    else:
        def get(key: str, default: Any = None) -> Any:
            return getattr(profile, key, default)
    return Qos(
        _enum(QosHistory, get("history", d.history), "history"),
        int(get("depth", d.depth)),
        _enum(QosReliability, get("reliability", d.reliability), "reliability"),
        _enum(QosDurability, get("durability", d.durability), "durability"),
        _time(get("deadline", None)), _time(get("lifespan", None)),
        _enum(QosLiveliness, get("liveliness", d.liveliness), "liveliness"),
        _time(get("liveliness_lease_duration", None)),
        bool(get("avoid_ros_namespace_conventions", False)))


def to_qos_list(qos: Any) -> list[Qos]:
    """None -> [default_qos()]; one profile or a sequence of them -> list of Qos."""
    if qos is None:
        return [default_qos()]
    if isinstance(qos, str):
        return parse_qos(qos)
    if isinstance(qos, (list, tuple)) and not isinstance(qos, Qos):
        return [to_qos(q) for q in qos]
    return [to_qos(qos)]


def qos_yaml(qos: Sequence[Qos]) -> str:
    """The ``offered_qos_profiles`` string of an MCAP channel (YAML list of maps)."""
    return yaml.safe_dump(dump_qos_v9(list(qos)), default_flow_style=False, sort_keys=False).strip()


@dataclass
class TopicInfo:
    name: str
    msgtype: str
    type_hash: str
    qos: list[Qos]
    count: int = 0
    serialization_format: str = "cdr"


@dataclass
class FileInfo:
    path: str  # relative to the bag folder
    start_ns: int = 0
    end_ns: int = 0
    count: int = 0

    @property
    def duration_ns(self) -> int:
        return max(0, self.end_ns - self.start_ns) if self.count else 0


#: custom_data entries a bag also holds as MCAP metadata records (record name -> the record's key):
#: ``torsion bag repair`` puts them back into a metadata.yaml it rebuilds (torsion.runs.recipe)
CUSTOM_DATA_RECORDS = {"torsion.recipe": "json"}


@dataclass
class BagInfo:
    topics: list[TopicInfo]
    files: list[FileInfo]
    compression_format: str = ""
    compression_mode: str = ""
    custom_data: dict[str, str] = field(default_factory=dict)
    ros_distro: str = ROS_DISTRO

    @property
    def count(self) -> int:
        return sum(f.count for f in self.files)

    @property
    def start_ns(self) -> int:
        starts = [f.start_ns for f in self.files if f.count]
        return min(starts) if starts else 0

    @property
    def end_ns(self) -> int:
        ends = [f.end_ns for f in self.files if f.count]
        return max(ends) if ends else 0


def build(info: BagInfo) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping of ``info`` (metadata version 9)."""
    start = info.start_ns
    return {
        "version": VERSION,
        "storage_identifier": STORAGE_ID,
        "duration": {"nanoseconds": max(0, info.end_ns - start)},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": info.count,
        "topics_with_message_count": [
            {"topic_metadata": {"name": t.name, "type": t.msgtype,
                                "serialization_format": t.serialization_format,
                                "offered_qos_profiles": dump_qos_v9(list(t.qos)),
                                "type_description_hash": t.type_hash},
             "message_count": t.count}
            for t in info.topics],
        "compression_format": info.compression_format,
        "compression_mode": info.compression_mode,
        "relative_file_paths": [f.path for f in info.files],
        "files": [{"path": f.path, "starting_time": {"nanoseconds_since_epoch": f.start_ns},
                   "duration": {"nanoseconds": f.duration_ns}, "message_count": f.count}
                  for f in info.files],
        "custom_data": dict(info.custom_data),
        "ros_distro": info.ros_distro,
    }


def dumps(info: BagInfo, top_key: bool = True) -> str:
    body = build(info)
    return yaml.safe_dump({"rosbag2_bagfile_information": body} if top_key else body,
                          default_flow_style=False, sort_keys=False)


def write(folder: Path, info: BagInfo) -> None:
    """Write ``folder/metadata.yaml`` atomically (tmp file + rename).

    Raises:
        OSError: the file could not be written (the old one, if any, is intact).
    """
    path = Path(folder) / "metadata.yaml"
    tmp = path.with_suffix(".yaml.tmp")
    data = dumps(info).encode()
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
        os.replace(tmp, path)
    except OSError:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def load(folder: Path) -> dict[str, Any]:
    """Read and validate ``folder/metadata.yaml``; returns the bagfile information mapping.

    Raises:
        BagMetadataError: missing file, bad YAML, missing key, version other than 9, storage not mcap.
    """
    path = Path(folder) / "metadata.yaml"
    if not path.is_file():
        if Path(folder).is_dir() and not any(Path(folder).glob("*.mcap")):
            raise BagMetadataError(f"{folder} is not a bag folder: it holds neither metadata.yaml nor a .mcap file")
        raise BagMetadataError(f"{folder} is not a bag: it has no metadata.yaml "
                               f"(a folder from a killed recorder: run 'torsion bag repair {folder}')")
    try:
        doc = yaml.safe_load(path.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as err:
        raise BagMetadataError(f"{path} is not valid YAML: {err}") from err
    if not isinstance(doc, dict) or "rosbag2_bagfile_information" not in doc:
        raise BagMetadataError(f"{path} lacks the top key rosbag2_bagfile_information")
    info = doc["rosbag2_bagfile_information"]
    if not isinstance(info, dict):
        raise BagMetadataError(f"{path}: rosbag2_bagfile_information is not a mapping")
    if "version" not in info:
        raise BagMetadataError(f"{path}: the key 'version' is missing")
    if info["version"] != VERSION:
        raise BagMetadataError(f"{path}: metadata version {info['version']!r} is not supported "
                               f"(this reader reads version {VERSION}, what ros2 bag in Jazzy writes)")
    missing = [k for k in REQUIRED_KEYS if k not in info]
    if missing:
        raise BagMetadataError(f"{path}: key(s) {missing} missing (rosbag2 refuses such a file)")
    if info["storage_identifier"] != STORAGE_ID:
        raise BagMetadataError(f"{path}: storage_identifier {info['storage_identifier']!r}; "
                               f"only {STORAGE_ID!r} bags are supported")
    for i, entry in enumerate(info["topics_with_message_count"] or []):
        tm = entry.get("topic_metadata", {}) if isinstance(entry, dict) else {}
        lacking = [k for k in TOPIC_KEYS if k not in tm]
        if lacking:
            raise BagMetadataError(f"{path}: topics_with_message_count[{i}].topic_metadata lacks {lacking}")
    return info


def yaml_text(obj: Any) -> str:
    buf = io.StringIO()
    yaml.safe_dump(obj, buf, default_flow_style=False, sort_keys=False)
    return buf.getvalue()


__all__ = ["VERSION", "STORAGE_ID", "ROS_DISTRO", "BagInfo", "TopicInfo", "FileInfo", "build", "dumps",
           "write", "load", "default_qos", "to_qos", "to_qos_list", "qos_yaml"]
