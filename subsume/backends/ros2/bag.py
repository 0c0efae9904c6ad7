"""ROS 2 messages for a bag: a message type's ``ros2msg`` definition (its ``.msg`` text and
every type it uses, as rosbag2 writes them into MCAP) and its CDR bytes.

The ``.msg`` files come from the installed message packages (``share/PKG/msg`` under the
ROS 2 prefixes, or the wheels' ``sys.prefix/share``); the bytes from rclpy's serializer, so
a bag written here holds what a ROS 2 node would have recorded.
"""

from __future__ import annotations

import os
import re
import sys
from functools import cache
from pathlib import Path
from typing import Any

from subsume.backends.ros2.mapping import full_name

__all__ = ["message_definition", "serialize"]

#: The built-in field types of ROS 2 .msg files (no definition of their own).
PRIMITIVES = frozenset(
    {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16"}
    | {"int32", "uint32", "int64", "uint64", "string", "wstring"}
)
_SEPARATOR = "=" * 80


def _msg_file(name: str) -> Path:
    """Where ``pkg/msg/Type``'s .msg file is: under a ROS installation's prefixes
    (``AMENT_PREFIX_PATH``), else where the PyPI wheels put it, ``sys.prefix/share``."""
    pkg, _, type_name = full_name(name).split("/")
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    for prefix in [*prefixes, sys.prefix]:
        path = Path(prefix) / "share" / pkg / "msg" / f"{type_name}.msg"
        if path.is_file():
            return path
    raise FileNotFoundError(f"no definition of {name} ({pkg}/msg/{type_name}.msg) is installed")


def _field_types(text: str, pkg: str) -> list[str]:
    """The message types a .msg text uses, in order, as ``pkg/msg/Type``."""
    out: list[str] = []
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        type_name = re.split(r"[\s\[<]", line, maxsplit=1)[0]
        if type_name in PRIMITIVES or not type_name:
            continue
        if "/" in type_name:
            out.append(full_name(type_name))
        elif type_name == "Header":
            out.append("std_msgs/msg/Header")
        else:
            out.append(f"{pkg}/msg/{type_name}")
    return out


@cache
def message_definition(name: str) -> str:
    """``name``'s definition in the ``ros2msg`` schema encoding: its text, then each type it
    uses (transitively, once each) after a line of ``=`` and ``MSG: pkg/msg/Type``."""
    main = full_name(name)
    text = _msg_file(main).read_text(encoding="utf-8")
    parts = [text.rstrip("\n")]
    seen = {main}
    todo = _field_types(text, main.split("/")[0])
    while todo:
        dep = todo.pop(0)
        if dep in seen:
            continue
        seen.add(dep)
        dep_text = _msg_file(dep).read_text(encoding="utf-8")
        parts.append(f"{_SEPARATOR}\nMSG: {dep}\n{dep_text.rstrip(chr(10))}")
        todo.extend(_field_types(dep_text, dep.split("/")[0]))
    return "\n".join(parts) + "\n"


def serialize(msg: Any) -> bytes:
    """A message's CDR bytes, as ROS 2 puts them on the wire and in a bag.

    rclpy's serializer (Fast CDR here) can hand back a buffer longer than the message, with
    stray bytes after it (8 for an empty ``JointState``); bag readers refuse a message with
    more than 3 bytes of padding, so the bytes are cut to the message's own CDR size.
    """
    from rclpy.serialization import serialize_message

    raw = bytes(serialize_message(msg))
    return raw[: 4 + _cdr_end(msg, 0)]


_SIZES = {
    "boolean": 1, "octet": 1, "char": 1, "int8": 1, "uint8": 1, "int16": 2, "uint16": 2,
    "int32": 4, "uint32": 4, "float": 4, "int64": 8, "uint64": 8, "double": 8,
}  # fmt: skip


def _align(pos: int, size: int) -> int:
    return pos + (-pos % size)


def _value_end(kind: str, value: Any, pos: int) -> int:
    """Where a field of rosidl type ``kind`` holding ``value`` ends, starting at ``pos``."""
    if kind in _SIZES:
        size = _SIZES[kind]
        return _align(pos, size) + size
    if kind.startswith(("string", "wstring")):
        text = value.encode("utf-8") if isinstance(value, str) else bytes(value)
        width = 4 if kind.startswith("wstring") else 1
        return _align(pos, 4) + 4 + (len(text) // width + 1) * width
    if kind.startswith("sequence<"):
        inner = kind[len("sequence<") : kind.rindex(">")].split(",")[0].strip()
        pos = _align(pos, 4) + 4
        return _items_end(inner, value, pos)
    if kind.endswith("]"):
        inner = kind[: kind.rindex("[")]
        return _items_end(inner, value, pos)
    return _cdr_end(value, pos)


def _items_end(inner: str, values: Any, pos: int) -> int:
    if inner in _SIZES and len(values):
        size = _SIZES[inner]
        return _align(pos, size) + size * len(values)
    for v in values:
        pos = _value_end(inner, v, pos)
    return pos


def _cdr_end(msg: Any, pos: int) -> int:
    """Where ``msg`` ends in plain CDR (offsets after the 4-byte encapsulation header)."""
    for name, kind in msg.get_fields_and_field_types().items():
        pos = _value_end(kind, getattr(msg, name), pos)
    return pos
