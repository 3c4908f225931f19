"""tsr-sil unattended: bad messages from anyone, dead or leftover nodes, orphans, bad options."""
import io
import contextlib
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tsr_sil import sil
from tsr_msgs_py import topics
from tsr_msgs_py.bag import BagReader, decode
from tsr_msgs_py.views import Trajectory

BAG = Path(__file__).resolve().parents[1] / "bags" / "chapter_closed_loop.mcap"
TSR_SIL = str(Path(sys.executable).with_name("tsr-sil"))


_STARTED: list = []  # every tsr-sil a test started: killed at teardown, so a failed test leaves nothing behind


@pytest.fixture
def env():
    """A ROS domain of this test's own (locked against every other test session, conftest.acquire_domain):
    nothing latched by another test is seen, and no other session's run shares it."""
    from conftest import acquire_domain

    domain, lock = acquire_domain()
    e = dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED="1")
    yield e
    _stop_started()
    lock.close()


def _stop_started():
    while _STARTED:
        proc = _STARTED.pop()
        if proc.poll() is None:
            proc.send_signal(signal.SIGCONT)
            proc.terminate()
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


@pytest.fixture
def saved_plan(reference_plan):
    return reference_plan


def children_of(pid: int) -> list[int]:
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True, text=True).stdout
    return [int(p) for p in out.split()]


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    stat = Path(f"/proc/{pid}/stat")
    return stat.exists() and stat.read_text().split()[2] != "Z"


def wait_for_line(proc, text: str, timeout_s: float = 120.0) -> list[str]:
    """Read proc's merged output until a line containing text; returns the lines read."""
    lines, deadline = [], time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            if proc.poll() is not None:
                break
            continue
        lines.append(line)
        if text in line:
            return lines
    raise AssertionError(f"no {text!r} in output: {''.join(lines)[-2000:]}")


def wait_until_published(domain: int, topic: str, timeout_s: float = 120.0) -> None:
    import rclpy
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    try:
        node = rclpy.create_node("probe", context=ctx)
        deadline = time.monotonic() + timeout_s
        while node.count_publishers(topic) < 1:
            assert time.monotonic() < deadline, f"nothing published {topic} on domain {domain}"
            time.sleep(0.05)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def start_sil(env, *argv):
    proc = subprocess.Popen([TSR_SIL, *argv], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    _STARTED.append(proc)
    return proc


INJECTOR = r"""
import math, sys, time
import rclpy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from builtin_interfaces.msg import Duration
from tsr_msgs_py import topics
from tsr_msgs_py.views import STATE_JOINTS
rclpy.init()
node = rclpy.create_node("injector")
state_pub = node.create_publisher(JointState, topics.STATE, topics.STATE_QOS)
traj_pub = node.create_publisher(JointTrajectory, topics.TRAJECTORY, topics.TRAJECTORY_QOS)
def state(sec, pos, vel, names=STATE_JOINTS):
    m = JointState(); m.header.stamp.sec = sec; m.name = list(names); m.position = pos; m.velocity = vel
    return m
bad_states = [state(1, [math.nan, 0.0, 0.0], [0.0, 0.0, 0.0]),          # NaN
              state(1, [1.0, 0.0], [0.0, 0.0, 0.0]),                     # wrong length
              state(1, [1.0, 0.0, 0.0], [0.0, 0.0, 0.0], ["a", "b", "c"]),  # misnamed
              state(-1, [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]),               # negative stamp
              state(0, [1000.0, 0.0, 0.0], [0.0, 0.0, 0.0])]             # 1 km off, stamp going backwards
def traj(times, value=0.0):
    m = JointTrajectory(); m.joint_names = list(STATE_JOINTS)
    for t in times:
        p = JointTrajectoryPoint(positions=[value] * 3, velocities=[0.0] * 3, accelerations=[0.0] * 3,
                                 effort=[0.0] * 4)
        p.time_from_start = Duration(sec=int(t)); m.points.append(p)
    return m
bad_trajs = [traj([0, 2, 1]), traj([0, 1], math.nan), traj([])]
deadline = time.monotonic() + float(sys.argv[1])
i = 0
while time.monotonic() < deadline:
    state_pub.publish(bad_states[i % len(bad_states)])
    if i % 10 == 0:
        traj_pub.publish(bad_trajs[(i // 10) % len(bad_trajs)])
    i += 1
    time.sleep(0.01)
print(f"injected {i}", flush=True)
"""


def test_bad_messages_from_anyone_are_ignored_counted_and_the_run_is_exact(env, saved_plan):
    proc = start_sil(env, "--plan", str(saved_plan), "--rate", "50", "--deviation", "--json")
    wait_for_line(proc, "closed loop to t_f")
    injector = subprocess.Popen([sys.executable, "-c", INJECTOR, "8"], env=env, stdout=subprocess.PIPE, text=True)
    try:
        out = proc.communicate(timeout=300)[0]
    finally:
        injector.kill()
        injector.wait()
    assert proc.returncode == 0, out[-3000:]
    assert "Traceback" not in out
    summary = json.loads(next(line for line in out.splitlines() if line.startswith("{")))
    assert summary["status"] == "success"
    assert summary["steps"] == 11500  # stamps are counted, not messages
    ignored = summary["stream"]["states_ignored"]
    assert ignored["invalid"] > 0 and ignored["backwards"] + ignored["duplicate"] > 0, summary["stream"]
    assert summary["stream"]["trajectories_rejected"] > 0
    assert summary["final_error_C_m"] < 0.01


def test_a_killed_plant_process_fails_the_run_at_once_naming_it(env, saved_plan, tmp_path):
    bag = tmp_path / "run.mcap"
    proc = start_sil(env, "--plan", str(saved_plan), "--processes", "--rate", "20", "--bag", str(bag))
    wait_for_line(proc, "closed loop to t_f")
    kids = children_of(proc.pid)
    plant = next(p for p in kids if "plant_node" in Path(f"/proc/{p}/cmdline").read_text())
    os.kill(plant, signal.SIGKILL)
    t_kill = time.monotonic()
    out = proc.communicate(timeout=60)[0]
    assert time.monotonic() - t_kill < 20  # not the 600 s --timeout
    assert proc.returncode == 1, out[-2000:]
    last = [line for line in out.splitlines() if line.startswith("tsr-sil:")][-1]
    assert "plant_node" in last and "SIGKILL" in last
    assert not any(alive(p) for p in kids)
    from tsr_msgs_py.bag import info
    assert info(bag)["has_summary"]  # finalized


def test_a_planner_killed_while_solving_fails_the_run_naming_it(env):
    proc = start_sil(env, "--processes")
    wait_for_line(proc, "planning on the")
    kids = children_of(proc.pid)
    planner = next(p for p in kids if "planner_node" in Path(f"/proc/{p}/cmdline").read_text())
    os.kill(planner, signal.SIGKILL)
    out = proc.communicate(timeout=60)[0]
    assert proc.returncode == 1 and "planner_node" in out and "SIGKILL" in out, out[-2000:]
    assert not any(alive(p) for p in kids)


def test_children_die_with_a_killed_runner_and_the_next_run_is_clean(env, saved_plan):
    proc = start_sil(env, "--plan", str(saved_plan), "--processes", "--rate", "20")
    wait_for_line(proc, "closed loop to t_f")
    kids = children_of(proc.pid)
    assert len(kids) == 2
    proc.kill()
    proc.wait()
    deadline = time.monotonic() + 20
    while any(alive(p) for p in kids) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(alive(p) for p in kids), "orphans left behind"
    again = subprocess.run([TSR_SIL, "--plan", str(saved_plan), "--processes", "--json"], env=env,
                           capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stdout[-2000:] + again.stderr[-2000:]
    assert json.loads(again.stdout)["steps"] == 2300


def test_a_leftover_graph_on_the_domain_is_refused_with_the_reason(env, saved_plan):
    leftover = subprocess.Popen([sil.executable("tsr_plant", "plant_node"), "--ros-args", "-p", "autostart:=false"],
                                env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        wait_until_published(int(env["ROS_DOMAIN_ID"]), topics.STATE)  # the leftover is up and discoverable
        res = subprocess.run([TSR_SIL, "--plan", str(saved_plan), "--graph-check", "30"], env=env, capture_output=True, text=True,
                             timeout=120)
    finally:
        leftover.send_signal(signal.SIGINT)
        leftover.wait(timeout=30)
    assert res.returncode == 1
    assert "another TSR graph" in res.stderr and "plant" in res.stderr, res.stderr


BAD_OPTIONS = [
    (["--rate", "1e6"], "--rate"), (["--rate", "nan"], "--rate"), (["--rate", "inf"], "--rate"),
    (["--rate", "0.01"], "--rate"), (["--tf", "1e9"], "--tf"), (["--tf", "-5"], "--tf"), (["--tf", "nan"], "--tf"),
    (["--deviation-angle", "91"], "--deviation-angle"), (["--deviation-length", "-2"], "--deviation-length"),
    (["--min-tension", "nan"], "--min-tension"), (["--min-tension", "100"], "--min-tension"),
    (["--timeout", "0"], "--timeout"), (["--plant-param", "mu"], "--plant-param"),
    (["--plant-param", "mu=[1"], "--plant-param"), (["--plant-param", "mu=.nan"], "--plant-param"),
]


@pytest.mark.parametrize("argv, option", BAD_OPTIONS)
def test_bad_options_are_one_line_and_exit_2_before_any_work(argv, option):
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        rc = sil.main(argv)
    lines = err.getvalue().strip().splitlines()
    assert rc == 2 and len(lines) == 1 and option in lines[0] and "Traceback" not in err.getvalue(), lines


def test_corrupt_plan_and_unwritable_bag_are_refused(tmp_path):
    corrupt = tmp_path / "plan.npz"
    corrupt.write_bytes(b"not a plan")
    (tmp_path / "file").write_text("x")
    for argv, word in [(["--plan", str(corrupt)], "--plan"), (["--plan", str(tmp_path / "none.npz")], "--plan"),
                       (["--bag", str(tmp_path / "file" / "run.mcap")], "--bag"), (["--bag", str(tmp_path)], "--bag")]:
        res = subprocess.run([TSR_SIL, *argv], capture_output=True, text=True, timeout=60)
        lines = res.stderr.strip().splitlines()
        assert res.returncode == 2 and len(lines) == 1 and word in lines[0] and "Traceback" not in res.stderr, argv


def test_summary_is_strict_json_without_nan():
    from tsr_sil.sil_monitor import json_safe
    s = json_safe({"settling_time_s": math.nan, "x": [1.0, math.inf], "n": 3})
    assert s == {"settling_time_s": None, "x": [1.0, None], "n": 3}
    json.dumps(s, allow_nan=False)


def test_stamped_stream_counts_duplicates_backwards_and_off_grid():
    import numpy as np
    from tsr_sil.sil_monitor import StampedStream
    s = StampedStream(100_000_000)
    row = np.zeros(7)
    assert s.add(0, row) and s.add(100_000_000, row) and s.add(200_000_001, row)
    assert not s.add(100_000_000, row)  # duplicate
    assert not s.add(150_000_000, row)  # off the grid
    assert s.add(400_000_000, row) and not s.add(300_000_000, row)  # backwards
    assert s.ignored == {"invalid": 0, "duplicate": 1, "backwards": 1, "off_grid": 1}
    assert len(s) == 4 and s.missing(4) == 1


def test_controller_does_not_answer_duplicate_or_backwards_states_and_reports_them(ros_context):
    import numpy as np
    from test_controller_node import make, send_state
    from tsr_msgs_py.views import State, diagnostic_values
    from conftest import spin_until

    ctrl, ex, io = make(ros_context)
    x = np.array([1.0, 10.0, 0.0, 0.0, 0.0, 0.0])
    send_state(ex, io, 0.1, x)
    for t in (0.1, 0.0):  # a duplicate, then a stamp going backwards: the plant is past them
        io["state"].publish(State(t, x).to_msg())
    assert spin_until(ex, lambda: ctrl.ignored_states == 2, 10)
    send_state(ex, io, 0.2, x)
    assert [round(m.header.stamp.nanosec * 1e-9, 3) for m in io["cmds"]] == [0.1, 0.2]
    values = [diagnostic_values(s) for s in io["diag"] if s.name == "tsr_controller"]
    assert any("not after the last answered" in v.get("last_problem", "") for v in values)
    assert max(int(v["ignored_states"]) for v in values) >= 1 and ctrl.ignored_states == 2
    ex.shutdown()


def test_two_process_runs_are_bit_identical(env, saved_plan):
    finals = []
    for _ in range(2):
        res = subprocess.run([TSR_SIL, "--plan", str(saved_plan), "--processes", "--json", "--quiet", "--deviation"],
                             env=env, capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, res.stdout[-1000:] + res.stderr[-1000:]
        s = json.loads(res.stdout)
        finals.append((s["final_state"], s["fuel"], s["lockstep_timeouts"]))
    assert finals[0] == finals[1] and finals[0][2] == 0


def test_a_runner_stopped_for_a_second_loses_no_state_and_finishes(env, saved_plan):
    proc = start_sil(env, "--plan", str(saved_plan), "--processes", "--json", "--rate", "20")
    wait_for_line(proc, "closed loop to t_f")
    os.kill(proc.pid, signal.SIGSTOP)  # the nodes fly on; their states queue for the runner
    time.sleep(1.0)
    os.kill(proc.pid, signal.SIGCONT)
    out = proc.communicate(timeout=300)[0]
    assert proc.returncode == 0, out[-2000:]
    s = json.loads(next(line for line in out.splitlines() if line.startswith("{")))
    assert s["steps"] == 4600 and s["stream"]["states_missing"] == 0 and s["stream"]["applied_received"] == 4600


def test_tsr_reproduce_refuses_an_unwritable_out_dir_in_one_line(tmp_path):
    (tmp_path / "file").write_text("x")
    res = subprocess.run([str(Path(sys.executable).with_name("tsr-reproduce")), "--out", str(tmp_path / "file" / "d")],
                         capture_output=True, text=True, timeout=60)
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2 and len(lines) == 1 and "--out" in lines[0] and "Traceback" not in res.stderr


@pytest.mark.parametrize("exe, argv", [("tsr-sil", ["--controller", "bogus"]), ("tsr-sil", ["--rate", "abc"]),
                                       ("tsr-campaign", []), ("tsr-campaign", ["--bogus"]),
                                       ("tsr-reproduce", ["--plant-model", "x"])])
def test_argument_errors_are_one_line_without_a_usage_block(exe, argv):
    res = subprocess.run([str(Path(sys.executable).with_name(exe)), *argv], capture_output=True, text=True, timeout=60)
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2 and len(lines) == 1 and "error" in lines[0], res.stderr
