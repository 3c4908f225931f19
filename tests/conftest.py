"""Per-session ROS environment: loopback-only discovery, a unique domain, a private log dir.

ROS tests take `ros_context`: a private rclpy context on a domain of its own, so that no test sees another
test's nodes or latched messages (docs/nodes.md, "Tests")."""
import contextlib
import fcntl
import gc
import os
import tempfile
import time

_SESSION_DIR = tempfile.mkdtemp(prefix="tsr_test_")
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(10 + os.getpid() % 45))
os.environ["ROS_LOG_DIR"] = os.path.join(_SESSION_DIR, "ros_log")
os.environ.setdefault("AMENT_PREFIX_PATH", os.sys.prefix)


import pytest  # noqa: E402

# Per-test domains: above the 0-101 that sessions use for ROS_DOMAIN_ID; 232 is the largest valid id.
# A lock file per domain keeps concurrent pytest sessions (other worktrees) off each other's domains.
TEST_DOMAINS = range(102, 233)
_DOMAIN_LOCKS = os.path.join(tempfile.gettempdir(), "tsr_test_domain_locks")
_next_domain = [os.getpid() % len(TEST_DOMAINS)]
DEFAULT_TIMEOUT_S = 60.0


def acquire_domain():
    """(domain id, open lock file): a domain no other test of any session holds; close the file to free it."""
    os.makedirs(_DOMAIN_LOCKS, exist_ok=True)
    for _ in range(len(TEST_DOMAINS)):
        domain = TEST_DOMAINS[_next_domain[0] % len(TEST_DOMAINS)]
        _next_domain[0] += 1
        lock = open(os.path.join(_DOMAIN_LOCKS, f"{domain}.lock"), "w")
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            lock.close()
            continue
        return domain, lock
    raise RuntimeError(f"all test domains {TEST_DOMAINS} are in use")


@contextlib.contextmanager
def private_context():
    """An initialized rclpy Context on its own domain; ROS_DOMAIN_ID names that domain meanwhile, so
    subprocesses and default contexts started inside join the same private graph."""
    import rclpy

    domain, lock = acquire_domain()
    saved = os.environ.get("ROS_DOMAIN_ID")
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    ctx = rclpy.Context()
    try:
        rclpy.init(context=ctx, domain_id=domain)
        yield ctx
    finally:
        gc.collect()  # nodes the test dropped: their DDS entities go before the domain is reused
        rclpy.try_shutdown(context=ctx)
        if saved is None:
            os.environ.pop("ROS_DOMAIN_ID", None)
        else:
            os.environ["ROS_DOMAIN_ID"] = saved
        lock.close()


@pytest.fixture
def ros_context():
    """A private rclpy context per test, on a domain of its own (nodes and executors take context=...)."""
    with private_context() as ctx:
        yield ctx


def spin_until(executor, predicate, timeout_s=DEFAULT_TIMEOUT_S):
    """Spin (in the calling thread) until predicate() is true; returns whether it became true in time."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=0.01)
    return True


@pytest.fixture(scope="session")
def reference_plan(tmp_path_factory):
    """The chapter plan of the reference bag, saved as `tsr-sil --plan` reads it (no planning in the test)."""
    from pathlib import Path

    from tsr_msgs_py import topics
    from tsr_msgs_py.bag import BagReader, decode
    from tsr_msgs_py.views import Trajectory

    bag = Path(__file__).resolve().parents[1] / "bags" / "chapter_closed_loop.mcap"
    msg = next(decode(m) for m in BagReader(bag).messages([topics.TRAJECTORY]))
    path = tmp_path_factory.mktemp("plan") / "plan.npz"
    Trajectory.from_msg(msg).save(path)
    return path

