"""Bags: rosbag2-compatible MCAP written by tsr_msgs_py.bag, checked with rosbags and mcap_ros2.

In-process rclpy graphs use a private context; subprocess tests run `python -m tsr_msgs_py.bag_cli`
(or recorder_node) with this checkout's PYTHONPATH, so they work installed and from src.
"""
import os
import tempfile

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_LOG_DIR", os.path.join(tempfile.gettempdir(), f"tsr_bag_test_log_{os.getpid()}"))

import shutil  # noqa: E402
import signal  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import rclpy  # noqa: E402
import yaml  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402

import tsr_msgs_py  # noqa: E402
from tsr_msgs_py import bag, views  # noqa: E402
from tsr_msgs_py import topics as T  # noqa: E402
from tsr_msgs_py.recorder_node import BagRecorder  # noqa: E402
from cdr_helpers import serialize  # noqa: E402
from conftest import spin_until  # noqa: E402

SRC_DIR = str(Path(tsr_msgs_py.__file__).resolve().parent.parent)
JS = "sensor_msgs/msg/JointState"


# --- helpers -----------------------------------------------------------------------------------
@pytest.fixture
def ctx(ros_context):
    return ros_context


def wait_for(pred, timeout=10.0):
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


def sub_env():
    env = dict(os.environ)  # keeps LD_LIBRARY_PATH and the wheels' bootstrap marker together
    env["PYTHONPATH"] = os.pathsep.join([SRC_DIR] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    return env


def start_cli(*args, module="tsr_msgs_py.bag_cli"):
    return subprocess.Popen([sys.executable, "-m", module, *args], env=sub_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def run_cli(*args, timeout=30):
    return subprocess.run([sys.executable, "-m", "tsr_msgs_py.bag_cli", *args], env=sub_env(), capture_output=True,
                          text=True, timeout=timeout)


def wait_for_line(proc, prefix, timeout=20.0):
    """Read proc's stdout (unbuffered, so a later communicate() gets the rest) until a line starts with `prefix`
    (True), or the timeout / the process's end (False)."""
    import select

    fd, buf = proc.stdout.fileno(), b""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if any(line.startswith(prefix.encode()) for line in buf.split(b"\n")[:-1]):
            return True
        ready, _, _ = select.select([fd], [], [], 0.1)
        if ready:
            chunk = os.read(fd, 4096)
            if not chunk:
                return False
            buf += chunk
    return False


def finish(proc, sig, timeout=15):
    proc.send_signal(sig)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        pytest.fail(f"process did not exit on {sig!r}: {err[-2000:]}")
    return proc.returncode, out, err


def sample_messages():
    """State / command / trajectory / clock / diagnostics messages built with views."""
    from rosgraph_msgs.msg import Clock

    states = [views.State(0.1 * k, [1.0 + k, 10.0, 0.01 * k, 0.0, -0.001 * k, 0.0]) for k in range(20)]
    commands = [views.Command(0.1 * k, [-0.01 * k, 0.1, -0.05, 0.001 * k]) for k in range(20)]
    t = np.linspace(0.0, 2.0, 11)
    x = np.column_stack([1 + t, np.ones_like(t), 0.1 * t, 0.1 * np.ones_like(t), 0 * t, 0 * t])
    u = np.column_stack([0 * t, 0.01 * t, -0.01 * t, 0 * t])
    traj = views.Trajectory(t, x, u, start_time=0.5)
    clocks = []
    for k in range(20):
        c = Clock()
        c.clock = views.seconds_to_stamp(0.1 * k)
        clocks.append(c)
    diag = views.make_diagnostic_array(1.0, [views.make_diagnostic_status("tsr/plant", views.DIAG_OK, "running",
                                                                          {"t": 1.0, "steps": 10})])
    return states, commands, traj, clocks, diag


# --- pure core ---------------------------------------------------------------------------------
def test_message_definition_has_each_dependency_once_depth_first():
    text = bag.message_definition("trajectory_msgs/msg/JointTrajectory")
    sep = "=" * 80
    blocks = text.split("\n" + sep + "\n")
    names = [b.splitlines()[0] for b in blocks[1:]]
    assert names == ["MSG: std_msgs/Header", "MSG: builtin_interfaces/Time", "MSG: trajectory_msgs/JointTrajectoryPoint",
                     "MSG: builtin_interfaces/Duration"]
    assert "JointTrajectoryPoint[] points" in blocks[0]
    assert bag.type_hash(JS).startswith("RIHS01_")
    with pytest.raises(bag.BagError, match="no .msg file"):
        bag.message_definition("sensor_msgs/msg/NoSuchType")


def test_definitions_and_type_hashes_agree_with_rosbags():
    """Our .msg walk and the installed RIHS01 hashes against rosbags' own generators (rosbags stays test-only:
    its definitions drop the .msg comments rosbag2 keeps, so the schema bytes come from the installed files)."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    for type_name in sorted({tn for tn, _ in T.TOPIC_TYPES.values()}):
        assert bag.type_hash(type_name) == store.hash_rihs01(type_name), type_name
        theirs, _ = store.generate_msgdef(type_name, ros_version=2)
        deps = [line for line in bag.message_definition(type_name).splitlines() if line.startswith("MSG: ")]
        assert len(deps) == len(set(deps)), type_name  # each dependency once (rosbag2 orders them sorted, per level)
        assert set(deps) == {line for line in theirs.splitlines() if line.startswith("MSG: ")}, type_name


def test_writer_layout_read_by_rosbags_and_mcap_ros2(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.reader import read_ros2_messages
    from rosbags.highlevel import AnyReader

    states, commands, traj, _, _ = sample_messages()
    path = tmp_path / "pure.mcap"
    with bag.BagWriter(path) as w:
        w.add_topic(T.STATE, JS, T.STATE_QOS)
        w.add_topic(T.TRAJECTORY, "trajectory_msgs/msg/JointTrajectory", T.TRAJECTORY_QOS)
        w.write(T.TRAJECTORY, None, serialize(traj.to_msg()), 5_000, 4_000)
        for k, s in enumerate(states):
            w.write(T.STATE, JS, serialize(s.to_msg()), 10_000 + k * 1000, 9_000 + k * 1000)
    with open(path, "rb") as fh:
        r = make_reader(fh)
        assert r.get_header().profile == "ros2"
        summary = r.get_summary()
        assert {s.name: s.encoding for s in summary.schemas.values()} == {
            JS: "ros2msg", "trajectory_msgs/msg/JointTrajectory": "ros2msg"}
        chans = {c.topic: c for c in summary.channels.values()}
        assert all(c.message_encoding == "cdr" for c in chans.values())
        qos = yaml.safe_load(chans[T.TRAJECTORY].metadata["offered_qos_profiles"])
        assert qos[0]["durability"] == "transient_local" and qos[0]["reliability"] == "reliable"
        assert chans[T.STATE].metadata["topic_type_hash"].startswith("RIHS01_")
        assert all(ci.compression == "zstd" for ci in summary.chunk_indexes)
        meta = {m.name: m.metadata for m in r.iter_metadata()}
    info = yaml.safe_load(meta["rosbag2"]["serialized_metadata"])
    assert info["version"] == 9 and info["storage_identifier"] == "mcap" and info["message_count"] == 21
    assert {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]} == {
        T.STATE: 20, T.TRAJECTORY: 1}
    assert info["starting_time"]["nanoseconds_since_epoch"] == 5_000
    assert info["duration"]["nanoseconds"] == 10_000 + 19_000 - 5_000

    with AnyReader([path]) as reader:
        assert {c.topic: (c.msgtype, c.msgcount) for c in reader.connections} == {
            T.STATE: (JS, 20), T.TRAJECTORY: ("trajectory_msgs/msg/JointTrajectory", 1)}
        got = [(c.topic, t, reader.deserialize(raw, c.msgtype)) for c, t, raw in reader.messages()]
    st = [(t, m) for topic, t, m in got if topic == T.STATE]
    assert [t for t, _ in st] == [10_000 + k * 1000 for k in range(20)]
    for (_, m), s in zip(st, states):
        assert np.allclose(m.position, s.x[[0, 2, 4]]) and list(m.name) == list(views.STATE_JOINTS)
    tr = [m for topic, _, m in got if topic == T.TRAJECTORY][0]
    assert len(tr.points) == 11 and np.isclose(tr.points[-1].positions[0], 3.0)

    mr = list(read_ros2_messages(str(path)))
    assert len(mr) == 21
    assert [m.publish_time_ns for m in mr if m.channel.topic == T.STATE] == [9_000 + k * 1000 for k in range(20)]
    back = views.Trajectory.from_msg([m.ros_msg for m in mr if m.channel.topic == T.TRAJECTORY][0])
    assert np.allclose(back.x, traj.x) and back.start_time == pytest.approx(0.5)


def test_info_and_recover_of_unfinished_truncated_file(tmp_path):
    path = tmp_path / "killed.mcap"
    w = bag.BagWriter(path, chunk_size=1500)
    datas = [serialize(views.State(0.01 * k, np.full(6, float(k))).to_msg()) for k in range(200)]
    for k, d in enumerate(datas):
        w.write(T.STATE, JS, d, 1_000_000 + k)
    # what a killed writer leaves (completed chunks only), plus half a record of garbage
    cut = tmp_path / "cut.mcap"
    shutil.copy(path, cut)
    with open(cut, "ab") as fh:
        fh.write(b"\x06\x40\x00\x00\x00\x00\x00\x00\x00\x01\x02")
    w.close()
    d = bag.info(cut)
    assert not d["has_summary"] and d["truncated"]
    n = d["message_count"]
    assert 100 < n < 200 and d["topics"][0]["count"] == n
    r = bag.recover(cut, tmp_path / "fixed.mcap")
    assert r["message_count"] == n and r["source_truncated"]
    fixed = bag.info(tmp_path / "fixed.mcap")
    assert fixed["has_summary"] and fixed["has_rosbag2_metadata"] and fixed["message_count"] == n
    decoded = [views.State.from_msg(m) for _, m in bag.read_decoded(tmp_path / "fixed.mcap")]
    assert [s.x[0] for s in decoded] == [float(k) for k in range(n)]
    assert bag.info(path)["message_count"] == 200  # the finished original


def test_reader_rejects_missing_and_non_mcap_files(tmp_path):
    with pytest.raises(bag.BagError, match="no such file"):
        bag.info(tmp_path / "nope.mcap")
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    with pytest.raises(bag.BagError, match="not an MCAP file"):
        bag.info(junk)
    with bag.BagWriter(tmp_path / "a.mcap") as w:
        w.write("/x", JS, serialize(views.State(0, np.zeros(6)).to_msg()), 1)
        with pytest.raises(bag.BagError, match="recorded as sensor_msgs"):
            w.write("/x", "std_msgs/msg/String", b"\x00\x01\x00\x00", 2)


# --- in-process recording ----------------------------------------------------------------------
def test_recorder_in_process_graph_matches_published(ctx, tmp_path):
    from mcap_ros2.reader import read_ros2_messages
    from rosbags.highlevel import AnyReader
    from diagnostic_msgs.msg import DiagnosticArray
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory

    states, commands, traj, clocks, diag = sample_messages()
    path = tmp_path / "graph.mcap"
    rec = BagRecorder("rec_test", path, [T.STATE, T.COMMAND, T.TRAJECTORY, T.CLOCK, T.DIAGNOSTICS], context=ctx)
    pub_node = rclpy.create_node("pub_test", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(rec)
    ex.add_node(pub_node)
    try:
        p_traj = pub_node.create_publisher(JointTrajectory, T.TRAJECTORY, T.TRAJECTORY_QOS)
        p_traj.publish(traj.to_msg())  # latched: before the recorder matched, must still arrive
        p_state = pub_node.create_publisher(JointState, T.STATE, T.STATE_QOS)
        p_cmd = pub_node.create_publisher(JointState, T.COMMAND, T.COMMAND_QOS)
        p_clock = pub_node.create_publisher(Clock, T.CLOCK, T.CLOCK_QOS)
        p_diag = pub_node.create_publisher(DiagnosticArray, T.DIAGNOSTICS, T.DIAGNOSTICS_QOS)
        pubs = [p_state, p_cmd, p_clock, p_diag]
        assert spin_until(ex, lambda: all(p.get_subscription_count() > 0 for p in pubs) and rec.ready())
        for s, c, k in zip(states, commands, clocks):  # lockstep-like burst, no spinning in between
            p_clock.publish(k)
            p_state.publish(s.to_msg())
            p_cmd.publish(c.to_msg())
        p_diag.publish(diag)
        want = {T.STATE: 20, T.COMMAND: 20, T.CLOCK: 20, T.DIAGNOSTICS: 1, T.TRAJECTORY: 1}
        assert spin_until(ex, lambda: rec.counts() == want), rec.counts()
    finally:
        rec.close()
        ex.shutdown()
        rec.destroy_node()
        pub_node.destroy_node()

    with AnyReader([path]) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == want
        assert {c.topic: c.msgtype for c in reader.connections}[T.TRAJECTORY] == "trajectory_msgs/msg/JointTrajectory"
        rows = [(c.topic, t, reader.deserialize(raw, c.msgtype)) for c, t, raw in reader.messages()]
    got_states = [m for topic, _, m in rows if topic == T.STATE]
    for m, s in zip(got_states, states):
        assert np.allclose(list(m.position) + list(m.velocity), list(s.x[[0, 2, 4]]) + list(s.x[[1, 3, 5]]))
        assert m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == int(round(s.t * 1e9))
    got_cmds = [m for topic, _, m in rows if topic == T.COMMAND]
    assert [list(m.effort) for m in got_cmds] == [list(c.u) for c in commands]
    got_clock = [m.clock.sec * 10**9 + m.clock.nanosec for topic, _, m in rows if topic == T.CLOCK]
    assert got_clock == [int(round(0.1 * k * 1e9)) for k in range(20)]
    d = [m for topic, _, m in rows if topic == T.DIAGNOSTICS][0]
    assert d.status[0].name == "tsr/plant" and {kv.key: kv.value for kv in d.status[0].values}["steps"] == "10"

    mr = list(read_ros2_messages(str(path)))
    assert len(mr) == sum(want.values())
    now = time.time_ns()
    for m in mr:  # logTime = receive time >= publishTime = send time, both wall clock here
        assert 0 < m.publish_time_ns <= m.log_time_ns <= now
    back = views.Trajectory.from_msg([m.ros_msg for m in mr if m.channel.topic == T.TRAJECTORY][0])
    assert np.allclose(back.x, traj.x) and np.allclose(back.u, traj.u)
    cmds = [views.Command.from_msg(m.ros_msg) for m in mr if m.channel.topic == T.COMMAND]
    assert [c.t for c in cmds] == pytest.approx([c.t for c in commands])


# --- subprocess crash safety -------------------------------------------------------------------
def _publish_states(ctx, n, wait_proc=None):
    from sensor_msgs.msg import JointState

    node = rclpy.create_node("crash_pub", context=ctx)
    try:
        # Deep history: a subscription the writer has matched may not have matched the writer yet
        # (cross-process discovery is asymmetric); reliable delivery then repairs from the history.
        qos = rclpy.qos.QoSProfile(depth=1000, reliability=T.STATE_QOS.reliability, durability=T.STATE_QOS.durability)
        pub = node.create_publisher(JointState, T.STATE, qos)
        assert wait_for(lambda: pub.get_subscription_count() > 0 or (wait_proc and wait_proc.poll() is not None),
                        timeout=20), "recorder never subscribed"
        assert wait_proc is None or wait_proc.poll() is None, wait_proc.communicate()[1][-2000:]
        for k in range(n):
            pub.publish(views.State(0.01 * k, np.full(6, float(k))).to_msg())
        from rclpy.duration import Duration

        assert pub.wait_for_all_acked(Duration(seconds=10))
    finally:
        node.destroy_node()


@pytest.mark.parametrize("module,sig", [("tsr_msgs_py.bag_cli", signal.SIGINT),
                                        ("tsr_msgs_py.recorder_node", signal.SIGTERM)])
def test_signal_finalizes_the_file(ctx, tmp_path, module, sig):
    out = tmp_path / "sig.mcap"
    args = (["record"] if module.endswith("bag_cli") else []) + ["--out", str(out), "--topics", T.STATE]
    proc = start_cli(*args, module=module)
    try:
        _publish_states(ctx, 150, proc)
        # the publisher has its acks; give the recorder's callbacks a bounded moment to write
        assert wait_for(lambda: out.exists() and out.stat().st_size > 0, timeout=10)
    finally:
        rc, stdout, stderr = finish(proc, sig)
    assert rc == 0, stderr[-2000:]
    assert "150 messages written" in stdout, stdout + stderr[-2000:]
    d = bag.info(out)
    assert d["has_summary"] and d["has_rosbag2_metadata"] and not d["truncated"]
    assert d["topics"] == [{**d["topics"][0], "topic": T.STATE, "count": 150}]
    xs = [views.State.from_msg(m).x[0] for _, m in bag.read_decoded(out)]
    assert xs == [float(k) for k in range(150)]


def test_sigkill_leaves_completed_chunks_recoverable(ctx, tmp_path):
    from rosbags.highlevel import AnyReader

    out = tmp_path / "kill.mcap"
    proc = start_cli("record", "--out", str(out), "--topics", T.STATE, "--chunk-size", "1024")
    try:
        _publish_states(ctx, 300, proc)
        assert wait_for(lambda: bag.info(out)["message_count"] >= 250, timeout=10)
    finally:
        proc.kill()
        proc.communicate(timeout=10)
    d = bag.info(out)
    assert not d["has_summary"]
    n = d["message_count"]
    assert 250 <= n <= 300
    r = run_cli("recover", str(out), "--out", str(tmp_path / "fixed.mcap"))
    assert r.returncode == 0, r.stderr
    assert f"recovered {n} messages" in r.stdout
    with AnyReader([tmp_path / "fixed.mcap"]) as reader:
        xs = [reader.deserialize(raw, c.msgtype).position[0] for c, _, raw in reader.messages()]
    assert xs == [float(k) for k in range(n)]  # the first n published, in order
    i = run_cli("info", str(tmp_path / "fixed.mcap"), "--json")
    assert i.returncode == 0 and '"has_summary": true' in i.stdout


# --- replay --------------------------------------------------------------------------------------
def _bag_to_play(path):
    """State / command interleaved 10 ms apart, plus a latched trajectory at the start."""
    states, commands, traj, _, _ = sample_messages()
    with bag.BagWriter(path) as w:
        w.add_topic(T.TRAJECTORY, "trajectory_msgs/msg/JointTrajectory", T.TRAJECTORY_QOS)
        w.add_topic(T.STATE, JS, T.STATE_QOS)
        w.add_topic(T.COMMAND, JS, T.COMMAND_QOS)
        w.write(T.TRAJECTORY, None, serialize(traj.to_msg()), 1_000_000_000)
        t = 1_000_000_000
        for s, c in zip(states, commands):
            t += 10_000_000
            w.write(T.STATE, None, serialize(s.to_msg()), t)
            w.write(T.COMMAND, None, serialize(c.to_msg()), t + 1000)
    return [(m.topic, m.data) for m in bag.read_messages(path)]


@pytest.mark.parametrize("rate", ["0", "2"])
def test_play_republishes_counts_order_and_bytes(ctx, tmp_path, rate):
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory

    path = tmp_path / "play.mcap"
    recorded = _bag_to_play(path)
    node = rclpy.create_node("play_sink", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    got, clock = [], []
    deep = rclpy.qos.QoSProfile(depth=1000, reliability=rclpy.qos.ReliabilityPolicy.RELIABLE)
    for topic in (T.STATE, T.COMMAND):
        node.create_subscription(JointState, topic, lambda d, _t=topic: got.append((_t, d)), deep, raw=True)
    node.create_subscription(JointTrajectory, T.TRAJECTORY, lambda d: got.append((T.TRAJECTORY, d)),
                             T.TRAJECTORY_QOS, raw=True)
    node.create_subscription(Clock, T.CLOCK, lambda m: clock.append(m.clock.sec * 10**9 + m.clock.nanosec), 100)
    proc = start_cli("play", str(path), "--rate", rate, "--clock", "--wait-for-subscribers")
    try:
        spin_until(ex, lambda: len(got) >= len(recorded) or proc.poll() is not None, 30)
        spin_until(ex, lambda: len(got) >= len(recorded), 3)
        rc = proc.wait(timeout=20)
        out, err = proc.communicate()
    finally:
        if proc.poll() is None:
            proc.kill()
        ex.shutdown()
        node.destroy_node()
    assert rc == 0, err[-2000:]
    assert "played 41 messages" in out
    assert len(got) == len(recorded)
    for topic in (T.STATE, T.COMMAND, T.TRAJECTORY):  # per-topic order and raw bytes unchanged
        assert [d for t, d in got if t == topic] == [d for t, d in recorded if t == topic]
    assert clock and all(1_000_000_000 <= c <= 1_200_010_000 for c in clock)
    assert clock == sorted(clock)


def test_cli_errors_are_clear(tmp_path):
    r = run_cli("info", str(tmp_path / "missing.mcap"))
    assert r.returncode == 2 and "no such file" in r.stderr
    (tmp_path / "bad.mcap").write_text("hello")
    r = run_cli("recover", str(tmp_path / "bad.mcap"))
    assert r.returncode == 2 and "not an MCAP file" in r.stderr
    _bag_to_play(tmp_path / "p.mcap")
    r = run_cli("play", str(tmp_path / "p.mcap"), "--topics", "/nope")
    assert r.returncode == 2 and "not in" in r.stderr and "/nope" in r.stderr


def test_all_mode_discovers_other_topics_with_their_offered_qos(ctx, tmp_path):
    from std_msgs.msg import String

    path = tmp_path / "all.mcap"
    rec = BagRecorder("rec_all", path, "all", discovery_period=0.05, context=ctx)
    node = rclpy.create_node("other_pub", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(rec)
    ex.add_node(node)
    try:
        qos = rclpy.qos.QoSProfile(depth=7, durability=rclpy.qos.DurabilityPolicy.TRANSIENT_LOCAL)
        pub = node.create_publisher(String, "/not_tsr/chatter", qos)
        assert spin_until(ex, lambda: pub.get_subscription_count() > 0)
        for k in range(5):
            pub.publish(String(data=f"hello {k}"))
        assert spin_until(ex, lambda: rec.counts().get("/not_tsr/chatter") == 5), rec.counts()
        assert "/rosout" not in rec.recorded_topics
    finally:
        rec.close()
        ex.shutdown()
        rec.destroy_node()
        node.destroy_node()
    d = bag.info(path)
    t = [x for x in d["topics"] if x["topic"] == "/not_tsr/chatter"][0]
    assert t["type"] == "std_msgs/msg/String" and t["count"] == 5
    offered = yaml.safe_load(t["offered_qos_profiles"])
    # history / depth are not part of DDS discovery (the graph reports depth 0, as in rosbag2 bags)
    assert offered[0]["durability"] == "transient_local" and offered[0]["reliability"] == "reliable"
    assert [m.data for _, m in bag.read_decoded(path, ["/not_tsr/chatter"])] == [f"hello {k}" for k in range(5)]


# --- loss is never silent ------------------------------------------------------------------------
STALL_PERIOD_S = 0.01


def _state(k):
    return views.State(STALL_PERIOD_S * k, np.full(6, float(k))).to_msg()


def test_stalled_in_process_recorder_reports_what_it_lost(ctx, tmp_path):
    """The recorder's executor is not spun while 12,000 states go out (more than a Fast DDS reader queues, 5000):
    whatever did not arrive must be counted, so received + lost == published, and the recording goes on."""
    from sensor_msgs.msg import JointState

    path = tmp_path / "stall.mcap"
    rec = BagRecorder("rec_stall", path, [T.STATE], context=ctx)
    node = rclpy.create_node("stall_pub", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(rec)
    ex.add_node(node)
    stats = rec.stats.topic(T.STATE)
    try:
        pub = node.create_publisher(JointState, T.STATE, T.STATE_QOS)
        assert spin_until(ex, lambda: pub.get_subscription_count() > 0 and rec.ready())
        pub.publish(_state(0))  # the stream is established: loss before a publisher's first message is unknowable
        assert spin_until(ex, lambda: rec.counts().get(T.STATE) == 1)
        n = 12_000
        for k in range(1, n):  # recorder stalled: nothing spins
            pub.publish(_state(k))
        # then the stream goes on: publish one more state at a time until the recorder has the newest one
        # (a gap is only visible once a later message arrives)
        sent = n

        def caught_up():
            return len(stats.stamps) > 0 and stats.stamps[-1] == int(round(STALL_PERIOD_S * (sent - 1) * 1e9))

        for _ in range(200):
            pub.publish(_state(sent))
            sent += 1
            if spin_until(ex, caught_up, 1.0):
                break
        assert caught_up(), f"recorder never received the newest state ({rec.counts()})"
        s = rec.loss_summary()[T.STATE]
        assert s["received"] == rec.counts()[T.STATE]
        assert s["received"] + s["lost"] == sent, s
        assert s["sequence_lost"] == s["stamp_lost"] == s["lost"]
    finally:
        rec.close()
        ex.shutdown()
        rec.destroy_node()
        node.destroy_node()
    d = bag.info(path)
    assert d["recorder"]["lost_total"] == s["lost"] and d["recorder"]["received_total"] == s["received"]
    assert d["recorder"]["topics"][T.STATE]["written"] == d["topics"][0]["count"] == s["received"]
    if s["lost"]:
        assert rec.problems and f"{s['lost']} lost" in rec.problems[0]
        assert f"{s['lost']} lost (estimated)" in bag.format_info(d)
    else:
        assert rec.problems == []


def test_stopped_standalone_recorder_loses_nothing_silently(ctx, tmp_path):
    """`tsr-bag record` is stopped (SIGSTOP) while 6,000 states are published with the project's state QoS (more
    than its history, 5000), then continued: every state is in the bag or counted as lost in its metadata and the
    exit report."""
    from rclpy.duration import Duration
    from sensor_msgs.msg import JointState

    out = tmp_path / "stopped.mcap"
    proc = start_cli("record", "--out", str(out), "--topics", T.STATE)
    node = rclpy.create_node("stop_pub", context=ctx)
    n = 6000
    try:
        pub = node.create_publisher(JointState, T.STATE, T.STATE_QOS)
        assert wait_for(lambda: pub.get_subscription_count() > 0 or proc.poll() is not None, timeout=20)
        assert wait_for_line(proc, "matched " + T.STATE, timeout=20)  # the recorder's side of the match, too
        pub.publish(_state(0))  # the stream is established: loss before a publisher's first message is unknowable
        assert pub.wait_for_all_acked(Duration(seconds=30))
        proc.send_signal(signal.SIGSTOP)
        try:
            for k in range(1, n):
                pub.publish(_state(k))
        finally:
            proc.send_signal(signal.SIGCONT)
        pub.publish(_state(n))  # the stream goes on after the stall
        assert pub.wait_for_all_acked(Duration(seconds=30))
    finally:
        node.destroy_node()
        rc, stdout, stderr = finish(proc, signal.SIGINT)
    assert rc == 0, stderr[-2000:]
    d = bag.info(out)
    got = d["topics"][0]["count"]
    lost = d["recorder"]["lost_total"]
    assert got + lost == n + 1, (got, lost)
    assert f"lost (estimated from sequence numbers and stamps): {lost}" in stdout
    assert d["recorder"]["topics"][T.STATE]["unseen_before_first"] == 0
    assert (lost > 0) == ("WARNING" in stderr and f"{lost} lost" in stderr), stderr[-2000:]
    xs = [views.State.from_msg(m).x[0] for _, m in bag.read_decoded(out)]
    assert xs == sorted(xs) and len(set(xs)) == got
