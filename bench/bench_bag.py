"""Bag benchmarks (JSON lines): BagWriter raw-write throughput, end-to-end recording through
BagRecorder (publisher and recorder on one executor, and a `tsr-bag record` subprocess), in msgs/s, and
loss when a `tsr-bag record` process is stopped (SIGSTOP) while states are published, per publisher depth.

    python bench/bench_bag.py            # all
    python bench/bench_bag.py stopped    # only the stopped-recorder loss (depth 10 as before, 5000 as now)
"""
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_DOMAIN_ID", str(55 + os.getpid() % 45))
os.environ.setdefault("ROS_LOG_DIR", os.path.join(tempfile.gettempdir(), "tsr_bench_bag_log"))

import numpy as np  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402

from tsr_msgs_py import bag, views  # noqa: E402
from tsr_msgs_py import topics as T  # noqa: E402

JS = "sensor_msgs/msg/JointState"


def state_bytes(k):
    return serialize_message(views.State(0.1 * k, np.linspace(0, 1, 6) + k).to_msg())


def trajectory_bytes(n=100):
    t = np.linspace(0, 280, n)
    x = np.column_stack([t, np.ones(n), 0.01 * t, 0.01 * np.ones(n), 0 * t, 0 * t])
    return serialize_message(views.Trajectory(t, x, np.zeros((n, 4)), np.zeros((n, 6))).to_msg())


def writer_throughput(data, n, compression, tmp):
    path = Path(tmp) / f"w_{compression}.mcap"
    t0 = time.perf_counter()
    with bag.BagWriter(path, compression=compression) as w:
        w.add_topic(T.STATE, JS, T.STATE_QOS)
        for k in range(n):
            w.write(T.STATE, JS, data, 1_000_000 + k, 1_000_000 + k)
    wall = time.perf_counter() - t0
    return {"bench": "bag_writer", "compression": compression, "msg_bytes": len(data), "messages": n,
            "msgs_per_s": round(n / wall), "MB_per_s": round(n * len(data) / wall / 1e6, 1),
            "file_bytes": path.stat().st_size}


def recorder_in_process(n, tmp, burst=200):
    """Publisher and BagRecorder on one SingleThreadedExecutor (as tsr-sil runs it)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import JointState

    from tsr_msgs_py.recorder_node import BagRecorder

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        rec = BagRecorder("bench_rec", Path(tmp) / "rec.mcap", [T.STATE], context=ctx)
        node = rclpy.create_node("bench_pub", context=ctx)
        pub = node.create_publisher(JointState, T.STATE, QoSProfile(depth=burst))
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(rec)
        ex.add_node(node)
        deadline = time.monotonic() + 10
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.01)
        msg = views.State(0.0, np.arange(6.0)).to_msg()
        t0 = time.perf_counter()
        sent = 0
        while sent < n:
            for _ in range(min(burst, n - sent)):
                pub.publish(msg)
                sent += 1
            while rec.counts().get(T.STATE, 0) < sent and time.perf_counter() - t0 < 60:
                ex.spin_once(timeout_sec=0.01)
        wall = time.perf_counter() - t0
        got = rec.counts().get(T.STATE, 0)
        rec.close()
        ex.shutdown()
        rec.destroy_node()
        node.destroy_node()
        return {"bench": "recorder_in_process", "messages": n, "recorded": got, "lost": n - got,
                "msgs_per_s": round(got / wall)}
    finally:
        rclpy.try_shutdown(context=ctx)


def recorder_subprocess(n, tmp):
    """`tsr-bag record` in its own process; this process publishes as fast as reliability allows."""
    import signal

    import rclpy
    from rclpy.duration import Duration
    from rclpy.qos import HistoryPolicy, QoSProfile
    from sensor_msgs.msg import JointState

    out = Path(tmp) / "sub.mcap"
    env = dict(os.environ)
    src = str(Path(bag.__file__).resolve().parent.parent)
    env["PYTHONPATH"] = os.pathsep.join([src] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    proc = subprocess.Popen([sys.executable, "-m", "tsr_msgs_py.bag_cli", "record", "--out", str(out), "--topics",
                             T.STATE], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        node = rclpy.create_node("bench_pub2", context=ctx)
        pub = node.create_publisher(JointState, T.STATE, QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1))
        deadline = time.monotonic() + 20
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.01)
        msg = views.State(0.0, np.arange(6.0)).to_msg()
        for k in range(n):  # keep-all reliable: publish blocks (then fails) while the recorder lags; retry
            while True:
                try:
                    pub.publish(msg)
                    break
                except Exception:
                    time.sleep(0.001)
        pub.wait_for_all_acked(Duration(seconds=20))
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=30)
    d = bag.info(out)
    got = d["message_count"]
    # receive-time span of the bag: the rate at which the recorder took and wrote messages
    reported = d["recorder"]["lost_total"] if d.get("recorder") else None
    return {"bench": "recorder_subprocess", "messages": n, "recorded": got, "lost": n - got, "reported_lost": reported,
            "msgs_per_s": round((got - 1) / max(d["duration_s"], 1e-9))}


def recorder_stopped(n, depth, tmp):
    """A `tsr-bag record` process is stopped (SIGSTOP) while n states go out from a reliable keep-last `depth`
    publisher, then continued; one more state follows. Returns what the bag holds and what the recorder reported."""
    import select
    import signal

    import rclpy
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import JointState

    out = Path(tmp) / f"stopped_{depth}_{n}.mcap"
    env = dict(os.environ)
    src = str(Path(bag.__file__).resolve().parent.parent)
    env["PYTHONPATH"] = os.pathsep.join([src] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    proc = subprocess.Popen([sys.executable, "-m", "tsr_msgs_py.bag_cli", "record", "--out", str(out), "--topics",
                             T.STATE], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        node = rclpy.create_node("bench_stop_pub", context=ctx)
        pub = node.create_publisher(JointState, T.STATE, QoSProfile(depth=depth, reliability=T.STATE_QOS.reliability,
                                                                    durability=T.STATE_QOS.durability))
        buf, deadline = b"", time.monotonic() + 30
        while b"matched " + T.STATE.encode() not in buf and time.monotonic() < deadline:
            if select.select([proc.stdout], [], [], 0.1)[0]:
                buf += os.read(proc.stdout.fileno(), 4096)
        pub.publish(views.State(0.0, np.zeros(6)).to_msg())  # the stream is established before the stop
        pub.wait_for_all_acked(Duration(seconds=30))
        proc.send_signal(signal.SIGSTOP)
        t0 = time.perf_counter()
        for k in range(1, n):
            pub.publish(views.State(0.01 * k, np.zeros(6)).to_msg())
        wall = time.perf_counter() - t0
        proc.send_signal(signal.SIGCONT)
        pub.publish(views.State(0.01 * n, np.zeros(6)).to_msg())
        pub.wait_for_all_acked(Duration(seconds=30))
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
        proc.send_signal(signal.SIGCONT)
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=60)
    d = bag.info(out)
    got = d["message_count"]
    reported = d["recorder"]["lost_total"] if d.get("recorder") else None
    return {"bench": "recorder_stopped", "publisher_depth": depth, "published": n + 1, "recorded": got,
            "lost": n + 1 - got, "reported_lost": reported,
            "silent_loss": n + 1 - got - (reported or 0), "publish_wall_s": round(wall, 3)}


def main():
    if sys.argv[1:] == ["stopped"]:
        with tempfile.TemporaryDirectory() as tmp:
            for n in (1500, 4000, 8000):
                for depth in (10, T.LOCKSTEP_DEPTH):
                    print(json.dumps(recorder_stopped(n, depth, tmp)), flush=True)
        return
    with tempfile.TemporaryDirectory() as tmp:
        s = state_bytes(1)
        for comp in ("zstd", "none"):
            print(json.dumps(writer_throughput(s, 50_000, comp, tmp)), flush=True)
        print(json.dumps(writer_throughput(trajectory_bytes(), 2_000, "zstd", tmp)), flush=True)
        print(json.dumps(recorder_in_process(20_000, tmp)), flush=True)
        print(json.dumps(recorder_subprocess(20_000, tmp)), flush=True)
        for depth in (10, T.LOCKSTEP_DEPTH):
            print(json.dumps(recorder_stopped(4000, depth, tmp)), flush=True)


if __name__ == "__main__":
    main()
