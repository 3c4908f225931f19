"""ROS adapter of the Foxglove live view: raw (CDR) subscriptions to the TSR topics fed to a LiveSink.

Standalone: `ros2 run tsr_msgs_py foxglove_bridge --ros-args -p port:=8765` (or `foxglove_bridge ...`);
parameters: port (0..65535, 0 = any free), host (default 127.0.0.1), topics (default: every topic of
topics.TOPIC_TYPES). A bad parameter or a port in use: one line on stderr, exit 2.

In-process (the SIL runner, `tsr-sil --foxglove [PORT]`):
    bridge = start_bridge(port)            # raises LiveError (one line) if the port cannot be bound
    executor.add_node(bridge); ...; bridge.close(); bridge.destroy_node()
The callbacks take only the bytes (no MessageInfo), so the node runs on the SingleThreadedExecutor and on
rclpy's EventsExecutor alike.

Log time of a message = its own stamp (simulated time: every TSR type starts with a header or a Time),
else the last /clock seen; every /clock message is also broadcast as the viewer's current time. The
bridge always listens to /clock for that; it serves /clock as a topic only if `topics` names it. The latched
(transient-local) topics are re-sent to each new subscriber (LiveSink `latched`).
"""
from __future__ import annotations

import json
import sys
from typing import Iterable

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile

from . import topics as T
from .bag_schema import normalize_type
from .foxglove_live import DEFAULT_HOST, DEFAULT_PORT, LiveError, LiveSink, cdr_leading_time_ns
from .params import ParamSpec, ParameterRefused, declare_parameters

# Per-topic queue of the bridge: a live view that falls behind drops its oldest samples (keep-last), it
# never holds the publishers back (they are keep-last too, see topics.LOCKSTEP_DEPTH).
LIVE_DEPTH = 100
PARAMS = (
    ParamSpec("port", DEFAULT_PORT, "TCP port of the Foxglove WebSocket server (0: any free port)", (0, 65535)),
    ParamSpec("host", DEFAULT_HOST, "address to bind (127.0.0.1: this machine only)"),
    ParamSpec("topics", list(T.TOPIC_TYPES), "TSR topics to serve (names of tsr_msgs_py.topics.TOPIC_TYPES)"),
)


def _latched(offered: QoSProfile) -> bool:
    """A latched topic (plan, status): transient-local with a history of one. The lockstep streams are
    transient-local too (a late match still gets t = 0) but deep: they are streams, not latched values."""
    return offered.durability == DurabilityPolicy.TRANSIENT_LOCAL and offered.depth <= 1


def _live_qos(offered: QoSProfile) -> QoSProfile:
    """Same reliability and durability as offered (latched topics arrive late too), keep-last LIVE_DEPTH."""
    depth = 1 if _latched(offered) else LIVE_DEPTH
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=offered.reliability,
                      durability=offered.durability)


def check_topics(names) -> list[str]:
    """The topic list as given, each a TSR topic and none twice; else ParameterRefused."""
    names = list(names)
    if not names or not all(isinstance(n, str) and n for n in names):
        raise ParameterRefused(f"topics={names!r}: give one or more topic names")
    unknown = [n for n in names if n not in T.TOPIC_TYPES]
    if unknown:
        raise ParameterRefused(f"topics: not TSR topics: {', '.join(unknown)} (known: {', '.join(T.TOPIC_TYPES)})")
    if len(set(names)) != len(names):
        raise ParameterRefused(f"topics: {names!r} names a topic twice")
    return names


class FoxgloveBridge(Node):
    """Serve TSR topics live to Foxglove (see the module doc)."""

    def __init__(self, node_name: str = "tsr_foxglove_bridge", **node_kwargs):
        super().__init__(node_name, **node_kwargs)
        self.sink = None
        try:
            values = declare_parameters(self, PARAMS)
            self.topics = check_topics(values["topics"])
            # every channel exists before the server accepts a client (LiveSink.__init__)
            self.sink = LiveSink(port=values["port"], host=values["host"],  # LiveError: port in use, bad host
                                 topics={t: T.TOPIC_TYPES[t][0] for t in self.topics},
                                 latched=[t for t in self.topics if _latched(T.TOPIC_TYPES[t][1])])
        except BaseException:
            super().destroy_node()  # a refused start leaves no node behind in the caller's context
            raise
        self.clock_ns = 0  # last /clock seen [ns]
        self._subs = {}
        for topic in self.topics:
            type_name, qos = T.TOPIC_TYPES[topic]
            self._subscribe(topic, type_name, qos)
        if T.CLOCK not in self._subs:
            self._subscribe(T.CLOCK, T.TOPIC_TYPES[T.CLOCK][0], T.CLOCK_QOS, serve=False)
        self.add_on_set_parameters_callback(self._refuse_changes)
        self.get_logger().info(f"Foxglove live view on {self.url} ({len(self.topics)} topics)")

    @staticmethod
    def _refuse_changes(params):
        from rcl_interfaces.msg import SetParametersResult

        names = [p.name for p in params if p.name in {spec.name for spec in PARAMS}]
        if names:
            return SetParametersResult(successful=False,
                                       reason=f"{', '.join(names)}: read at start only; restart the bridge")
        return SetParametersResult(successful=True)

    @property
    def url(self) -> str:
        return self.sink.url

    @property
    def port(self) -> int:
        return self.sink.port

    def _subscribe(self, topic: str, type_name: str, offered: QoSProfile, serve: bool = True) -> None:
        from .bag import message_class

        type_name = normalize_type(type_name)
        if topic == T.CLOCK:
            def callback(data, _serve=serve, _type=type_name):
                self._on_clock(data, _serve, _type)
        else:
            def callback(data, _topic=topic, _type=type_name):
                self._on_message(_topic, _type, data)
        self._subs[topic] = self.create_subscription(message_class(type_name), topic, callback, _live_qos(offered),
                                                     raw=True)

    def _on_message(self, topic: str, type_name: str, data: bytes) -> None:
        if self.sink.closed:
            return
        t = self.sink.message_time_ns(type_name, data)
        self.sink.log(topic, type_name, data, self.clock_ns if t is None else t)

    def _on_clock(self, data: bytes, serve: bool, type_name: str) -> None:
        if self.sink.closed:
            return
        t = cdr_leading_time_ns(data)
        if t is not None:
            self.clock_ns = t
            self.sink.broadcast_time(t)
        if serve:
            self.sink.log(T.CLOCK, type_name, data, self.clock_ns)

    def counts(self) -> dict[str, int]:
        """Messages served per topic so far."""
        return self.sink.counts()

    def close(self) -> None:
        """Stop the server and log what it served (idempotent); the node stays until destroy_node()."""
        if self.sink is None or self.sink.closed:
            return
        counts = self.sink.counts()
        self.sink.close()
        line = f"served {sum(counts.values())} messages: {json.dumps(counts)}"
        try:
            self.get_logger().info(line)
        except Exception:  # logging already shut down (stop signal)
            print(f"[{self.get_name()}] {line}", file=sys.stderr, flush=True)

    def destroy_node(self):
        self.close()
        return super().destroy_node()


def start_bridge(port: int = DEFAULT_PORT, host: str = DEFAULT_HOST, topics: Iterable[str] | None = None,
                 node_name: str = "tsr_foxglove_bridge", **node_kwargs) -> FoxgloveBridge:
    """A FoxgloveBridge serving on host:port (what `tsr-sil --foxglove PORT` hosts in its executor).
    Raises LiveError or ParameterRefused (one line each) for a port in use, out of range or bad topics."""
    from rclpy.parameter import Parameter

    overrides = [Parameter("port", value=int(port)), Parameter("host", value=str(host))]
    if topics is not None:
        overrides.append(Parameter("topics", value=list(topics)))
    overrides += list(node_kwargs.pop("parameter_overrides", []))
    return FoxgloveBridge(node_name, parameter_overrides=overrides, **node_kwargs)


def main(argv=None) -> int:
    from .node_main import spin_node

    return spin_node(FoxgloveBridge, "foxglove_bridge", (LiveError,), argv, on_stop=lambda node: node.close())


if __name__ == "__main__":
    sys.exit(main())
