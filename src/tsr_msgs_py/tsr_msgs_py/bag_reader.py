"""Reading rosbag2-compatible MCAP bags in file order, tolerating a truncated tail; decoding to rclpy messages.

`decode` imports rclpy lazily, so reading raw messages needs no ROS.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Iterable, Iterator

from mcap.records import Channel, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from .bag_schema import BagError, _split_type, normalize_type

MCAP_MAGIC = b"\x89MCAP0\r\n"


def check_bag_file(path) -> Path:
    """The path of a readable MCAP file, or BagError naming it (missing, not a file, unreadable, bad magic)."""
    path = Path(path)
    if not path.exists():
        raise BagError(f"bag {path}: no such file")
    if not path.is_file():
        raise BagError(f"bag {path}: not a file")
    try:
        with open(path, "rb") as fh:
            magic = fh.read(8)
    except OSError as exc:
        raise BagError(f"bag {path}: cannot read: {exc.strerror or exc}") from None
    if magic != MCAP_MAGIC:
        raise BagError(f"bag {path}: not an MCAP file (bad magic {magic!r})")
    return path


@dataclasses.dataclass(frozen=True)
class BagMessage:
    topic: str
    type: str
    data: bytes  # CDR
    log_time_ns: int
    publish_time_ns: int
    sequence: int = 0


class BagReader:
    """Read a bag in file order, tolerating a truncated tail (killed writer).

    After iterating, `truncated` says whether the file ended early and `error` why;
    `channels` / `schemas` hold the records seen; `header` the file header.
    """

    def __init__(self, path):
        self.path = check_bag_file(path)
        self.channels: dict[int, Channel] = {}
        self.schemas: dict[int, Schema] = {}
        self.metadata: dict[str, dict] = {}
        self.header: Header | None = None
        self.truncated = False
        self.finished = False
        self.error = ""

    def type_of(self, channel: Channel) -> str:
        schema = self.schemas.get(channel.schema_id)
        return schema.name if schema else ""

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
        wanted = set(topics) if topics else None
        self.truncated, self.finished, self.error = False, False, ""
        with open(self.path, "rb") as fh:
            records = StreamReader(fh, skip_magic=False).records
            while True:
                try:
                    rec = next(records)
                except StopIteration:
                    self.finished = True
                    return
                except Exception as exc:  # truncated chunk / record: stop at the last good one
                    self.truncated = True
                    self.error = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
                    return
                if isinstance(rec, Message):
                    ch = self.channels.get(rec.channel_id)
                    if ch is None:
                        continue
                    if wanted is None or ch.topic in wanted:
                        yield BagMessage(ch.topic, self.type_of(ch), rec.data, rec.log_time, rec.publish_time,
                                         rec.sequence)
                elif isinstance(rec, Channel):
                    self.channels.setdefault(rec.id, rec)
                elif isinstance(rec, Schema):
                    self.schemas.setdefault(rec.id, rec)
                elif isinstance(rec, Metadata):
                    self.metadata[rec.name] = dict(rec.metadata)
                elif isinstance(rec, Header):
                    self.header = rec

    def __iter__(self):
        return self.messages()


def read_messages(path, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
    """(topic, type, CDR bytes, log time, publish time) of every readable message, in file order."""
    return BagReader(path).messages(topics)


_CLASSES: dict[str, type] = {}


def message_class(type_name: str):
    type_name = normalize_type(type_name)
    cls = _CLASSES.get(type_name)
    if cls is None:
        import importlib

        pkg, name = _split_type(type_name)
        try:  # what rosidl_runtime_py.utilities.get_message does (not on PyPI here)
            cls = getattr(importlib.import_module(f"{pkg}.msg"), name)
        except (AttributeError, ImportError) as exc:
            raise BagError(f"message type {type_name} is not installed: {exc}") from None
        _CLASSES[type_name] = cls
    return cls


def decode(msg: BagMessage):
    """Deserialize a BagMessage into its rclpy message object."""
    from rclpy.serialization import deserialize_message

    return deserialize_message(msg.data, message_class(msg.type))


def read_decoded(path, topics: Iterable[str] | None = None) -> Iterator[tuple[BagMessage, object]]:
    for m in read_messages(path, topics):
        yield m, decode(m)


__all__ = ["BagMessage", "BagReader", "read_messages", "read_decoded", "decode", "message_class", "check_bag_file"]
