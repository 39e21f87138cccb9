"""``serialize(msg)``: rclpy's ``serialize_message`` with its alignment padding zeroed.

``rclpy.serialization.serialize_message`` writes CDR into a freshly allocated buffer and leaves
the alignment padding (after a string or a sequence length, before an 8-byte value) as the
allocator found it: the same message gives different bytes from call to call (in a composed
lockstep run 930 of 5,000 States and 4,579 of 5,000 Commands differed from the bag recorded over
DDS, only there). DDS writes the padding as its reused payload buffer holds it: zeros while a
topic's messages keep their layout (every bag of a run over DDS here), the old bytes after a
change of layout. So a recorder fed in memory (``torsion_ros.intra``) would not record what it
records over DDS. ``serialize`` zeroes
those bytes: a per-type function (generated once from the message's slot types, as
``intra.copier``) walks the message's layout (plain CDR, little endian: each primitive aligned
to its size, at most 8, from the end of the 4-byte encapsulation header; strings and sequences
with a 4-byte length first) and lists the padding. A type it cannot lay out (wide strings)
keeps rclpy's bytes as they are. One difference remains: for an empty sequence of 8-byte
numbers rclpy aligns for the elements it does not write (4 bytes more than DDS writes when the
length ends off 8-byte alignment); both read back as the same message (the bench's States always
carry their m positions, velocities and accelerations).
"""
from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rclpy.serialization import serialize_message

_SIZES = {"boolean": 1, "octet": 1, "char": 1, "uint8": 1, "int8": 1, "int16": 2, "uint16": 2, "int32": 4,
          "uint32": 4, "float": 4, "int64": 8, "uint64": 8, "double": 8, "long double": 8}
Walker = Callable[[Any, int, list[tuple[int, int]]], int]   # walk(msg, pos, pads) -> end
_WALKERS: dict[type, Walker | None] = {}


class _Unsupported(Exception):
    pass


def _align(lines: list[str], ind: str, a: int) -> None:
    if a > 1:
        lines += [f"{ind}r = pos % {a}", f"{ind}if r:", f"{ind}    pads.append((pos, {a} - r))",
                  f"{ind}    pos += {a} - r"]


def _walk_value(lines: list[str], ind: str, expr: str, t: Any, env: dict[str, Any]) -> None:
    from rosidl_parser import definition as d
    if isinstance(t, d.BasicType):
        size = _SIZES[t.typename]
        _align(lines, ind, size)
        lines.append(f"{ind}pos += {size}")
    elif isinstance(t, d.AbstractString) and not isinstance(t, d.AbstractWString):
        _align(lines, ind, 4)
        lines.append(f"{ind}pos += 4 + len({expr}.encode()) + 1")
    elif isinstance(t, d.NamespacedType):
        import importlib
        cls = getattr(importlib.import_module(".".join(t.namespaces)), t.name)
        w = walker(cls)
        if w is None:
            raise _Unsupported(str(t))
        key = f"_w{len(env)}"
        env[key] = w
        lines.append(f"{ind}pos = {key}({expr}, pos, pads)")
    elif isinstance(t, d.AbstractNestedType):
        inner = t.value_type
        if not isinstance(t, d.Array):
            _align(lines, ind, 4)
            lines.append(f"{ind}pos += 4")
        if isinstance(inner, d.BasicType):
            size = _SIZES[inner.typename]
            lines.append(f"{ind}if len({expr}):")
            _align(lines, ind + "    ", size)
            lines.append(f"{ind}    pos += {size} * len({expr})")
        else:
            lines.append(f"{ind}for x{len(ind)} in {expr}:")
            _walk_value(lines, ind + "    ", f"x{len(ind)}", inner, env)
    else:
        raise _Unsupported(str(t))


def walker(cls: type) -> Walker | None:
    """``walk(msg, pos, pads) -> end``: appends (offset, length) of each padding gap; None when the
    type has a field it cannot lay out."""
    if cls in _WALKERS:
        return _WALKERS[cls]
    fields = list(cls.get_fields_and_field_types())   # type: ignore[attr-defined]
    env: dict[str, Any] = {}
    lines = ["def walk(m, pos, pads):"]
    try:
        if not fields:
            lines.append("    pos += 1")              # an empty message: rosidl's one-byte placeholder
        for name, t in zip(fields, cls.SLOT_TYPES):   # type: ignore[attr-defined]
            _walk_value(lines, "    ", f"m._{name}", t, env)
    except (_Unsupported, KeyError):
        _WALKERS[cls] = None
        return None
    lines.append("    return pos")
    exec("\n".join(lines), env)                        # noqa: S102 - generated from the message's own slot types
    walk: Walker = env["walk"]
    _WALKERS[cls] = walk
    return walk


_KEYS: dict[type, Callable[[Any], tuple[int, ...]] | None] = {}
_MASKS: dict[tuple[Any, ...], int | None] = {}


def _key_parts(expr: str, t: Any, env: dict[str, Any]) -> list[str] | None:
    """Source of what the layout of a value depends on (string and sequence lengths); None: not cached."""
    from rosidl_parser import definition as d
    if isinstance(t, d.BasicType):
        return []
    if isinstance(t, d.AbstractString) and not isinstance(t, d.AbstractWString):
        return [f"len({expr}.encode())"]
    if isinstance(t, d.NamespacedType):
        import importlib
        k = key_function(getattr(importlib.import_module(".".join(t.namespaces)), t.name))
        if k is None:
            return None
        name = f"_k{len(env)}"
        env[name] = k
        return [f"*{name}({expr})"]
    if isinstance(t, d.AbstractNestedType) and isinstance(t.value_type, d.BasicType):
        return [] if isinstance(t, d.Array) else [f"len({expr})"]
    return None


def key_function(cls: type) -> Callable[[Any], tuple[int, ...]] | None:
    """``key(msg)``: the lengths a ``cls`` message's layout depends on (equal keys: equal padding)."""
    if cls in _KEYS:
        return _KEYS[cls]
    env: dict[str, Any] = {}
    parts: list[str] = []
    for name, t in zip(cls.get_fields_and_field_types(), cls.SLOT_TYPES):   # type: ignore[attr-defined]
        got = _key_parts(f"m._{name}", t, env)
        if got is None:
            _KEYS[cls] = None
            return None
        parts += got
    exec(f"def key(m):\n    return ({', '.join(parts)}{',' if parts else ''})", env)   # noqa: S102
    key: Callable[[Any], tuple[int, ...]] = env["key"]
    _KEYS[cls] = key
    return key


def _mask(msg: Any, size: int) -> int | None:
    """An integer with every bit of the CDR bytes set but the padding's (little-endian), or None."""
    w = walker(type(msg))
    if w is None:
        return None
    pads: list[tuple[int, int]] = []
    end = w(msg, 0, pads)
    tail = size - 4 - end              # trailing bytes after the last field (alignment of the whole)
    if tail < 0:
        return None                    # not the layout assumed: leave rclpy's bytes alone
    if tail:
        pads.append((end, tail))
    keep = bytearray(b"\xff" * size)
    for p, n in pads:
        keep[4 + p:4 + p + n] = bytes(n)
    return int.from_bytes(keep, "little")


def serialize(msg: Any) -> bytes:
    """CDR bytes of ``msg`` as DDS writes them (module docstring): rclpy's bytes with the padding bits
    masked off (the mask cached per type and layout: its string and sequence lengths)."""
    cdr = serialize_message(msg)
    cls = type(msg)
    k = key_function(cls)
    if k is None:
        mask = _mask(msg, len(cdr))
    else:
        key = (cls, len(cdr), *k(msg))
        mask = _MASKS.get(key, -1)
        if mask == -1:
            mask = _MASKS[key] = _mask(msg, len(cdr))
    if mask is None:
        return cdr
    return (int.from_bytes(cdr, "little") & mask).to_bytes(len(cdr), "little")
