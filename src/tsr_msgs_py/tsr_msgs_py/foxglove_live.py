"""Live view over the Foxglove WebSocket protocol (Foxglove SDK server), without ROS.

A `LiveSink` hosts a Foxglove SDK WebSocket server and logs raw CDR messages on one channel per topic,
with the same topic names, schema names (`pkg/msg/Type`), schema text (ros2msg, bag_schema's
message_definition: what our MCAP bags store) and message encoding (`cdr`) as the bags, so a layout
made for a bag works live. The ROS side (foxglove_bridge) only feeds it bytes.

    sink = LiveSink(port=8765)                       # binds 127.0.0.1:8765 or raises LiveError
    sink.log("/tsr/state", "sensor_msgs/msg/JointState", cdr_bytes, log_time_ns)
    sink.broadcast_time(clock_ns)                    # the viewer's clock follows simulated time
    sink.close()

Log times are simulated time: `message_time_ns` reads the stamp a message starts with (std_msgs/Header
or a builtin_interfaces/Time as first field: every TSR topic), the caller falls back to the last /clock.
Protocol: the SDK server speaks subprotocol `foxglove.sdk.v1` (the renamed, wire-identical successor of
`foxglove.websocket.v1`, which this server refuses with HTTP 400); see docs/foxglove.md.
"""
from __future__ import annotations

import re
import struct
import threading
from typing import Iterable, Mapping

from foxglove.websocket import ServerListener

from .bag_schema import MESSAGE_ENCODING, SCHEMA_ENCODING, BagError, message_definition, normalize_type

DEFAULT_PORT = 8765  # the Foxglove app's default connection string ws://localhost:8765
DEFAULT_HOST = "127.0.0.1"  # loopback only: serving other hosts is an explicit choice
SERVER_NAME = "tsr-sil"
SUBPROTOCOL = "foxglove.sdk.v1"
_CDR_LE = (0x00, 0x01)  # encapsulation header: {0x00, 0x01} little endian, {0x00, 0x00} big endian
_CDR_BE = (0x00, 0x00)
_STAMP_FIRST = re.compile(r"^\s*(std_msgs/(msg/)?Header|Header|builtin_interfaces/(msg/)?Time)\s+\w+")


class LiveError(ValueError):
    """The live server cannot start or a message cannot be served; the message says why (one line)."""


def check_port(port) -> int:
    """A TCP port 0..65535 (0: any free port), else LiveError."""
    if isinstance(port, bool) or not isinstance(port, int):
        raise LiveError(f"port {port!r}: expected an integer 0..65535")
    if not 0 <= port <= 65535:
        raise LiveError(f"port {port}: out of range 0..65535")
    return port


def stamp_first(type_name: str) -> bool:
    """Whether the message type's first field is a std_msgs/Header or a builtin_interfaces/Time."""
    for line in message_definition(type_name).splitlines():
        line = line.split("#", 1)[0].strip()
        if line and "=" not in line:  # constants (TYPE NAME=VALUE) take no bytes
            return bool(_STAMP_FIRST.match(line))
    return False


def cdr_leading_time_ns(data: bytes) -> int | None:
    """The builtin_interfaces/Time (int32 sec, uint32 nanosec) a CDR message starts with, in ns; None if
    the bytes are too short or the encapsulation is not plain CDR."""
    if len(data) < 12:
        return None
    head = (data[0], data[1])
    if head == _CDR_LE:
        sec, nsec = struct.unpack_from("<iI", data, 4)
    elif head == _CDR_BE:
        sec, nsec = struct.unpack_from(">iI", data, 4)
    else:
        return None
    if sec < 0 or nsec >= 1_000_000_000:
        return None
    return sec * 1_000_000_000 + nsec


class LiveSink:
    """A Foxglove SDK WebSocket server with one channel per topic (ros2msg schema, cdr messages).

    Thread-safe. Channels are made on first use (or by add_topic), from the installed .msg files; a
    topic keeps its first type. `port=0` binds any free port (see .port)."""

    def __init__(self, port: int = DEFAULT_PORT, host: str = DEFAULT_HOST, name: str = SERVER_NAME,
                 topics: Mapping[str, str] | None = None, latched: Iterable[str] = (),
                 message_backlog_size: int | None = None):
        """topics: {topic: type} advertised from the start. Give every topic known up front here: a channel
        added while a client connects can be advertised to it before the server takes its subscription
        (seen with foxglove-sdk 0.30.3: "attempted to subscribe to unknown channel", no data on it).
        latched: topics whose last message is logged again when a client subscribes (the plan and the status
        topics are sent once; a viewer that connects later would never see them otherwise). The other
        subscribers of that channel get it again too."""
        import foxglove
        from foxglove.websocket import Capability

        check_port(port)
        if not isinstance(host, str) or not host.strip():
            raise LiveError(f"host {host!r}: expected a host name or address")
        self._foxglove = foxglove
        self._context = foxglove.Context()  # private: channels of this sink go to this server only
        self._lock = threading.Lock()
        self._channels: dict[str, tuple[str, object]] = {}  # topic -> (type, channel)
        self._stamp_first: dict[str, bool] = {}
        self._counts: dict[str, int] = {}
        self.closed = False
        self._latched = set(latched)
        self._last: dict[str, tuple[bytes, int]] = {}  # latched topic -> (data, log time)
        for topic, type_name in (topics or {}).items():
            self._channel_locked(topic, normalize_type(type_name))
        try:
            self._server = foxglove.start_server(name=name, host=host, port=port, context=self._context,
                                                 capabilities=[Capability.Time], server_listener=_Listener(self),
                                                 message_backlog_size=message_backlog_size)
        except (RuntimeError, OverflowError, ValueError) as exc:
            for _, channel in self._channels.values():
                channel.close()
            raise LiveError(f"cannot serve on {host}:{port}: {_sdk_reason(exc)}") from None
        self.host = host
        self.port = int(self._server.port)

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def add_topic(self, topic: str, type_name: str) -> None:
        """Advertise a topic now (idempotent for the same type); see __init__ on clients connecting meanwhile."""
        with self._lock:
            self._channel_locked(topic, normalize_type(type_name))

    def _channel_locked(self, topic: str, type_name: str):
        if self.closed:
            raise LiveError("the live server is closed")
        known = self._channels.get(topic)
        if known is not None:
            if known[0] != type_name:
                raise LiveError(f"topic {topic}: served as {known[0]}, not {type_name}")
            return known[1]
        try:
            text = message_definition(type_name)
        except BagError as exc:
            raise LiveError(str(exc)) from None
        schema = self._foxglove.Schema(name=type_name, encoding=SCHEMA_ENCODING, data=text.encode())
        channel = self._foxglove.Channel(topic, schema=schema, message_encoding=MESSAGE_ENCODING,
                                         context=self._context)
        self._channels[topic] = (type_name, channel)
        self._counts[topic] = 0
        return channel

    def log(self, topic: str, type_name: str, data: bytes, log_time_ns: int) -> None:
        """Serve one raw CDR message (with its 4-byte encapsulation header) at log time `log_time_ns`."""
        data, log_time_ns = bytes(data), int(log_time_ns)
        with self._lock:
            channel = self._channel_locked(topic, normalize_type(type_name))
            self._counts[topic] += 1
            if topic in self._latched:
                self._last[topic] = (data, log_time_ns)
        channel.log(data, log_time=log_time_ns)

    def _resend_latched(self, topic: str) -> None:
        with self._lock:
            last = self._last.get(topic) if not self.closed else None
            channel = self._channels.get(topic, (None, None))[1]
        if last is not None and channel is not None:
            channel.log(last[0], log_time=last[1])

    def message_time_ns(self, type_name: str, data: bytes) -> int | None:
        """The simulated time a message holds for (its leading stamp), or None if its type has none."""
        type_name = normalize_type(type_name)
        first = self._stamp_first.get(type_name)
        if first is None:
            try:
                first = self._stamp_first[type_name] = stamp_first(type_name)
            except BagError:
                first = self._stamp_first[type_name] = False
        return cdr_leading_time_ns(data) if first else None

    def broadcast_time(self, time_ns: int) -> None:
        """Tell the clients the current (simulated) time."""
        if not self.closed:
            self._server.broadcast_time(int(time_ns))

    def counts(self) -> dict[str, int]:
        """Messages logged per topic (whether or not a client was subscribed)."""
        with self._lock:
            return dict(self._counts)

    def close(self) -> None:
        """Stop the server (idempotent)."""
        with self._lock:
            if self.closed:
                return
            self.closed = True
            channels = [c for _, c in self._channels.values()]
        for c in channels:
            c.close()
        self._server.stop()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class _Listener(ServerListener):
    """Server callbacks (SDK threads): a new subscription to a latched topic gets its last message; the
    other callbacks keep the protocol's defaults (do nothing)."""

    def __init__(self, sink: LiveSink):
        self._sink = sink

    def on_subscribe(self, client, channel) -> None:
        self._sink._resend_latched(channel.topic)


def _sdk_reason(exc: BaseException) -> str:
    text = " ".join(str(exc).split()).removeprefix("FoxgloveError: ")
    if isinstance(exc, OverflowError):
        return "port out of range 0..65535"
    return text or type(exc).__name__
