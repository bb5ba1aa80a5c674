"""Reading and writing rosbag2-compatible MCAP bags (DESIGN.md §4) with rosbags.

A bag is a folder with ``metadata.yaml`` and one ``.mcap`` file (profile ros2, ros2msg schemas,
CDR messages), which rosbag2's MCAP storage plugin reads as well. Serialized CDR bytes pass
through untouched: what a recorder receives from DDS is exactly what the player publishes.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

from rosbags.rosbag2 import Reader, StoragePlugin, Writer

from dgn_ros.tools.cli import ToolError
from dgn_ros.tools.msg_types import UnknownMessageType, import_message_class, typestore_for


class BagError(ToolError):
    """A bag that cannot be opened, is damaged, or holds a type unknown here."""


@dataclass(frozen=True)
class TopicInfo:
    name: str
    msgtype: str
    count: int
    offered_qos: tuple


class BagReader:
    """A validated, open bag.

    Opening checks the metadata and the MCAP summary; :meth:`validate` additionally reads every
    message, which finds truncation in the middle of the file before playback starts.
    """

    def __init__(self, path: str | os.PathLike, topics: list[str] | None = None):
        self.path = Path(path)
        if not self.path.exists():
            raise BagError(f"bag {self.path}: does not exist")
        if self.path.is_file():
            raise BagError(f"bag {self.path}: is a file; a bag is the folder holding "
                           "metadata.yaml and the .mcap file")
        if not (self.path / "metadata.yaml").is_file():
            raise BagError(f"bag {self.path}: no metadata.yaml (not a rosbag2 bag folder)")
        try:
            self._reader = Reader(self.path)
            self._reader.open()
        except Exception as exc:  # rosbags raises several types for damaged bags
            raise BagError(f"bag {self.path}: cannot be read: {_reason(exc)}") from None
        conns = self._reader.connections
        known = {c.topic for c in conns}
        if topics:
            missing = [t for t in topics if t not in known]
            if missing:
                raise BagError(f"bag {self.path}: no topic {', '.join(missing)} "
                               f"(it has {', '.join(sorted(known))})")
            conns = [c for c in conns if c.topic in set(topics)]
        self.connections = conns

    def topic_infos(self) -> list[TopicInfo]:
        return [TopicInfo(c.topic, c.msgtype, c.msgcount,
                          tuple(getattr(c.ext, "offered_qos_profiles", ()) or ()))
                for c in self.connections]

    @property
    def start_ns(self) -> int:
        return self._reader.start_time

    @property
    def end_ns(self) -> int:
        return self._reader.end_time

    def message_classes(self) -> dict[str, type]:
        """rclpy message class per topic.

        Clear errors for a type not installed here, and for a type whose installed definition
        differs from the one recorded (its bytes would be misread by every subscriber).
        """
        out = {}
        for conn in self.connections:
            try:
                out[conn.topic] = import_message_class(conn.msgtype)
                installed = typestore_for([conn.msgtype]).hash_rihs01(_normalise(conn.msgtype))
            except UnknownMessageType as exc:
                raise BagError(f"bag {self.path}: topic {conn.topic}: {exc}") from None
            if conn.digest and conn.digest.startswith("RIHS01_") and conn.digest != installed:
                raise BagError(
                    f"bag {self.path}: topic {conn.topic}: recorded definition of "
                    f"{conn.msgtype} ({conn.digest[:19]}...) differs from the installed one "
                    f"({installed[:19]}...)")
        return out

    def messages(self) -> Iterator[tuple[str, int, bytes]]:
        """(topic, log time ns, CDR bytes) in time order."""
        try:
            for conn, stamp, data in self._reader.messages(connections=self.connections):
                yield conn.topic, stamp, bytes(data)
        except BagError:
            raise
        except Exception as exc:
            raise BagError(f"bag {self.path}: damaged while reading: {_reason(exc)}") from None

    def validate(self) -> int:
        """Read and deserialize every message once; returns the count.

        Raises BagError on truncation, a damaged record or a payload that does not decode as
        its type. (rosbags writes MCAP without CRCs, so a flipped bit inside an image's pixel
        data cannot be told from real data; anything that breaks the structure is found.)
        """
        from rclpy.serialization import deserialize_message

        classes = self.message_classes()
        expected = sum(c.msgcount for c in self.connections)
        count = 0
        for topic, stamp, data in self.messages():
            try:
                deserialize_message(data, classes[topic])
            except Exception as exc:  # rclpy raises RuntimeError/others on bad CDR
                raise BagError(f"bag {self.path}: message {count} on {topic} at {stamp} ns "
                               f"does not decode: {_reason(exc)}") from None
            count += 1
        if count != expected:
            raise BagError(f"bag {self.path}: metadata lists {expected} messages but "
                           f"{count} could be read (truncated?)")
        return count

    def close(self) -> None:
        try:
            self._reader.close()
        except Exception:  # noqa: BLE001 - closing a damaged reader must not mask the error
            pass

    def __enter__(self) -> "BagReader":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class BagWriter:
    """Writes a new MCAP bag folder; the folder appears complete only when closed.

    The bag is written into ``.<name>.partial/<name>`` beside it and moved into place on
    :meth:`close`, so that a crashed recorder never leaves a folder that looks like a finished
    bag (and the .mcap inside keeps the bag's own name).
    """

    def __init__(self, path: str | os.PathLike, overwrite: bool = False):
        self.path = Path(path)
        if self.path.exists():
            if not overwrite:
                raise BagError(f"bag {self.path}: already exists (use --overwrite)")
        self._staging = self.path.with_name(f".{self.path.name}.partial")
        if self._staging.exists():
            shutil.rmtree(self._staging)
        self._staging.mkdir(parents=True)
        self._partial = self._staging / self.path.name
        self._writer = Writer(self._partial, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._connections: dict[str, object] = {}
        self._types: dict[str, str] = {}
        self.count = 0

    def add_topic(self, topic: str, msgtype: str, offered_qos_profiles=()) -> None:
        if topic in self._connections:
            if self._types[topic] != msgtype:
                raise BagError(f"topic {topic}: type changed from {self._types[topic]} "
                               f"to {msgtype}")
            return
        try:
            store = typestore_for([msgtype])
        except UnknownMessageType as exc:
            raise BagError(f"topic {topic}: {exc}") from None
        self._connections[topic] = self._writer.add_connection(
            topic, _normalise(msgtype), typestore=store,
            offered_qos_profiles=list(offered_qos_profiles))
        self._types[topic] = msgtype

    def write(self, topic: str, stamp_ns: int, data: bytes) -> None:
        self._writer.write(self._connections[topic], int(stamp_ns), data)
        self.count += 1

    def close(self) -> Path:
        self._writer.close()
        if self.path.exists():
            shutil.rmtree(self.path)
        os.replace(self._partial, self.path)
        self._staging.rmdir()
        return self.path


def _normalise(msgtype: str) -> str:
    parts = msgtype.split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else msgtype


def _reason(exc: BaseException) -> str:
    text = str(exc).strip() or type(exc).__name__
    return text.splitlines()[0][:300]
