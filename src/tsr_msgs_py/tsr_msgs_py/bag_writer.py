"""Writing rosbag2-compatible MCAP bags from raw CDR (layout: see tsr_msgs_py.bag).

Log times are kept non-decreasing in file order: a message whose receive time is earlier than the
previous message's logTime (callbacks of different topics run in executor order, not arrival order) is
written with the previous logTime; `log_time_adjusted` counts these and `max_log_time_adjust_ns` gives
the largest shift (both also in the rosbag2 custom_data). publishTime keeps the sender's stamp.
"""
from __future__ import annotations

import dataclasses
import threading
import time
from pathlib import Path
from typing import Mapping

from mcap.writer import CompressionType, Writer

from .bag_schema import (DEFAULT_CHUNK_SIZE, LIBRARY, MESSAGE_ENCODING, PROFILE, ROS_DISTRO, ROSBAG2_VERSION,
                         SCHEMA_ENCODING, BagError, _dump_yaml, message_definition, normalize_type, qos_profiles,
                         type_hash)


class _FlushingFile:
    """File wrapper that pushes every write to the OS: mcap writes whole chunks, so each completed
    chunk survives a SIGKILL of the writer."""

    def __init__(self, path: Path):
        self._fh = open(path, "wb")

    def write(self, data) -> int:
        n = self._fh.write(data)
        self._fh.flush()
        return n

    def tell(self) -> int:
        return self._fh.tell()

    def flush(self) -> None:
        self._fh.flush()

    def close(self) -> None:
        self._fh.close()


@dataclasses.dataclass
class TopicInfo:
    topic: str
    type: str
    qos: list
    type_hash: str
    channel_id: int
    count: int = 0


class BagWriter:
    """Write raw CDR messages to a rosbag2-compatible MCAP file. Thread-safe; call close()."""

    def __init__(self, path, compression: str = "zstd", chunk_size: int = DEFAULT_CHUNK_SIZE,
                 custom_data: Mapping[str, str] | None = None, chunk_interval_s: float = 1.0,
                 monotonic_log_time: bool = True):
        """chunk_interval_s: a chunk is also closed (and so survives a SIGKILL) when it is older than this
        in wall time, so a killed slow or short run loses at most that much; 0 disables it.
        monotonic_log_time: never write a logTime below the previous one (see the module doc)."""
        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE,
                None: CompressionType.NONE}
        if compression not in comp:
            raise BagError(f"compression must be one of zstd, lz4, none; got {compression!r}")
        if chunk_size <= 0:
            raise BagError(f"chunk_size must be > 0, got {chunk_size}")
        self.path = Path(path)
        if self.path.parent and not self.path.parent.exists():
            self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self._file = _FlushingFile(self.path)
        except OSError as exc:
            raise BagError(f"cannot create bag {self.path}: {exc}") from None
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=comp[compression])
        self._writer.start(profile=PROFILE, library=LIBRARY)
        self._lock = threading.Lock()
        self._topics: dict[str, TopicInfo] = {}
        self._schemas: dict[str, int] = {}
        self._start_ns: int | None = None
        self._end_ns: int | None = None
        self._custom = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self._chunk_interval_s = float(chunk_interval_s)
        self._chunk_started: float | None = None
        self._monotonic = bool(monotonic_log_time)
        self.log_time_adjusted = 0
        self.max_log_time_adjust_ns = 0
        self._extra_metadata: dict[str, dict[str, str]] = {}
        self.closed = False

    # topics
    def add_topic(self, topic: str, type_name: str, qos=None, topic_type_hash: str | None = None,
                  schema_text: str | None = None) -> None:
        """Declare a topic (idempotent for the same type). `qos`: profile(s), dicts or YAML string."""
        type_name = normalize_type(type_name)
        with self._lock:
            self._add_topic_locked(topic, type_name, qos, topic_type_hash, schema_text)

    def _add_topic_locked(self, topic, type_name, qos, topic_type_hash, schema_text):
        if self.closed:
            raise BagError(f"bag {self.path} is closed")
        known = self._topics.get(topic)
        if known is not None:
            if known.type != type_name:
                raise BagError(f"topic {topic}: already recorded as {known.type}, not {type_name}")
            return known
        schema_id = self._schemas.get(type_name)
        if schema_id is None:
            text = schema_text if schema_text is not None else message_definition(type_name)
            schema_id = self._writer.register_schema(type_name, SCHEMA_ENCODING, text.encode())
            self._schemas[type_name] = schema_id
        profiles = qos_profiles(qos)
        thash = type_hash(type_name) if topic_type_hash is None else topic_type_hash
        meta = {"offered_qos_profiles": _dump_yaml(profiles) if profiles else ""}
        if thash:
            meta["topic_type_hash"] = thash
        cid = self._writer.register_channel(topic, MESSAGE_ENCODING, schema_id, meta)
        info = TopicInfo(topic, type_name, profiles, thash, cid)
        self._topics[topic] = info
        return info

    def write(self, topic: str, type_name: str | None, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None, sequence: int = 0) -> None:
        """Write one serialized (CDR) message. A new topic needs `type_name`."""
        with self._lock:
            info = self._topics.get(topic)
            if info is None:
                if type_name is None:
                    raise BagError(f"topic {topic}: unknown, give its type")
                info = self._add_topic_locked(topic, normalize_type(type_name), None, None, None)
            elif type_name is not None and normalize_type(type_name) != info.type:
                raise BagError(f"topic {topic}: recorded as {info.type}, not {type_name}")
            if self.closed:
                raise BagError(f"bag {self.path} is closed")
            log_time_ns = int(log_time_ns)
            pub = log_time_ns if publish_time_ns is None else int(publish_time_ns)
            if self._monotonic and self._end_ns is not None and log_time_ns < self._end_ns:
                self.log_time_adjusted += 1
                self.max_log_time_adjust_ns = max(self.max_log_time_adjust_ns, self._end_ns - log_time_ns)
                log_time_ns = self._end_ns
            self._writer.add_message(info.channel_id, log_time=log_time_ns, data=bytes(data),
                                     publish_time=pub, sequence=int(sequence) & 0xFFFFFFFF)
            info.count += 1
            if self._chunk_interval_s > 0:
                now = time.monotonic()
                if self._chunk_started is None:
                    self._chunk_started = now
                elif now - self._chunk_started >= self._chunk_interval_s:
                    self._writer.flush()  # close the chunk in progress: it is on disk from now on
                    self._chunk_started = None
            self._start_ns = log_time_ns if self._start_ns is None else min(self._start_ns, log_time_ns)
            self._end_ns = log_time_ns if self._end_ns is None else max(self._end_ns, log_time_ns)

    def flush_due(self) -> bool:
        """Close the chunk in progress if it is older than chunk_interval_s (call it periodically: write()
        checks only when a message comes, so a stream that went quiet would keep its last chunk in RAM).
        Returns whether a chunk was closed."""
        with self._lock:
            if (self.closed or self._chunk_interval_s <= 0 or self._chunk_started is None
                    or time.monotonic() - self._chunk_started < self._chunk_interval_s):
                return False
            self._writer.flush()
            self._chunk_started = None
            return True

    def set_metadata(self, name: str, values: Mapping[str, str]) -> None:
        """An extra MCAP metadata record written at close (after "rosbag2"); the last call per name wins."""
        if name == "rosbag2":
            raise BagError("metadata record 'rosbag2' is written by the bag itself")
        with self._lock:
            self._extra_metadata[str(name)] = {str(k): str(v) for k, v in values.items()}

    def counts(self) -> dict[str, int]:
        with self._lock:
            return {t: i.count for t, i in self._topics.items()}

    @property
    def message_count(self) -> int:
        with self._lock:
            return sum(i.count for i in self._topics.values())

    def bag_metadata(self) -> dict:
        """The bag info as rosbag2 serializes it (metadata version 9)."""
        start = self._start_ns or 0
        duration = (self._end_ns - self._start_ns) if self._start_ns is not None else 0
        count = sum(i.count for i in self._topics.values())
        return {
            "version": ROSBAG2_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": count,
            "topics_with_message_count": [
                {"topic_metadata": {"name": i.topic, "type": i.type, "serialization_format": MESSAGE_ENCODING,
                                    "offered_qos_profiles": i.qos, "type_description_hash": i.type_hash},
                 "message_count": i.count}
                for i in self._topics.values()
            ],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.path.name],
            "files": [{"path": self.path.name, "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": duration}, "message_count": count}],
            "custom_data": {**self._custom, "log_time_adjusted": str(self.log_time_adjusted),
                            "max_log_time_adjust_ns": str(self.max_log_time_adjust_ns)},
            "ros_distro": ROS_DISTRO,
        }

    def close(self) -> None:
        """Write the rosbag2 metadata record and the summary; idempotent."""
        with self._lock:
            if self.closed:
                return
            self.closed = True
            try:
                self._writer.add_metadata("rosbag2", {"serialized_metadata": _dump_yaml(self.bag_metadata())})
                for name, values in self._extra_metadata.items():
                    self._writer.add_metadata(name, values)
                self._writer.finish()
            finally:
                self._file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False




__all__ = ["BagWriter", "TopicInfo"]
