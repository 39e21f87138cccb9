"""Message definitions, RIHS01 type hashes and typestores for bags (ROS-free).

:class:`MessageTypes` answers, for a ROS 2 message type ``pkg/msg/Type``:

- ``definition(msgtype)``: the full ``ros2msg`` text rosbag2 embeds in an MCAP
  schema: the type's own ``.msg`` file followed by each dependency once, each
  after a line of 80 ``=`` and ``MSG: pkg/Type``. The texts are the installed
  ``share/<pkg>/msg/<Type>.msg`` files (found on ``AMENT_PREFIX_PATH``, the
  venv prefix, then the repository's own message packages), as rosbag2's
  ``LocalMessageDefinitionSource`` does; a type without a file falls back to
  the definition rosbags' ROS2_JAZZY typestore generates.
- ``rihs01(msgtype)``: the ``RIHS01_<sha256>`` type description hash, read from
  the ``<Type>.json`` type description rosidl installs next to the ``.msg``;
  where there is none it is computed by rosbags (``Typestore.hash_rihs01``),
  which implements the same algorithm (tests check both agree).
- ``has_header(msgtype)``: whether the first field is a ``std_msgs/Header``
  (then the header stamp is the message's publish time in a bag).

:func:`typestore_from_schemas` builds a rosbags typestore from the schemas of
a bag itself, so a bag decodes without any installed message package.
"""
from __future__ import annotations

import json
import os
import struct
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any, cast

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from .errors import BagTypeError

#: the line between a definition and each of its dependencies
DELIMITER = "=" * 80
REPO_ROOT = Path(__file__).resolve().parents[3]


def default_share_dirs() -> list[Path]:
    """share/ folders to look for ``<pkg>/msg/<Type>.msg`` in, in order."""
    dirs: list[Path] = []
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            dirs.append(Path(prefix) / "share")
    dirs.append(Path(sys.prefix) / "share")
    dirs.append(REPO_ROOT / "install" / "torsion_msgs" / "share")
    seen: set[Path] = set()
    out = []
    for d in dirs:
        if d not in seen and d.is_dir():
            seen.add(d)
            out.append(d)
    return out


def split_msgtype(msgtype: str) -> tuple[str, str]:
    parts = msgtype.split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise BagTypeError(f"message type {msgtype!r} is not of the form pkg/msg/Type")


def normalize(msgtype: str) -> str:
    """``pkg/Type`` or ``pkg/msg/Type`` -> ``pkg/msg/Type``."""
    pkg, name = split_msgtype(msgtype)
    return f"{pkg}/msg/{name}"


def _names_in(node: Any) -> Iterable[str]:
    """Message type names referenced by a rosbags field type tree."""
    if isinstance(node, str):
        if "/" in node:
            yield node
        return
    if isinstance(node, tuple):
        for item in node:
            yield from _names_in(item)


def join_definitions(main_text: str, deps: list[tuple[str, str]]) -> str:
    """The rosbag2 ``ros2msg`` schema text: main text, then ``MSG: pkg/Type`` sections."""
    parts = [main_text.rstrip("\n")]
    for name, text in deps:
        parts.append(f"{DELIMITER}\nMSG: {name}\n{text.rstrip(chr(10))}")
    return "\n".join(parts) + "\n"


class MessageTypes:
    """Definitions and hashes of ROS 2 message types (see module docstring)."""

    def __init__(self, share_dirs: list[Path] | None = None) -> None:
        self.share_dirs = list(share_dirs) if share_dirs is not None else default_share_dirs()
        self.typestore: Typestore = get_typestore(Stores.ROS2_JAZZY)
        self._definitions: dict[str, str] = {}
        self._hashes: dict[str, str] = {}

    # -- files -------------------------------------------------------------
    def msg_file(self, msgtype: str) -> Path | None:
        pkg, name = split_msgtype(msgtype)
        for share in self.share_dirs:
            f = share / pkg / "msg" / f"{name}.msg"
            if f.is_file():
                return f
        f = REPO_ROOT / pkg / "msg" / f"{name}.msg"
        if f.is_file() and (REPO_ROOT / pkg / "package.xml").is_file():
            return f
        return None

    def ensure(self, msgtype: str) -> str:
        """Make ``msgtype`` (and what it references) known to the typestore; return its full name."""
        msgtype = normalize(msgtype)
        todo = [msgtype]
        seen: set[str] = set()
        while todo:
            t = todo.pop()
            if t in seen:
                continue
            seen.add(t)
            if t not in self.typestore.fielddefs:
                f = self.msg_file(t)
                if f is None:
                    raise BagTypeError(f"no definition for message type {t!r}: no {split_msgtype(t)[1]}.msg "
                                       f"under {[str(d) for d in self.share_dirs]} and not a ROS 2 Jazzy type")
                self.typestore.register(get_types_from_msg(f.read_text(), t))
            _, fields = self.typestore.fielddefs[t]
            for _, ftype in fields:
                todo.extend(normalize(n) for n in _names_in(ftype))
        return msgtype

    # -- answers -------------------------------------------------------------
    def definition(self, msgtype: str) -> str:
        msgtype = self.ensure(msgtype)
        if msgtype in self._definitions:
            return self._definitions[msgtype]
        generated, _ = self.typestore.generate_msgdef(msgtype, ros_version=2)
        sections = generated.split(f"{DELIMITER}\n")
        gen_main = sections[0]
        deps: list[tuple[str, str]] = []
        for sec in sections[1:]:
            head, _, body = sec.partition("\n")
            name = head.removeprefix("MSG: ").strip()
            f = self.msg_file(name)
            deps.append((name, f.read_text() if f is not None else body))
        f = self.msg_file(msgtype)
        text = join_definitions(f.read_text() if f is not None else gen_main, deps)
        self._definitions[msgtype] = text
        return text

    def rihs01(self, msgtype: str) -> str:
        msgtype = self.ensure(msgtype)
        if msgtype in self._hashes:
            return self._hashes[msgtype]
        h = self.installed_rihs01(msgtype) or self.typestore.hash_rihs01(msgtype)
        self._hashes[msgtype] = h
        return h

    def installed_rihs01(self, msgtype: str) -> str | None:
        """The hash rosidl wrote into the installed ``<Type>.json``, if there is one."""
        f = self.msg_file(msgtype)
        if f is None or not f.with_suffix(".json").is_file():
            return None
        desc = json.loads(f.with_suffix(".json").read_text())
        for entry in desc.get("type_hashes", []):
            if entry.get("type_name") == normalize(msgtype):
                return str(entry["hash_string"])
        return None

    def has_header(self, msgtype: str) -> bool:
        msgtype = self.ensure(msgtype)
        fields = self.typestore.fielddefs[msgtype][1]
        if not fields:
            return False
        ftype = fields[0][1]
        return ftype[0].name == "NAME" and normalize(cast(str, ftype[1])) == "std_msgs/msg/Header"


def header_stamp_ns(cdr: bytes | memoryview) -> int:
    """The ``header.stamp`` of a CDR message whose first field is a std_msgs/Header, in ns.

    CDR: 4-byte encapsulation header (byte 1: 0 big endian, 1 little endian),
    then ``int32 sec``, ``uint32 nanosec``.
    """
    if len(cdr) < 12:
        raise ValueError(f"CDR payload of {len(cdr)} bytes is too short for a header stamp")
    fmt = "<iI" if cdr[1] & 1 else ">iI"
    sec: int
    nsec: int
    sec, nsec = struct.unpack_from(fmt, cdr, 4)
    return sec * 1_000_000_000 + nsec


def typestore_from_schemas(schemas: Iterable[tuple[str, str, str]]) -> Typestore:
    """A rosbags typestore holding the types of ``(name, encoding, text)`` schemas of a bag.

    Raises:
        BagTypeError: a schema is not ``ros2msg`` or does not parse.
    """
    store = get_typestore(Stores.EMPTY)
    for name, encoding, text in schemas:
        if encoding != "ros2msg":
            raise BagTypeError(f"schema {name!r} has encoding {encoding!r}; only ros2msg is supported")
        try:
            types = get_types_from_msg(text, normalize(name))
        except Exception as err:  # rosbags raises its own parser errors
            raise BagTypeError(f"schema {name!r} does not parse as ros2msg: {err}") from err
        store.register({k: v for k, v in types.items() if k not in store.fielddefs})
    return store


__all__ = ["MessageTypes", "DELIMITER", "default_share_dirs", "header_stamp_ns", "join_definitions",
           "normalize", "split_msgtype", "typestore_from_schemas"]
