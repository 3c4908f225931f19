"""Per-session ROS environment: loopback-only discovery, a unique domain, a private log dir."""
import os
import tempfile

_SESSION_DIR = tempfile.mkdtemp(prefix="tsr_test_")
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(100 + os.getpid() % 100))
os.environ["ROS_LOG_DIR"] = os.path.join(_SESSION_DIR, "ros_log")
os.environ.setdefault("AMENT_PREFIX_PATH", os.sys.prefix)
