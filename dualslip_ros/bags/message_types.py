"""ROS message types of a bag: names, classes, the full ``ros2msg`` definitions and the type hashes.

A schema's data is the *complete* message definition: the type's ``.msg`` text, then for every type it
depends on (recursively, each once, dependencies of a type in sorted order) a line of 80 ``=``, a line
``MSG: pkg/Type`` and that type's ``.msg`` text -- the rosbag2 ``LocalMessageDefinitionSource`` layout.
"""

from __future__ import annotations

import importlib
import importlib.util
import json
import os
import re
from pathlib import Path
from typing import Any

from dualslip_ros.errors import BagError

DEFINITION_DELIMITER = "=" * 80


_PRIMITIVES = frozenset(
    ["bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32", "uint32"]
    + ["int64", "uint64", "string", "wstring"]
)
_TYPE_NAME = re.compile(r"^([A-Za-z][A-Za-z0-9_]*)/(?:(msg)/)?([A-Za-z][A-Za-z0-9_]*)$")


# --------------------------------------------------------------------------------------------- types
def split_type_name(type_name: str) -> tuple[str, str]:
    """``pkg/msg/Type`` or ``pkg/Type`` -> (``pkg``, ``Type``); anything else is a :class:`BagError`."""
    match = _TYPE_NAME.match(type_name)
    if match is None:
        raise BagError(f"message type {type_name!r} is not of the form pkg/msg/Type")
    return match.group(1), match.group(3)


def type_name_of(msg: Any) -> str:
    """The ROS 2 type name ``pkg/msg/Type`` of an rclpy message instance (or class)."""
    cls = msg if isinstance(msg, type) else type(msg)
    if not hasattr(cls, "_TYPE_SUPPORT") or not hasattr(cls, "get_fields_and_field_types"):
        raise BagError(f"{cls.__qualname__} is not an rclpy message class")
    package = cls.__module__.split(".")[0]
    return f"{package}/msg/{cls.__name__}"


def message_class(type_name: str) -> type:
    """Import the rclpy message class for ``pkg/msg/Type`` (any installed interface package)."""
    package, name = split_type_name(type_name)
    try:
        cls = getattr(importlib.import_module(f"{package}.msg"), name)
    except (ImportError, AttributeError) as exc:
        raise BagError(f"message type {type_name!r} is not installed ({exc})") from None
    return cls


def _interface_file(package: str, name: str, suffix: str) -> Path | None:
    """Find ``share/<package>/msg/<name><suffix>``: first through the ament index (``AMENT_PREFIX_PATH``,
    how rosbag2 finds it on a ROS install), then next to the installed Python package
    (``<prefix>/lib/pythonX.Y/site-packages/<package>`` -> ``<prefix>/share/<package>``), which is how a
    venv with the ROS wheels lays it out and works on a ROS install without a sourced environment too."""
    candidates: list[Path] = []
    if os.environ.get("AMENT_PREFIX_PATH"):
        try:
            from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

            candidates.append(Path(get_package_share_directory(package)))
        except (ImportError, PackageNotFoundError, OSError, ValueError):
            pass
    spec = importlib.util.find_spec(package)
    if spec is not None and spec.origin:
        for parent in Path(spec.origin).resolve().parents:
            candidates.append(parent / "share" / package)
    for share in candidates:
        path = share / "msg" / f"{name}{suffix}"
        if path.is_file():
            return path
    return None


def _msg_dependencies(text: str, package: str) -> set[str]:
    """Non-primitive field types of a .msg text, as ``pkg/Type`` (a bare ``Type`` is in ``package``)."""
    deps: set[str] = set()
    for line in text.splitlines():
        tokens = line.split("#", 1)[0].split()
        if len(tokens) < 2:
            continue
        base = re.split(r"[\[<]", tokens[0], maxsplit=1)[0]  # strip array and bounded-string suffixes
        if base in _PRIMITIVES or not base:
            continue
        deps.add(base if "/" in base else f"{package}/{base}")
    return deps


def message_definition(type_name: str) -> str:
    """The complete ``ros2msg`` definition of ``type_name``, laid out as rosbag2 does (module docstring)."""
    seen: set[tuple[str, str]] = set()

    def text_of(dep_name: str, depth: int) -> str:
        if depth > 50:
            raise BagError(f"message definition of {type_name} recurses too deeply")
        package, name = split_type_name(dep_name)
        path = _interface_file(package, name, ".msg")
        if path is None:
            raise BagError(
                f"no .msg file for {dep_name} (looked in AMENT_PREFIX_PATH and next to the installed "
                f"{package} Python package)"
            )
        text = path.read_text(encoding="utf-8")
        result = text
        for dep in sorted(_msg_dependencies(text, package)):
            key = split_type_name(dep)
            if key not in seen:
                seen.add(key)
                result += f"\n{DEFINITION_DELIMITER}\nMSG: {dep}\n" + text_of(dep, depth + 1)
        return result

    return text_of(type_name, 0)


def type_hash(type_name: str) -> str:
    """The RIHS01 type hash from the installed ``<Type>.json`` type description, or '' if none is found."""
    package, name = split_type_name(type_name)
    path = _interface_file(package, name, ".json")
    if path is None:
        return ""
    try:
        hashes = json.loads(path.read_text(encoding="utf-8"))["type_hashes"]
        full = f"{package}/msg/{name}"
        return next(h["hash_string"] for h in hashes if h["type_name"] == full)
    except (ValueError, KeyError, StopIteration, TypeError):
        return ""
