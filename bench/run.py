"""`make bench`: run every bench/bench_*.py and print their JSON lines."""
import os
import subprocess
import sys
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_LOG_DIR", str(Path("build/ros_log").resolve()))
status = 0
for script in sorted(Path(__file__).parent.glob("bench_*.py")):
    print(f"# {script.name}", file=sys.stderr, flush=True)
    status |= subprocess.call([sys.executable, str(script)])
sys.exit(status)
