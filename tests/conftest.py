"""Per-session ROS environment: loopback-only discovery, a unique domain, a private log dir."""
import os
import tempfile

_SESSION_DIR = tempfile.mkdtemp(prefix="tsr_test_")
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(10 + os.getpid() % 45))
os.environ["ROS_LOG_DIR"] = os.path.join(_SESSION_DIR, "ros_log")
os.environ.setdefault("AMENT_PREFIX_PATH", os.sys.prefix)


import pytest  # noqa: E402


@pytest.fixture
def ros_context():
    """A private rclpy context per test (nodes and executors take context=...)."""
    import rclpy

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def spin_until(executor, predicate, timeout_s=10.0):
    """Spin until predicate() is true; returns whether it became true within the wall timeout."""
    import time

    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=0.01)
    return True
