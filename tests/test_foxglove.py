"""Foxglove live view: LiveSink (Foxglove SDK server) and the ROS FoxgloveBridge, checked with a real protocol
client (the `websockets` package, not our code) that reads serverInfo / advertise, subscribes, takes the binary
message-data frames and decodes their CDR with an independent decoder (mcap_ros2) from the advertised schema;
and the shipped layout docs/foxglove/tsr_layout.json."""
import json
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from cdr_helpers import serialize
from conftest import spin_until
from tsr_msgs_py import topics as T
from tsr_msgs_py import views
from tsr_msgs_py.bag_schema import message_definition
from tsr_msgs_py.foxglove_live import SUBPROTOCOL, LiveError, LiveSink, cdr_leading_time_ns

REPO = Path(__file__).resolve().parents[1]
LAYOUT = REPO / "docs" / "foxglove" / "tsr_layout.json"
JS = "sensor_msgs/msg/JointState"
OLD_SUBPROTOCOL = "foxglove.websocket.v1"
WAIT_S = 30.0  # failure bound only: every wait below ends as soon as its condition holds


# --- a protocol client (websockets) ------------------------------------------------------------
class Client:
    """Foxglove WebSocket client over the `websockets` package: JSON ops and binary frames per the protocol."""

    def __init__(self, url, subprotocols=(OLD_SUBPROTOCOL, SUBPROTOCOL)):
        self._connect = connect(url, subprotocols=list(subprotocols), open_timeout=WAIT_S)
        self.ws = None
        self.server_info = None
        self.channels = {}  # topic -> advertised channel
        self.frames = []  # (opcode, bytes after the opcode)

    def pump(self, timeout_s):
        """Take what arrives within timeout_s (one frame at most)."""
        try:
            frame = self.ws.recv(timeout=timeout_s)
        except TimeoutError:
            return
        if isinstance(frame, str):
            msg = json.loads(frame)
            if msg["op"] == "serverInfo":
                self.server_info = msg
            elif msg["op"] == "advertise":
                self.channels.update({c["topic"]: c for c in msg["channels"]})
        else:
            self.frames.append((frame[0], frame[1:]))

    def until(self, predicate, between=lambda: None):
        deadline = time.monotonic() + WAIT_S
        while not predicate():
            assert time.monotonic() < deadline, "no answer from the server"
            between()
            self.pump(0.05)

    def subscribe(self, topic, sub_id):
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": sub_id,
                                                                       "channelId": self.channels[topic]["id"]}]}))

    def message_data(self, sub_id):
        """(log time ns, payload) of the message-data frames (opcode 0x01) of a subscription."""
        out = []
        for op, body in self.frames:
            if op == 0x01 and struct.unpack_from("<I", body, 0)[0] == sub_id:
                out.append((struct.unpack_from("<Q", body, 4)[0], body[12:]))
        return out

    def times(self):
        return [struct.unpack_from("<Q", body, 0)[0] for op, body in self.frames if op == 0x02]

    def __enter__(self):
        self.ws = self._connect.__enter__()
        return self

    def __exit__(self, *exc):
        return self._connect.__exit__(*exc)


def decode(channel, payload):
    """The payload decoded by mcap_ros2 from the schema the server advertised (not from our type support)."""
    from mcap.records import Schema
    from mcap_ros2.decoder import DecoderFactory

    schema = Schema(id=1, name=channel["schemaName"], encoding=channel["schemaEncoding"],
                    data=channel["schema"].encode())
    return DecoderFactory().decoder_for(channel["encoding"], schema)(payload)


def state_cdr(t, x):
    return serialize(views.State(t, x).to_msg())


X = np.array([1400.0, -0.5, 0.25, 0.01, -0.1, 0.002])


# --- the sink alone ----------------------------------------------------------------------------
def test_sink_serves_a_state_that_an_independent_client_decodes():
    with LiveSink(port=0) as sink:
        sink.add_topic(T.STATE, JS)
        with Client(sink.url) as client:
            assert client.ws.subprotocol == SUBPROTOCOL
            client.until(lambda: client.server_info is not None and T.STATE in client.channels)
            assert "time" in client.server_info["capabilities"]
            ch = client.channels[T.STATE]
            assert (ch["encoding"], ch["schemaName"], ch["schemaEncoding"]) == ("cdr", JS, "ros2msg")
            assert ch["schema"] == message_definition(JS)  # the text our bags store
            client.subscribe(T.STATE, 3)
            stamp_ns = 12_500_000_000
            # the server takes the subscription asynchronously: log until a frame comes back
            client.until(lambda: client.message_data(3),
                         lambda: sink.log(T.STATE, JS, state_cdr(12.5, X), stamp_ns))
            log_time, payload = client.message_data(3)[0]
            msg = decode(ch, payload)
            assert log_time == stamp_ns
            assert list(msg.name) == list(views.STATE_JOINTS)
            assert list(msg.position) == [X[0], X[2], X[4]] and list(msg.velocity) == [X[1], X[3], X[5]]
            assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (12, 500_000_000)
            sink.broadcast_time(7_000_000_000)
            client.until(lambda: client.times())
            assert client.times()[-1] == 7_000_000_000


def test_a_late_client_gets_the_last_latched_message(caplog):
    """The plan is sent once at the start of a run: a viewer that subscribes later still gets it."""
    traj = "trajectory_msgs/msg/JointTrajectory"
    with LiveSink(port=0, topics={T.TRAJECTORY: traj, T.STATE: JS}, latched=[T.TRAJECTORY]) as sink:
        t = np.linspace(0.0, 10.0, 5)
        plan = views.Trajectory(t, np.tile(X, (5, 1)), np.zeros((5, 4)))
        sink.log(T.TRAJECTORY, traj, serialize(plan.to_msg()), 0)
        sink.log(T.STATE, JS, state_cdr(1.0, X), 1_000_000_000)  # not latched: gone for a late client
        with Client(sink.url) as client:
            client.until(lambda: {T.TRAJECTORY, T.STATE} <= set(client.channels))
            client.subscribe(T.TRAJECTORY, 5)
            client.subscribe(T.STATE, 6)
            client.until(lambda: client.message_data(5))
            client.pump(0.2)
            log_time, payload = client.message_data(5)[0]
            msg = decode(client.channels[T.TRAJECTORY], payload)
            assert log_time == 0 and len(msg.points) == 5 and list(msg.joint_names) == list(views.STATE_JOINTS)
            assert not client.message_data(6)
            client.ws.send(json.dumps({"op": "unsubscribe", "subscriptionIds": [5, 6]}))
            client.pump(0.3)
    assert "Callback failed" not in caplog.text  # the SDK's report (Python logging) of a listener error


def test_sink_refuses_the_old_subprotocol_name_alone():
    """The SDK server speaks foxglove.sdk.v1 (wire-identical to foxglove.websocket.v1): a client offering
    only the old name is refused in the handshake; the Foxglove app offers both (docs/foxglove.md)."""
    with LiveSink(port=0) as sink:
        with pytest.raises(InvalidStatus, match="400"):
            connect(sink.url, subprotocols=[OLD_SUBPROTOCOL], open_timeout=WAIT_S)


def test_bad_ports_and_hosts_are_one_line_errors():
    with pytest.raises(LiveError, match="out of range"):
        LiveSink(port=65536)
    with pytest.raises(LiveError, match="out of range"):
        LiveSink(port=-1)
    with pytest.raises(LiveError, match="integer"):
        LiveSink(port="8765")
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(LiveError, match="in use") as err:
            LiveSink(port=port)
        assert str(port) in str(err.value) and "\n" not in str(err.value)


def test_a_topic_keeps_its_type_and_leading_stamps_are_read():
    with LiveSink(port=0) as sink:
        sink.add_topic(T.STATE, JS)
        with pytest.raises(LiveError, match="served as"):
            sink.log(T.STATE, "geometry_msgs/msg/PoseStamped", b"\x00\x01\x00\x00" + bytes(8), 0)
        assert sink.message_time_ns(JS, state_cdr(3.25, X)) == 3_250_000_000
        assert sink.message_time_ns("std_msgs/msg/String", b"\x00\x01\x00\x00" + bytes(12)) is None
    big_endian = b"\x00\x00\x00\x00" + struct.pack(">iI", 5, 7)
    assert cdr_leading_time_ns(big_endian) == 5_000_000_007
    assert cdr_leading_time_ns(b"\x00\x01\x00\x00\x01") is None  # too short


# --- the ROS bridge ----------------------------------------------------------------------------
@pytest.mark.parametrize("executor_kind", ["single_threaded", "events"])
def test_bridge_serves_published_states_with_their_stamps(ros_context, executor_kind):
    """A plain rclpy publisher -> FoxgloveBridge -> websocket client: names and values survive, the log time is
    the state's stamp (simulated time), /clock becomes the server's time. Both executors the runner uses."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.experimental import EventsExecutor
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from tsr_msgs_py.foxglove_bridge import start_bridge

    bridge = start_bridge(0, topics=[T.STATE, T.TRAJECTORY], context=ros_context)
    node = rclpy.create_node("fake_plant", context=ros_context)
    executor = (SingleThreadedExecutor if executor_kind == "single_threaded" else EventsExecutor)(context=ros_context)
    try:
        pub = node.create_publisher(JointState, T.STATE, T.STATE_QOS)
        clock_pub = node.create_publisher(Clock, T.CLOCK, T.CLOCK_QOS)
        executor.add_node(bridge)
        executor.add_node(node)
        assert spin_until(executor, lambda: pub.get_subscription_count() >= 1
                          and clock_pub.get_subscription_count() >= 1, WAIT_S)
        k = [0]

        def publish_and_spin():
            k[0] += 1
            clock_pub.publish(Clock(clock=views.seconds_to_stamp(0.1 * k[0])))
            pub.publish(views.State(0.1 * k[0] + 0.05, X).to_msg())  # not the clock's time: the stamp counts
            executor.spin_once(timeout_sec=0.01)

        with Client(bridge.url) as client:
            client.until(lambda: {T.STATE, T.TRAJECTORY} <= set(client.channels))
            assert T.CLOCK not in client.channels  # listened to for the time, not served: not in `topics`
            client.subscribe(T.STATE, 1)
            client.until(lambda: client.message_data(1) and client.times(), publish_and_spin)
        for log_time, payload in client.message_data(1):
            msg = decode(client.channels[T.STATE], payload)
            assert list(msg.name) == list(views.STATE_JOINTS)
            assert list(msg.position) == [X[0], X[2], X[4]]
            assert log_time == msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        assert all(t % 100_000_000 == 0 and 0 < t <= round(0.1 * k[0] * 1e9) for t in client.times())
        assert bridge.counts()[T.STATE] >= len(client.message_data(1))
    finally:
        executor.shutdown()
        bridge.destroy_node()
        node.destroy_node()


def test_bridge_parameters_are_read_at_start_only(ros_context):
    from rclpy.parameter import Parameter

    from tsr_msgs_py.foxglove_bridge import start_bridge

    bridge = start_bridge(0, context=ros_context)
    try:
        result = bridge.set_parameters([Parameter("port", value=9999)])[0]
        assert not result.successful and "restart" in result.reason
        assert bridge.get_parameter("port").value == 0 and bridge.port > 0
    finally:
        bridge.destroy_node()


def test_start_bridge_refuses_bad_parameters(ros_context):
    from tsr_msgs_py.foxglove_bridge import start_bridge
    from tsr_msgs_py.params import ParameterRefused

    with pytest.raises(ParameterRefused, match="port=70000: out of range"):
        start_bridge(70000, context=ros_context)
    with pytest.raises(ParameterRefused, match="not TSR topics: /nope"):
        start_bridge(0, topics=["/nope"], context=ros_context)


def _bridge_exe():
    """lib/tsr_msgs_py/foxglove_bridge: what `ros2 run tsr_msgs_py foxglove_bridge` runs."""
    return Path(sys.prefix) / "lib" / "tsr_msgs_py" / "foxglove_bridge"


@pytest.mark.parametrize("args, named", [(["-p", "port:=70000"], "port=70000"), (["-p", "port:=abc"], "port"),
                                          (["-p", "topics:=[/nope]"], "/nope")])
def test_executable_bad_parameters_exit_2_one_line(args, named):
    out = subprocess.run([str(_bridge_exe()), "--ros-args", *args], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and named in lines[0] and lines[0].startswith("foxglove_bridge: refused parameters:")


def test_executable_port_in_use_exit_2_one_line():
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        out = subprocess.run([str(_bridge_exe()), "--ros-args", "-p", f"port:={port}"], capture_output=True,
                             text=True, timeout=60)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "in use" in lines[0] and str(port) in lines[0]


# --- the shipped layout ------------------------------------------------------------------------
def _layout_topics(node, found):
    """Every topic a layout names: message paths ('/topic.field...'), topicToRender, 3D topic keys."""
    if isinstance(node, dict):
        for key, value in node.items():
            if key == "topics" and isinstance(value, dict):
                found.update(value)
            if key in ("value", "topicToRender", "topicPath") and isinstance(value, str) and value.startswith("/"):
                found.add(_path_topic(value))
            _layout_topics(value, found)
    elif isinstance(node, list):
        for item in node:
            _layout_topics(item, found)
    return found


def _path_topic(path):
    """'/tsr/state.position[0]' -> '/tsr/state' (topic names have no '.', '[' or '{')."""
    for i, ch in enumerate(path):
        if ch in ".[{":
            return path[:i]
    return path


def test_layout_parses_and_names_only_topics_we_publish():
    layout = json.loads(LAYOUT.read_text())
    panels = layout["configById"]
    named = _layout_topics(panels, set())
    assert named and named <= set(T.TOPIC_TYPES), named - set(T.TOPIC_TYPES)
    for path in _x_paths(panels):
        assert _path_topic(path) in T.TOPIC_TYPES, path
    # every panel id in the mosaic has a config, and every config is placed
    assert _mosaic_ids(layout["layout"]) == set(panels)
    kinds = {pid.split("!")[0] for pid in panels}
    assert {"Plot", "3D", "DiagnosticSummary", "DiagnosticStatusPanel"} <= kinds
    three_d = next(c for pid, c in panels.items() if pid.startswith("3D!"))
    assert three_d["followTf"] == views.FRAME_ID
    assert {T.TETHER_MARKER, T.ROBOT_POSE} <= {t for t, s in three_d["topics"].items() if s.get("visible")}
    plotted = {_path_topic(p["value"]) for pid, c in panels.items() if pid.startswith("Plot!") for p in c["paths"]}
    assert {T.STATE, T.TRAJECTORY, T.COMMAND, T.DEPLOYER_STATE} <= plotted


def _x_paths(panels):
    for config in panels.values():
        for p in config.get("paths", []):
            if "xValuePath" in p:
                yield p["xValuePath"]
        if config.get("xAxisPath"):
            yield config["xAxisPath"]["value"]


def _mosaic_ids(node):
    if isinstance(node, str):
        return {node}
    return _mosaic_ids(node["first"]) | _mosaic_ids(node["second"])


def test_layout_file_is_what_its_generator_writes():
    out = subprocess.run([sys.executable, str(LAYOUT.parent / "make_layout.py"), "--check"], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stdout + out.stderr


# --- a real run, watched live ------------------------------------------------------------------
def test_a_sil_run_served_by_the_bridge_executable(ros_context, reference_plan):
    """foxglove_bridge (its own process, any free port) serving a tsr-sil run (saved plan): the client decodes the
    plan, states stamped in simulated time and in order, the tether marker and the deployer's tension stream;
    the run's result is bit-identical to the same run unwatched."""
    import re
    import select
    import signal

    sil_argv = [sys.executable, "-m", "tsr_sil.sil", "--plan", str(reference_plan), "--quiet", "--json"]
    unwatched = subprocess.run(sil_argv, capture_output=True, text=True, timeout=600)
    assert unwatched.returncode == 0, unwatched.stderr[-2000:]

    bridge = subprocess.Popen([str(_bridge_exe()), "--ros-args", "-p", "port:=0"], stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT)
    sil = None
    try:
        buf, deadline, port = b"", time.monotonic() + WAIT_S, None
        while port is None and time.monotonic() < deadline and bridge.poll() is None:
            if select.select([bridge.stdout], [], [], 0.1)[0]:
                buf += bridge.stdout.read1(4096)
                m = re.search(rb"Foxglove live view on ws://127\.0\.0\.1:(\d+)", buf)
                port = int(m.group(1)) if m else None
        assert port is not None, buf.decode(errors="replace")
        wanted = {T.STATE: 1, T.TRAJECTORY: 2, T.TETHER_MARKER: 3, T.DEPLOYER_STATE: 4}
        with Client(f"ws://127.0.0.1:{port}") as client:
            client.until(lambda: set(T.TOPIC_TYPES) <= set(client.channels))
            for topic, sub_id in wanted.items():
                client.subscribe(topic, sub_id)
            sil = subprocess.Popen(sil_argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            finished = time.monotonic() + 600  # failure bound for a loaded machine
            while sil.poll() is None:
                assert time.monotonic() < finished, "tsr-sil did not finish"
                client.pump(0.05)
            client.until(lambda: all(client.message_data(i) for i in wanted.values()))
        out, err = sil.communicate(timeout=60)
        assert sil.returncode == 0, err[-2000:]
        watched, alone = json.loads(out), json.loads(unwatched.stdout)
        assert (watched["final_state"], watched["fuel"]) == (alone["final_state"], alone["fuel"])
        tf_ns = round(watched["sim_time_s"] * 1e9)
        plan = decode(client.channels[T.TRAJECTORY], client.message_data(2)[0][1])
        assert list(plan.joint_names) == list(views.STATE_JOINTS) and len(plan.points) > 100
        stamps = []
        for log_time, payload in client.message_data(1):
            msg = decode(client.channels[T.STATE], payload)
            assert list(msg.name) == list(views.STATE_JOINTS) and len(msg.position) == 3
            stamps.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
            assert log_time == stamps[-1]  # simulated time, not wall time
        assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
        assert 0 <= stamps[0] and stamps[-1] <= tf_ns
        marker = decode(client.channels[T.TETHER_MARKER], client.message_data(3)[-1][1])
        assert marker.header.frame_id == views.FRAME_ID and len(marker.points) >= 3
        deployer = decode(client.channels[T.DEPLOYER_STATE], client.message_data(4)[-1][1])
        assert list(deployer.name) == ["l0"] and len(deployer.effort) == 1
    finally:
        if sil is not None and sil.poll() is None:
            sil.kill()
            sil.communicate()
        bridge.send_signal(signal.SIGINT)
        rest = bridge.communicate(timeout=60)[0]
    assert bridge.returncode == 0, rest.decode(errors="replace")
    assert b"served " in rest


def test_advertised_schemas_are_the_reference_bags():
    """Same schema names and texts live as in the shipped bag (what Foxglove's bag reader parsed)."""
    from mcap.reader import make_reader

    with open(REPO / "bags" / "chapter_closed_loop.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    in_bag = {ch.topic: summary.schemas[ch.schema_id] for ch in summary.channels.values()}
    served = {t: ty for t, (ty, _) in T.TOPIC_TYPES.items() if t in in_bag}
    assert served
    with LiveSink(port=0, topics=served) as sink:
        with Client(sink.url) as client:
            client.until(lambda: set(served) <= set(client.channels))
    for topic, schema in in_bag.items():
        if topic in served:
            ch = client.channels[topic]
            assert (ch["schemaName"], ch["schemaEncoding"], ch["schema"]) == (schema.name, schema.encoding,
                                                                              schema.data.decode()), topic


def test_tsr_sil_foxglove_serves_its_own_run_live(reference_plan):
    """`tsr-sil --foxglove 0` hosts the live view in the runner: a protocol client that connects when the runner
    prints the address gets the latched plan and states stamped in simulated time; the run succeeds."""
    import re
    import select

    sil = subprocess.Popen([sys.executable, "-m", "tsr_sil.sil", "--plan", str(reference_plan), "--foxglove", "0",
                            "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        buf, deadline, port = b"", time.monotonic() + 120, None
        while port is None and time.monotonic() < deadline and sil.poll() is None:
            if select.select([sil.stderr], [], [], 0.1)[0]:
                buf += sil.stderr.read1(4096)
                m = re.search(rb"Foxglove live view on ws://127\.0\.0\.1:(\d+)", buf)
                port = int(m.group(1)) if m else None
        assert port is not None, buf.decode(errors="replace")
        with Client(f"ws://127.0.0.1:{port}") as client:
            client.until(lambda: {T.STATE, T.TRAJECTORY} <= set(client.channels))
            client.subscribe(T.TRAJECTORY, 1)
            client.subscribe(T.STATE, 2)
            client.until(lambda: client.message_data(1) and client.message_data(2))
        out, err = sil.communicate(timeout=600)
    finally:
        if sil.poll() is None:
            sil.kill()
            sil.communicate()
    assert sil.returncode == 0, err[-2000:]
    assert json.loads(out)["completed"] is True
    plan = decode(client.channels[T.TRAJECTORY], client.message_data(1)[0][1])
    assert list(plan.joint_names) == list(views.STATE_JOINTS)
    for log_time, payload in client.message_data(2):
        msg = decode(client.channels[T.STATE], payload)
        assert log_time == msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


@pytest.mark.parametrize("port", ["70000", "-1", "x"])
def test_tsr_sil_foxglove_bad_port_is_one_line_exit_2(port):
    res = subprocess.run([sys.executable, "-m", "tsr_sil.sil", "--foxglove", port], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert "--foxglove" in res.stderr and "Traceback" not in res.stderr
