"""Message definitions and type hashes of ROS 2 types, read from the installed interface files.

rosbag2 stores, for every topic's type, the ``ros2msg`` schema text that Foxglove, rosbags and
``ros2 bag play`` decode with: the type's own ``.msg`` file, then each type it uses (recursively,
each once, depth first in the order the fields name them) as::

    ================================================================================
    MSG: std_msgs/Header
    <the text of std_msgs/msg/Header.msg>

and the type's RIHS01 hash (``topic_type_hash``), which rosidl writes into
``share/<pkg>/msg/<Type>.json`` next to the ``.msg``. Both are found here through the ament
prefixes (``AMENT_PREFIX_PATH``, or prefixes passed in), without rclpy: this module is part of
the ROS-free bag layer.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

from planar_batting_ros.bag.errors import BagError

SEPARATOR = "=" * 80
PRIMITIVE_TYPES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
    "uint32", "int64", "uint64", "string", "wstring",
})


class SchemaError(BagError):
    """A type's interface files cannot be found or read."""


@dataclass(frozen=True)
class TypeSchema:
    """What a bag stores about one message type.

    Attributes
    ----------
    type_name : str
        ``pkg/msg/Type``.
    encoding : str
        ``ros2msg``, or ``""`` when no ``.msg`` file was found (rosbag2 then stores no schema).
    text : str
        The schema text (the ``.msg`` and its dependencies), ``""`` without one.
    type_hash : str
        ``RIHS01_<64 hex digits>``, or ``""`` when rosidl installed no hash.
    """

    type_name: str
    encoding: str
    text: str
    type_hash: str


def ament_prefixes() -> list[Path]:
    """The prefixes of ``AMENT_PREFIX_PATH``, in order."""
    entries = os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)
    return [Path(entry) for entry in entries if entry]


def split_type_name(type_name: str) -> tuple[str, str]:
    """``('pkg', 'Type')`` of ``pkg/msg/Type`` or ``pkg/Type``."""
    parts = type_name.split("/")
    if len(parts) == 3 and parts[1] == "msg" and all(parts):
        return parts[0], parts[2]
    if len(parts) == 2 and all(parts):
        return parts[0], parts[1]
    raise SchemaError(f"not a message type name: {type_name!r} (expected pkg/msg/Type)")


def interface_file(package: str, name: str, suffix: str, prefixes: list[Path]) -> Path | None:
    """``<prefix>/share/<package>/msg/<name><suffix>`` of the first prefix that has it."""
    for prefix in prefixes:
        path = prefix / "share" / package / "msg" / f"{name}{suffix}"
        if path.is_file():
            return path
    return None


def field_dependencies(text: str, package: str) -> list[str]:
    """The non-primitive types the fields of a ``.msg`` name, as ``pkg/Type``, in order, once.

    Constants (``uint8 KIND=1``) have primitive types and so never count; a type without a
    package is of the message's own package.
    """
    found: list[str] = []
    for line in text.splitlines():
        words = line.split("#", 1)[0].split()
        if len(words) < 2:
            continue
        base = words[0].split("[", 1)[0].split("<=", 1)[0]
        if base in PRIMITIVE_TYPES:
            continue
        dependency = base if "/" in base else f"{package}/{base}"
        if dependency.count("/") == 2:  # pkg/msg/Type written in full
            dependency = "/".join(split_type_name(dependency))
        if dependency not in found:
            found.append(dependency)
    return found


def message_definition(type_name: str, prefixes: list[Path] | None = None) -> str:
    """The ``ros2msg`` schema text of ``type_name``, as rosbag2 builds it.

    Raises
    ------
    SchemaError
        If the ``.msg`` of the type or of one of its dependencies is not installed.
    """
    prefixes = ament_prefixes() if prefixes is None else prefixes
    package, name = split_type_name(type_name)
    seen = {f"{package}/{name}"}
    parts: list[str] = []

    def append(package: str, name: str) -> None:
        path = interface_file(package, name, ".msg", prefixes)
        if path is None:
            raise SchemaError(f"no {package}/msg/{name}.msg under the ament prefixes "
                              f"{[str(p) for p in prefixes]}")
        text = path.read_text()
        parts.append(text if text.endswith("\n") else text + "\n")
        for dependency in field_dependencies(text, package):
            if dependency not in seen:
                seen.add(dependency)
                parts.append(f"{SEPARATOR}\nMSG: {dependency}\n")
                append(*split_type_name(dependency))

    append(package, name)
    return "".join(parts)


def type_hash(type_name: str, prefixes: list[Path] | None = None) -> str:
    """The RIHS01 hash of ``type_name`` from its installed ``.json``, ``""`` if there is none."""
    prefixes = ament_prefixes() if prefixes is None else prefixes
    package, name = split_type_name(type_name)
    path = interface_file(package, name, ".json", prefixes)
    if path is None:
        return ""
    try:
        hashes = json.loads(path.read_text())["type_hashes"]
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise SchemaError(f"unreadable type hash file {path}: {error}") from error
    wanted = f"{package}/msg/{name}"
    return next((entry["hash_string"] for entry in hashes if entry.get("type_name") == wanted),
                "")


def type_schema(type_name: str, prefixes: list[Path] | None = None) -> TypeSchema:
    """Schema text and hash of ``pkg/msg/Type``; no schema (as rosbag2) if no ``.msg`` exists."""
    prefixes = ament_prefixes() if prefixes is None else prefixes
    package, name = split_type_name(type_name)
    full_name = f"{package}/msg/{name}"
    if interface_file(package, name, ".msg", prefixes) is None:
        return TypeSchema(full_name, "", "", type_hash(full_name, prefixes))
    return TypeSchema(full_name, "ros2msg", message_definition(full_name, prefixes),
                      type_hash(full_name, prefixes))
