"""rosbag2-compatible MCAP bags without rosbag2: write raw CDR, read, inspect, recover.

Layout written (what rosbag2's MCAP storage plugin writes, metadata version 9):
- header profile "ros2", library "tsr_msgs_py.bag ...";
- one schema per type, name "pkg/msg/Type", encoding "ros2msg", data = the type's .msg text followed,
  for each dependency once (depth first), by a line of 80 '=', "MSG: pkg/Type" and that text;
- one channel per topic, message encoding "cdr", metadata "offered_qos_profiles" (YAML list of
  QoS dicts) and "topic_type_hash" (RIHS01_..., when the installed type description has it);
- messages: logTime = receive time, publishTime = send time [ns];
- zstd-compressed chunks (each chunk is flushed to the OS when complete, so a killed writer
  leaves its completed chunks readable);
- on close, a metadata record "rosbag2" with key "serialized_metadata" (YAML of the bag info),
  then the summary (statistics, chunk indexes) and footer.

No rclpy node is needed here; `decode` imports rclpy lazily.
"""
from __future__ import annotations

import dataclasses
import os
import re
import sys
import threading
import time
from pathlib import Path
from typing import Iterable, Iterator, Mapping

import yaml
from mcap import __version__ as _MCAP_VERSION
from mcap.records import Channel, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

ROSBAG2_VERSION = 9
ROS_DISTRO = "jazzy"
PROFILE = "ros2"
LIBRARY = f"tsr_msgs_py.bag 0.1; mcap-python {_MCAP_VERSION}"
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"
DEFAULT_CHUNK_SIZE = 1024 * 1024
_SEPARATOR = "=" * 80
# RMW_DURATION_INFINITE as rmw reports it for "no deadline / lifespan / lease".
_INFINITE = {"sec": 9223372036, "nsec": 854775807}
_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
               "int32", "uint32", "int64", "uint64", "string", "wstring"}


class BagError(RuntimeError):
    """A bag cannot be written or read; the message says which file and why."""


# --- message definitions -----------------------------------------------------------------------
def _split_type(type_name: str) -> tuple[str, str]:
    """'pkg/msg/Type' or 'pkg/Type' -> ('pkg', 'Type')."""
    m = re.fullmatch(r"([A-Za-z][A-Za-z0-9_]*)/(?:msg/)?([A-Za-z][A-Za-z0-9_]*)", type_name)
    if not m:
        raise BagError(f"message type {type_name!r} is not of the form pkg/msg/Type")
    return m.group(1), m.group(2)


def _share_dirs(pkg: str) -> list[Path]:
    dirs = []
    try:
        from ament_index_python.packages import get_package_share_directory

        dirs.append(Path(get_package_share_directory(pkg)))
    except Exception:  # not on AMENT_PREFIX_PATH: fall back to this interpreter's prefix
        pass
    dirs.append(Path(sys.prefix) / "share" / pkg)
    return dirs


def _interface_file(type_name: str, suffix: str) -> Path | None:
    pkg, name = _split_type(type_name)
    for d in _share_dirs(pkg):
        p = d / "msg" / f"{name}{suffix}"
        if p.is_file():
            return p
    return None


def _msg_dependencies(text: str, pkg: str) -> list[str]:
    """Non-primitive field types of a .msg text as sorted 'pkg/Type' names."""
    deps = set()
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        ftype = line.split()[0]
        base = re.sub(r"\[[^\]]*\]$", "", ftype)  # arrays
        base = re.sub(r"<=\d+$", "", base)  # bounded strings
        if base in _PRIMITIVES or "=" in line.split()[0]:
            continue
        if "/" in base:
            dp, dn = _split_type(base)
        elif base == "Header":
            dp, dn = "std_msgs", "Header"
        else:
            dp, dn = pkg, base
        deps.add(f"{dp}/{dn}")
    return sorted(deps)


_DEFINITIONS: dict[str, str] = {}


def message_definition(type_name: str) -> str:
    """Full ros2msg definition text of `type_name` with its dependencies, as rosbag2 stores it."""
    if type_name in _DEFINITIONS:
        return _DEFINITIONS[type_name]
    seen: set[str] = set()

    def text_of(tn: str) -> str:
        path = _interface_file(tn, ".msg")
        if path is None:
            pkg, _ = _split_type(tn)
            raise BagError(f"no .msg file for {tn} (looked in {[str(d / 'msg') for d in _share_dirs(pkg)]})")
        return path.read_text()

    def append(tn: str, depth: int) -> str:
        if depth > 50:
            raise BagError(f"message definition of {type_name}: dependency depth > 50")
        text = text_of(tn)
        pkg, _ = _split_type(tn)
        out = text
        for dep in _msg_dependencies(text, pkg):
            if dep not in seen:
                seen.add(dep)
                out += f"\n{_SEPARATOR}\nMSG: {dep}\n" + append(dep, depth + 1)
        return out

    _DEFINITIONS[type_name] = append(type_name, 0)
    return _DEFINITIONS[type_name]


def type_hash(type_name: str) -> str:
    """RIHS01 type hash from the installed type description (.json), or '' if not available."""
    path = _interface_file(type_name, ".json")
    if path is None:
        return ""
    import json

    pkg, name = _split_type(type_name)
    try:
        for entry in json.loads(path.read_text()).get("type_hashes", []):
            if entry.get("type_name") == f"{pkg}/msg/{name}":
                return str(entry.get("hash_string", ""))
    except (OSError, ValueError):
        pass
    return ""


def normalize_type(type_name: str) -> str:
    pkg, name = _split_type(type_name)
    return f"{pkg}/msg/{name}"


# --- QoS ---------------------------------------------------------------------------------------
def _enum_str(value) -> str:
    name = getattr(value, "name", None)
    return str(name if name is not None else value).lower()


def _duration_dict(d) -> dict:
    ns = getattr(d, "nanoseconds", None)
    if ns is None:
        ns = int(d) if d is not None else 0
    if ns <= 0:  # unspecified: what rmw reports for an offered profile
        return dict(_INFINITE)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def qos_to_dict(qos) -> dict:
    """An rclpy QoSProfile (or a dict already in rosbag2's form) as rosbag2's YAML QoS dict."""
    if isinstance(qos, Mapping):
        return dict(qos)
    return {
        "history": _enum_str(qos.history),
        "depth": int(qos.depth),
        "reliability": _enum_str(qos.reliability),
        "durability": _enum_str(qos.durability),
        "deadline": _duration_dict(qos.deadline),
        "lifespan": _duration_dict(qos.lifespan),
        "liveliness": _enum_str(qos.liveliness),
        "liveliness_lease_duration": _duration_dict(qos.liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(qos.avoid_ros_namespace_conventions),
    }


def qos_profiles(qos) -> list[dict]:
    """None, a profile, a list of profiles, or a YAML string -> list of rosbag2 QoS dicts."""
    if qos is None or qos == "":
        return []
    if isinstance(qos, str):
        loaded = yaml.safe_load(qos)
        return list(loaded or [])
    if isinstance(qos, (list, tuple)):
        return [qos_to_dict(q) for q in qos]
    return [qos_to_dict(qos)]


def _dump_yaml(obj) -> str:
    return yaml.safe_dump(obj, default_flow_style=False, sort_keys=False)


# --- writing -----------------------------------------------------------------------------------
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
                 custom_data: Mapping[str, str] | None = None, chunk_interval_s: float = 1.0):
        """chunk_interval_s: a chunk is also closed (and so survives a SIGKILL) when it is older than this
        in wall time, so a killed slow or short run loses at most that much; 0 disables it."""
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
            "custom_data": dict(self._custom),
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
                self._writer.finish()
            finally:
                self._file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


# --- reading -----------------------------------------------------------------------------------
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
        self.path = Path(path)
        if not self.path.is_file():
            raise BagError(f"bag {self.path}: no such file")
        with open(self.path, "rb") as fh:
            magic = fh.read(8)
        if magic != b"\x89MCAP0\r\n":
            raise BagError(f"bag {self.path}: not an MCAP file (bad magic {magic!r})")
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


def serialize(msg) -> bytes:
    """CDR bytes of `msg` as a raw subscriber receives them.

    rclpy.serialization.serialize_message returns the rmw's buffer estimate, which for empty
    float64 sequences is longer than the message (trailing padding the wire payload does not
    have; strict readers such as rosbags reject it). Cut it to the shortest prefix that still
    deserializes (binary search: deserializability is monotone in the prefix length).
    """
    from rclpy.serialization import deserialize_message, serialize_message

    data = serialize_message(msg)
    cls = type(msg)

    def ok(n: int) -> bool:
        try:
            deserialize_message(data[:n], cls)
            return True
        except Exception:
            return False

    lo, hi = 4, len(data)  # ok(hi) holds
    if not ok(hi - 1):
        return data
    with _quiet_stderr():  # failed tries print "sequence size exceeds remaining buffer"
        while lo < hi:
            mid = (lo + hi) // 2
            if ok(mid):
                hi = mid
            else:
                lo = mid + 1
    return data[:hi]


_STDERR_LOCK = threading.Lock()


class _quiet_stderr:
    """Silence C-level writes to fd 2 for a moment."""

    def __enter__(self):
        _STDERR_LOCK.acquire()
        try:
            sys.stderr.flush()
            self._saved = os.dup(2)
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, 2)
            os.close(devnull)
        except OSError:
            self._saved = None
        return self

    def __exit__(self, *exc):
        if self._saved is not None:
            os.dup2(self._saved, 2)
            os.close(self._saved)
        _STDERR_LOCK.release()
        return False


def read_decoded(path, topics: Iterable[str] | None = None) -> Iterator[tuple[BagMessage, object]]:
    for m in read_messages(path, topics):
        yield m, decode(m)


# --- info / recover ----------------------------------------------------------------------------
def _summary(path: Path):
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as fh:
            reader = make_reader(fh)
            summary = reader.get_summary()
            if summary is None or summary.statistics is None:
                return None, None, {}
            header = reader.get_header()
            meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
            return summary, header, meta
    except Exception:  # no footer / summary: caller scans
        return None, None, {}


def info(path) -> dict:
    """Topics, types, counts, start/end/duration of a bag; scans chunks if it has no summary."""
    path = Path(path)
    reader = BagReader(path)  # checks existence and magic
    summary, header, meta = _summary(path)
    topics: dict[str, dict] = {}
    if summary is not None:
        st = summary.statistics
        for cid, ch in sorted(summary.channels.items()):
            schema = summary.schemas.get(ch.schema_id)
            topics[ch.topic] = {"topic": ch.topic, "type": schema.name if schema else "",
                                "count": int(st.channel_message_counts.get(cid, 0)),
                                "offered_qos_profiles": ch.metadata.get("offered_qos_profiles", ""),
                                "topic_type_hash": ch.metadata.get("topic_type_hash", "")}
        count = int(st.message_count)
        start = int(st.message_start_time) if count else None
        end = int(st.message_end_time) if count else None
        finished, truncated, error, chunks = True, False, "", int(st.chunk_count)
    else:
        start = end = None
        count = 0
        for m in reader.messages():
            count += 1
            start = m.log_time_ns if start is None else min(start, m.log_time_ns)
            end = m.log_time_ns if end is None else max(end, m.log_time_ns)
            t = topics.get(m.topic)
            if t is None:
                t = topics[m.topic] = {"topic": m.topic, "type": m.type, "count": 0}
            t["count"] += 1
        for ch in reader.channels.values():  # channels declared but without messages
            if ch.topic not in topics:
                topics[ch.topic] = {"topic": ch.topic, "type": reader.type_of(ch), "count": 0}
        for t in topics.values():
            ch = next((c for c in reader.channels.values() if c.topic == t["topic"]), None)
            t["offered_qos_profiles"] = ch.metadata.get("offered_qos_profiles", "") if ch else ""
            t["topic_type_hash"] = ch.metadata.get("topic_type_hash", "") if ch else ""
        header, meta = reader.header, reader.metadata
        finished, truncated, error, chunks = reader.finished, reader.truncated, reader.error, None
    return {
        "path": str(path),
        "size_bytes": path.stat().st_size,
        "profile": header.profile if header else "",
        "library": header.library if header else "",
        "has_summary": summary is not None,
        "finished": finished,
        "truncated": truncated,
        "error": error,
        "chunk_count": chunks,
        "has_rosbag2_metadata": "serialized_metadata" in meta.get("rosbag2", {}),
        "message_count": count,
        "start_ns": start,
        "end_ns": end,
        "duration_s": (end - start) * 1e-9 if start is not None else 0.0,
        "topics": sorted(topics.values(), key=lambda t: t["topic"]),
    }


def format_info(d: Mapping) -> str:
    """Human-readable `info` (like `ros2 bag info`)."""
    lines = [
        f"Files:             {d['path']}",
        f"Bag size:          {d['size_bytes'] / 1024:.1f} KiB",
        "Storage id:        mcap (profile " + repr(d["profile"]) + ")",
        f"Duration:          {d['duration_s']:.3f} s",
    ]
    if d["start_ns"] is not None:
        lines.append(f"Start / end:       {d['start_ns'] * 1e-9:.6f} s / {d['end_ns'] * 1e-9:.6f} s")
    state = "finished (summary present)" if d["has_summary"] else (
        "NOT finished (no summary, messages counted by scanning)" + (f"; truncated: {d['error']}" if d["truncated"] else ""))
    lines.append(f"State:             {state}")
    lines.append(f"Messages:          {d['message_count']}")
    width = max((len(t["topic"]) for t in d["topics"]), default=0)
    for i, t in enumerate(d["topics"]):
        head = "Topic information: " if i == 0 else " " * 19
        lines.append(f"{head}{t['topic']:<{width}}  {t['type']:<40} count: {t['count']}")
    return "\n".join(lines)


def recover(src, dst, compression: str = "zstd", chunk_size: int = DEFAULT_CHUNK_SIZE) -> dict:
    """Rewrite the readable messages of a (possibly truncated) bag into a finished bag at `dst`.

    Keeps schemas, channel QoS and type hashes, and message times. Returns counts and whether the
    source was truncated.
    """
    src, dst = Path(src), Path(dst)
    if src.resolve() == dst.resolve():
        raise BagError(f"recover: destination {dst} must differ from the source")
    reader = BagReader(src)
    writer = BagWriter(dst, compression=compression, chunk_size=chunk_size, custom_data={"recovered_from": src.name})
    declared: set[int] = set()

    def declare_new_channels():
        for cid, ch in reader.channels.items():
            if cid not in declared:
                declared.add(cid)
                schema = reader.schemas.get(ch.schema_id)
                if schema is None:
                    continue
                writer.add_topic(ch.topic, schema.name, qos=ch.metadata.get("offered_qos_profiles", ""),
                                 topic_type_hash=ch.metadata.get("topic_type_hash", ""),
                                 schema_text=schema.data.decode())

    try:
        for m in reader.messages():
            declare_new_channels()
            writer.write(m.topic, None, m.data, m.log_time_ns, m.publish_time_ns, m.sequence)
        declare_new_channels()
    finally:
        writer.close()
    return {"source": str(src), "output": str(dst), "message_count": writer.message_count,
            "counts": writer.counts(), "source_truncated": reader.truncated, "source_error": reader.error}


__all__ = ["BagError", "BagWriter", "BagReader", "BagMessage", "read_messages", "read_decoded", "decode",
           "info", "format_info", "recover", "message_definition", "type_hash", "qos_profiles",
           "qos_to_dict", "normalize_type", "DEFAULT_CHUNK_SIZE"]
