"""Foxglove live view benchmarks (JSON lines), each with a websockets client subscribed to every channel:
- sink: LiveSink.log of one state CDR message as fast as possible (msgs/s logged, and received by the client);
- bridge: publisher and FoxgloveBridge on one SingleThreadedExecutor (msgs/s through the bridge);
- sil: tsr-sil (in-process, saved plan) with no bridge, with an idle participant on the domain (a recorder of
  a topic nobody publishes), with a foxglove_bridge process serving it, and in-process (`tsr-sil --foxglove
  PORT`) once the runner has that option; runs interleaved (off, idle, process, off, ...),
  median / min / max of the real-time factor and the slow-down ratio of the medians. The machine is shared:
  compare ratios within one run.

    python bench/bench_foxglove.py [sink|bridge|sil] [REPS]
"""
import json
import os
import signal
import socket
import statistics
import struct
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_DOMAIN_ID", str(55 + os.getpid() % 45))
os.environ.setdefault("ROS_LOG_DIR", os.path.join(tempfile.gettempdir(), "tsr_bench_foxglove_log"))

import numpy as np  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402

from tsr_msgs_py import topics as T  # noqa: E402
from tsr_msgs_py import views  # noqa: E402
from tsr_msgs_py.foxglove_live import SUBPROTOCOL, LiveSink  # noqa: E402

JS = "sensor_msgs/msg/JointState"


class CountingClient(threading.Thread):
    """A websockets client (thread) that connects (retrying until the server is up), subscribes to every
    advertised channel and counts message-data frames per topic."""

    def __init__(self, port, connect_within_s=60.0):
        super().__init__(daemon=True)
        self.port, self.connect_within_s = port, connect_within_s
        self.counts = {}
        self.connected = threading.Event()
        self.stop = threading.Event()
        self.error = None

    def run(self):
        from websockets.sync.client import connect

        deadline = time.monotonic() + self.connect_within_s
        while not self.stop.is_set():
            try:
                with connect(f"ws://127.0.0.1:{self.port}", subprotocols=[SUBPROTOCOL], open_timeout=5) as ws:
                    self.connected.set()
                    self._serve(ws)
                return
            except OSError as exc:  # not up yet
                if time.monotonic() > deadline:
                    self.error = repr(exc)
                    return
                time.sleep(0.05)
            except Exception as exc:  # the server went away at the end of a run
                self.error = self.error or repr(exc)
                return

    def _serve(self, ws):
        sub_ids = {}
        while not self.stop.is_set():
            try:
                frame = ws.recv(timeout=0.1)
            except TimeoutError:
                continue
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg["op"] == "advertise":
                    new = [{"id": len(sub_ids) + i, "channelId": c["id"]} for i, c in enumerate(msg["channels"])]
                    for s, c in zip(new, msg["channels"]):
                        sub_ids[s["id"]] = c["topic"]
                    ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
            elif frame[0] == 0x01:
                topic = sub_ids.get(struct.unpack_from("<I", frame, 1)[0])
                self.counts[topic] = self.counts.get(topic, 0) + 1

    def total(self):
        return sum(self.counts.values())

    def finish(self):
        self.stop.set()
        self.join(timeout=10)


def wait_quiet(client, quiet_s=0.5, max_s=60.0):
    """Until the client received nothing new for quiet_s (at most max_s)."""
    last, t_last, deadline = client.total(), time.monotonic(), time.monotonic() + max_s
    while time.monotonic() < deadline:
        time.sleep(0.05)
        n = client.total()
        if n != last:
            last, t_last = n, time.monotonic()
        elif time.monotonic() - t_last >= quiet_s:
            return


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def sink_throughput(n=20_000):
    data = serialize_message(views.State(1.0, np.linspace(0, 1, 6)).to_msg())
    with LiveSink(port=0) as sink:
        sink.add_topic(T.STATE, JS)
        client = CountingClient(sink.port)
        client.start()
        client.connected.wait(30)
        while not client.counts:  # subscribed: the first message is through
            sink.log(T.STATE, JS, data, 0)
            time.sleep(0.01)
        before = client.total()
        t0 = time.perf_counter()
        for k in range(n):
            sink.log(T.STATE, JS, data, k)
        wall = time.perf_counter() - t0
        wait_quiet(client)
        client.finish()
        got = client.total() - before
    return {"bench": "foxglove_sink", "messages": n, "msg_bytes": len(data), "logged_msgs_per_s": round(n / wall),
            "received_by_client": got, "dropped_for_client": n - got}


def raw_counter_in_process(n=20_000, burst=50):
    """Baseline of bridge_in_process: the same publisher and a raw subscription that only counts (the cost of
    taking a message in rclpy, which any in-process subscriber pays)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState

    from tsr_msgs_py.foxglove_bridge import LIVE_DEPTH

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        node = rclpy.create_node("bench_pub_counter", context=ctx)
        got = [0]
        node.create_subscription(JointState, T.STATE, lambda data: got.__setitem__(0, got[0] + 1), LIVE_DEPTH,
                                 raw=True)
        pub = node.create_publisher(JointState, T.STATE, T.STATE_QOS)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        msg = views.State(0.0, np.arange(6.0)).to_msg()
        deadline = time.monotonic() + 30
        while not got[0] and time.monotonic() < deadline:
            pub.publish(msg)
            ex.spin_once(timeout_sec=0.01)
        base = got[0]
        t0 = time.perf_counter()
        sent = 0
        while sent < n:
            for _ in range(min(burst, n - sent)):
                pub.publish(msg)
                sent += 1
            t_burst = time.perf_counter()
            while got[0] - base < sent and time.perf_counter() - t_burst < 5:
                ex.spin_once(timeout_sec=0.01)
        wall = time.perf_counter() - t0
        ex.shutdown()
        node.destroy_node()
        return {"bench": "raw_counter_in_process", "messages": n, "taken": got[0] - base,
                "msgs_per_s": round((got[0] - base) / wall)}
    finally:
        rclpy.try_shutdown(context=ctx)


def bridge_in_process(n=20_000, burst=50):
    """Publisher and FoxgloveBridge on one SingleThreadedExecutor (as tsr-sil would host it); bursts smaller
    than the bridge's queue (foxglove_bridge.LIVE_DEPTH), each taken before the next."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState

    from tsr_msgs_py.foxglove_bridge import start_bridge

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        bridge = start_bridge(0, topics=[T.STATE], context=ctx)
        node = rclpy.create_node("bench_pub", context=ctx)
        pub = node.create_publisher(JointState, T.STATE, T.STATE_QOS)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(bridge)
        ex.add_node(node)
        client = CountingClient(bridge.port)
        client.start()
        client.connected.wait(30)
        msg = views.State(0.0, np.arange(6.0)).to_msg()
        deadline = time.monotonic() + 30
        while not client.counts and time.monotonic() < deadline:
            pub.publish(msg)
            ex.spin_once(timeout_sec=0.01)
        wait_quiet(client)  # the warm-up messages are all in before counting starts
        base_served, base_got = bridge.counts()[T.STATE], client.total()
        t0 = time.perf_counter()
        sent = 0
        while sent < n:
            for _ in range(min(burst, n - sent)):
                pub.publish(msg)
                sent += 1
            t_burst = time.perf_counter()
            while bridge.counts()[T.STATE] - base_served < sent and time.perf_counter() - t_burst < 5:
                ex.spin_once(timeout_sec=0.01)
        wall = time.perf_counter() - t0
        served = bridge.counts()[T.STATE] - base_served
        wait_quiet(client)
        client.finish()
        got = client.total() - base_got
        ex.shutdown()
        bridge.destroy_node()
        node.destroy_node()
        return {"bench": "foxglove_bridge_in_process", "messages": n, "served": served, "lost_in_ros": n - served,
                "msgs_per_s": round(served / wall), "received_by_client": got, "dropped_for_client": served - got}
    finally:
        rclpy.try_shutdown(context=ctx)


def _sil_has_foxglove_option():
    from tsr_sil import sil

    return "--foxglove" in sil.build_parser().format_help()


def _sil_once(plan, mode, tmp):
    """One tsr-sil run (its own process): mode off | process (a foxglove_bridge process) | in_process."""
    env = dict(os.environ)
    bridge = client = None
    argv = [str(Path(sys.executable).parent / "tsr-sil"), "--deviation", "--json", "--quiet", "--plan", plan]
    port = free_port()
    if mode == "idle_participant":  # another participant on the domain that takes none of the run's topics
        bridge = subprocess.Popen([str(Path(sys.executable).parent / "tsr-bag"), "record", "--out",
                                   os.path.join(tmp, "idle.mcap"), "--topics", "/tsr/not_published"], env=env,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        time.sleep(2.0)  # started and discovered (it prints nothing to wait for)
    elif mode == "process":
        bridge = subprocess.Popen([str(Path(sys.prefix) / "lib" / "tsr_msgs_py" / "foxglove_bridge"), "--ros-args",
                                   "-p", f"port:={port}"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    elif mode == "in_process":
        argv += ["--foxglove", str(port)]
    if mode in ("process", "in_process"):
        client = CountingClient(port)
        client.start()
        if mode == "process":
            client.connected.wait(60)
    try:
        out = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=900)
        if out.returncode != 0:
            raise RuntimeError(f"tsr-sil {mode}: exit {out.returncode}: {out.stderr.strip()[-400:]}")
        summary = json.loads(out.stdout)
    finally:
        if client is not None:
            wait_quiet(client, max_s=10)
            client.finish()
        served = None
        if bridge is not None:
            bridge.send_signal(signal.SIGINT)
            _, err = bridge.communicate(timeout=30)
            line = next((ln for ln in err.decode(errors="replace").splitlines() if "served " in ln), "")
            served = json.loads(line.split(" messages: ", 1)[1]) if " messages: " in line else None
    state = {"published": summary.get("steps", 0) + 1, "served": (served or {}).get(T.STATE),
             "received": client.counts.get(T.STATE) if client is not None else None}
    return summary, state


def sil_slowdown(reps=3):
    tmp = tempfile.mkdtemp(prefix="bench_foxglove_")
    plan = os.path.join(tmp, "plan.npz")
    subprocess.run([sys.executable, "-m", "tsr_planner.cli", "--out", plan, "--quiet"], check=True,
                   stdout=subprocess.DEVNULL)
    # idle_participant: measured here, a run alone on its domain was slower than one with any other participant
    # present (even one taking none of its topics); the bridge's own cost is its ratio to that
    modes = ["off", "idle_participant", "process"] + (["in_process"] if _sil_has_foxglove_option() else [])
    rtf = {m: [] for m in modes}
    streams = {m: [] for m in modes}
    for _ in range(reps):
        for m in modes:
            s, state = _sil_once(plan, m, tmp)
            rtf[m].append(s["real_time_factor"])
            streams[m].append(state)
    off, idle = statistics.median(rtf["off"]), statistics.median(rtf["idle_participant"])
    for m in modes:
        med = statistics.median(rtf[m])
        line = {"bench": "foxglove_sil", "bridge": m, "runs": reps, "median_real_time_factor": round(med, 1),
                "min_real_time_factor": round(min(rtf[m]), 1), "max_real_time_factor": round(max(rtf[m]), 1),
                "slowdown_vs_off": round(off / med, 3), "slowdown_vs_idle_participant": round(idle / med, 3)}
        if m in ("process", "in_process"):  # /tsr/state per run: published by the plant, served by the bridge, received by the client
            line["state_published_served_received"] = [[d["published"], d["served"], d["received"]]
                                                        for d in streams[m]]
        print(json.dumps(line), flush=True)
    if "in_process" not in modes:
        print(json.dumps({"bench": "foxglove_sil", "bridge": "in_process",
                          "skipped": "tsr-sil has no --foxglove option yet"}), flush=True)


def main():
    which = sys.argv[1] if len(sys.argv) > 1 else "all"
    reps = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    if which in ("all", "sink"):
        print(json.dumps(sink_throughput()), flush=True)
    if which in ("all", "bridge"):
        for _ in range(reps):  # interleaved: the ratio of the two is the bridge's own cost per message
            print(json.dumps(raw_counter_in_process()), flush=True)
            print(json.dumps(bridge_in_process()), flush=True)
    if which in ("all", "sil"):
        sil_slowdown(reps)


if __name__ == "__main__":
    main()
