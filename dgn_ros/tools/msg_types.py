"""Message types by name: the rclpy class for publishing, the rosbags typestore for bags.

Standard Jazzy types come with rosbags (Stores.ROS2_JAZZY); other packages' types (ours:
dgn_interfaces) are registered from their installed ``share/<pkg>/msg/*.msg`` definitions, so
that a bag carries the same definition text and RIHS01 hash as rosidl generates.
"""

from __future__ import annotations

import importlib
import os
import re
import sys
from pathlib import Path

from rosbags.typesys import Stores, get_typestore, get_types_from_msg

TYPE_NAME_RE = re.compile(r"^([A-Za-z][A-Za-z0-9_]*)/(msg|srv|action)/([A-Z][A-Za-z0-9]*)$")


class UnknownMessageType(ValueError):
    """A message type whose definition is not available in this environment."""


def split_type_name(name: str) -> tuple[str, str, str]:
    """``"sensor_msgs/msg/Image"`` → ``("sensor_msgs", "msg", "Image")`` (also accepts pkg/Type)."""
    if re.match(r"^[A-Za-z][A-Za-z0-9_]*/[A-Z][A-Za-z0-9]*$", name):
        pkg, typ = name.split("/")
        return pkg, "msg", typ
    m = TYPE_NAME_RE.match(name)
    if not m:
        raise UnknownMessageType(f"{name!r} is not a ROS type name like 'sensor_msgs/msg/Image'")
    return m.group(1), m.group(2), m.group(3)


def import_message_class(name: str):
    """The generated Python class of a message type, e.g. ``sensor_msgs.msg.Image``."""
    pkg, kind, typ = split_type_name(name)
    try:
        module = importlib.import_module(f"{pkg}.{kind}")
    except ImportError as exc:
        raise UnknownMessageType(
            f"type {name}: no Python module '{pkg}.{kind}' is installed ({exc})") from None
    try:
        return getattr(module, typ)
    except AttributeError:
        raise UnknownMessageType(f"type {name}: module '{pkg}.{kind}' has no '{typ}'") from None


def _find_msg_file(pkg: str, typ: str) -> Path | None:
    """``share/<pkg>/msg/<typ>.msg`` under AMENT_PREFIX_PATH or this interpreter's prefix."""
    prefixes = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(Path(sys.prefix))
    for prefix in prefixes:
        candidate = prefix / "share" / pkg / "msg" / f"{typ}.msg"
        if candidate.is_file():
            return candidate
    return None


def typestore_for(type_names=()):
    """A rosbags typestore that knows the Jazzy types plus ``type_names`` and their dependencies."""
    store = get_typestore(Stores.ROS2_JAZZY)
    for name in type_names:
        _register(store, name, stack=())
    return store


def _register(store, name: str, stack: tuple[str, ...]) -> None:
    pkg, kind, typ = split_type_name(name)
    full = f"{pkg}/{kind}/{typ}"
    if full in store.fielddefs:
        return
    if kind != "msg":
        raise UnknownMessageType(f"type {full}: only messages can be recorded in a bag")
    if full in stack:
        raise UnknownMessageType(f"type {full}: recursive definition via {' -> '.join(stack)}")
    path = _find_msg_file(pkg, typ)
    if path is None:
        raise UnknownMessageType(
            f"type {full}: its definition {pkg}/msg/{typ}.msg is not installed "
            f"(searched AMENT_PREFIX_PATH and {sys.prefix}/share)")
    types = get_types_from_msg(path.read_text(), full)
    for _fname, fielddesc in types[full][1]:
        for dep in _nested_type_names(fielddesc):
            _register(store, dep, stack + (full,))
    store.register(types)


def _nested_type_names(fielddesc) -> list[str]:
    """Type names referenced by one rosbags field description."""
    kind, detail = fielddesc
    # rosbags Nodetype: 1 BASE, 2 NAME, 3 ARRAY, 4 SEQUENCE.
    if int(kind) == 2:
        return [detail]
    if int(kind) in (3, 4) and int(detail[0][0]) == 2:
        return [detail[0][1]]
    return []
