"""A standalone recorder killed with -9 loses a bounded amount: at most its queue (--queue-depth messages per
topic, received but not yet written) and the chunk in progress (1 s of wall time); a stream gone quiet is on
disk in full (docs/bags.md, "Loss on kill -9")."""
import os
import select
import signal
import subprocess
import sys
import time

import numpy as np

from conftest import acquire_domain
from tsr_msgs_py import topics
from tsr_msgs_py.views import State


def _recovered(src, dst) -> int:
    from tsr_msgs_py.bag import BagReader, recover

    try:
        recover(src, dst)
    except Exception:  # nothing readable yet
        return 0
    return sum(1 for _ in BagReader(dst).messages([topics.STATE]))


def test_a_recorder_killed_after_its_stream_went_quiet_has_every_message_on_disk(tmp_path):
    import rclpy
    from rclpy.duration import Duration
    from sensor_msgs.msg import JointState

    domain, lock = acquire_domain()
    out = tmp_path / "rec.mcap"
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    proc = subprocess.Popen([sys.executable, "-m", "tsr_msgs_py.recorder_node", "--out", str(out), "--topics",
                             topics.STATE, "--queue-depth", "1000"], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    n = 3000
    try:
        node = rclpy.create_node("kill_pub", context=ctx)
        pub = node.create_publisher(JointState, topics.STATE, topics.STATE_QOS)
        buf, deadline = b"", time.monotonic() + 60
        while b"matched " + topics.STATE.encode() not in buf:
            assert time.monotonic() < deadline and proc.poll() is None, buf
            if select.select([proc.stdout], [], [], 0.1)[0]:
                buf += os.read(proc.stdout.fileno(), 4096)
        for k in range(n):
            pub.publish(State(0.1 * k, np.zeros(6)).to_msg())
        assert pub.wait_for_all_acked(Duration(seconds=60))  # all of it is in the recorder's process now
        got, deadline = 0, time.monotonic() + 60
        while got < n and time.monotonic() < deadline:  # its queue written, its last chunk closed by time
            time.sleep(0.5)
            got = _recovered(out, tmp_path / "probe.mcap")
        proc.kill()  # -9: no finalization
        proc.wait(timeout=30)
        # was: the last chunk stayed in RAM while the stream was quiet (closed only by the next message)
        assert _recovered(out, tmp_path / "final.mcap") == n
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        lock.close()


def test_the_standalone_queue_is_the_stated_bound():
    from tsr_msgs_py import recorder_node

    p = __import__("argparse").ArgumentParser()
    recorder_node.add_arguments(p)
    assert p.parse_args([]).queue_depth == recorder_node.STANDALONE_QUEUE_DEPTH == 1000
    assert recorder_node._recording_qos(topics.STATE_QOS, 1000).depth == 1000
