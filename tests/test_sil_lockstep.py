"""Exact lockstep and honest results: the plant never advances without its command, a stall fails the run
with the reason, the runner's summary comes from complete streams, and `completed` is not `captured`."""
import json
import os
import signal
import subprocess
import time

import numpy as np
import pytest
from rclpy.parameter import Parameter

from conftest import spin_until
from test_plant_node import make_graph
from test_sil_robustness import TSR_SIL, env, saved_plan, start_sil, wait_for_line  # noqa: F401 (fixtures)
from tsr_msgs_py import topics
from tsr_msgs_py.views import Command


def test_a_silent_controller_stalls_the_plant_which_never_steps_without_its_command(ros_context):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray

    def controller(state):  # answers the first 5 states, then never again
        return Command(state.t, [0.0, 0.1, 0.1, 0.1]).to_msg() if state.t < 0.45 else None

    plant, ex, log, _ = make_graph(ros_context, controller, [Parameter("end_time_s", value=1.5),
                                                             Parameter("lockstep_timeout_s", value=0.05)])
    plant.start()
    assert spin_until(ex, lambda: plant.done, 60)
    late = rclpy.create_node("late", context=ros_context)
    status = []
    late.create_subscription(DiagnosticArray, topics.PLANT_STATUS, lambda m: status.extend(m.status),
                             topics.STATUS_QOS)
    ex.add_node(late)
    assert spin_until(ex, lambda: status, 10)
    assert plant.plant.k == 5 and len(log["applied"]) == 5  # stepped only on the 5 commands it got
    assert status[-1].message.startswith("stalled: no command for t=0.500 s"), status[-1].message
    assert plant.timeouts == 1
    ex.shutdown()


def test_a_paused_process_does_not_count_its_pause_as_the_controllers_silence(ros_context):
    plant, ex, log, _ = make_graph(ros_context, lambda s: None, [Parameter("end_time_s", value=1.0),
                                                                 Parameter("lockstep_timeout_s", value=0.2)])
    plant.start()
    plant._last_publish_wall -= 1000.0  # as after a 1000 s SIGSTOP: wall time passed, no watchdog tick
    plant._lockstep_watchdog()
    assert not plant.done and plant.timeouts == 0
    assert spin_until(ex, lambda: plant.done, 30)  # a real silence still ends the run
    assert plant.timeouts == 1 and plant.plant.k == 0
    ex.shutdown()


def _summary(out: str) -> dict:
    return json.loads(next(line for line in out.splitlines() if line.startswith("{")))


@pytest.fixture(scope="module")
def unstopped_run(reference_plan):
    from conftest import acquire_domain

    domain, lock = acquire_domain()
    e = dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED="1")
    try:
        res = subprocess.run([TSR_SIL, "--plan", str(reference_plan), "--deviation", "--json", "--quiet"], env=e,
                             capture_output=True, text=True, timeout=600)
    finally:
        lock.close()
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    return json.loads(res.stdout)


@pytest.mark.parametrize("processes", [False, True], ids=["in-process", "processes"])
def test_a_15_s_sigstop_of_the_runner_gives_the_unstopped_runs_exact_numbers(env, saved_plan, unstopped_run,  # noqa: F811
                                                                            processes):
    proc = start_sil(env, "--plan", str(saved_plan), "--deviation", "--json", *(["--processes"] * processes))
    wait_for_line(proc, "closed loop to t_f")
    wait_for_line(proc, "t = ")  # flying
    os.kill(proc.pid, signal.SIGSTOP)
    time.sleep(15.0)
    os.kill(proc.pid, signal.SIGCONT)
    out = proc.communicate(timeout=600)[0]
    assert proc.returncode == 0, out[-3000:]
    s = _summary(out)
    ref = unstopped_run
    assert s["final_state"] == ref["final_state"] and s["fuel"] == ref["fuel"]
    assert s["steps"] == ref["steps"] == 2300 and s["stream"]["states_missing"] == 0
    assert s["lockstep_timeouts"] == 0 and s["completed"] and s["captured"] and s["status"] == "success"


def test_completed_is_not_captured_and_require_capture_exits_3(env, saved_plan, unstopped_run):  # noqa: F811
    ref = unstopped_run
    assert ref["completed"] and ref["captured"] and ref["capture_tolerance_m"] == 0.5
    tol = ref["final_error_C_m"] / 2  # the same run, judged against a tolerance it misses
    for extra, code in (([], 0), (["--require-capture"], 3)):
        res = subprocess.run([TSR_SIL, "--plan", str(saved_plan), "--deviation", "--json", "--quiet",
                              "--capture-tolerance", repr(tol), *extra], env=env, capture_output=True, text=True,
                             timeout=600)
        assert res.returncode == code, res.stdout[-2000:] + res.stderr[-2000:]
        s = json.loads(res.stdout)
        assert s["completed"] and not s["captured"] and s["status"] == "missed"
        assert s["final_state"] == ref["final_state"]


def _child_pid(parent: int, name: str) -> int:
    for pid in subprocess.run(["pgrep", "-P", str(parent)], capture_output=True, text=True).stdout.split():
        try:
            if name in open(f"/proc/{pid}/cmdline").read():
                return int(pid)
        except OSError:
            continue
    raise AssertionError(f"no child {name} of {parent}")


def test_a_plant_that_waits_beyond_its_bound_fails_the_run_with_the_reason(env, saved_plan):  # noqa: F811
    # the controller stops answering (SIGSTOP), the plant's bound is 2 s: a failed run naming it, never "success"
    proc = start_sil(env, "--plan", str(saved_plan), "--processes", "--json", "--plant-param",
                     "lockstep_timeout_s=2.0")
    wait_for_line(proc, "t = ")
    ctrl = _child_pid(proc.pid, "controller_node")
    os.kill(ctrl, signal.SIGSTOP)
    try:
        out = proc.communicate(timeout=300)[0]
    finally:
        try:
            os.kill(ctrl, signal.SIGCONT)
        except ProcessLookupError:
            pass
    assert proc.returncode == 1, out[-3000:]
    s = _summary(out)
    assert s["status"] == "failure" and "plant stalled: no command for t=" in s["reason"], s
    assert "within 2 s" in s["reason"]


def test_the_summary_refuses_incomplete_streams(ros_context):
    import rclpy
    from tsr_sil.sil import summarize
    from tsr_sil.sil_monitor import IncompleteStreams, Monitor
    from tsr_sil.spec import RunnerOptions, RunSpec

    node = rclpy.create_node("mon", context=ros_context)
    mon = Monitor(node, 0.1)
    for k in range(11):
        if k != 4:  # state 4 lost on the way
            mon.states.add(k * 100_000_000, np.concatenate([[k * 0.1], [1.0, 10.0, 0.0, 0.0, 0.0, 0.0]]))
        if k < 10:
            mon.applied.add(k * 100_000_000, np.concatenate([[k * 0.1], [0.0] * 4]))
    assert mon.streams_missing(10) == {"states": 1, "applied": 0}
    mon.end_time_s = 1.0
    with pytest.raises(IncompleteStreams, match="incomplete"):
        summarize(RunSpec(), RunnerOptions(), mon, 1.0, 1.0)  # no terminal status yet: no end, no summary
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
    mon.plant_status.append(DiagnosticStatus(message="finished at t=1.000 s",
                                             values=[KeyValue(key="sim_time_s", value="1.0")]))
    assert mon.finished and mon.end_k() == 10
    with pytest.raises(IncompleteStreams, match="'states': 1"):
        summarize(RunSpec(), RunnerOptions(), mon, 1.0, 1.0)  # was: a summary of 10 of the 11 states
    node.destroy_node()


def test_a_paused_controller_does_not_take_its_pause_for_a_silent_plant(ros_context):
    from test_controller_node import make

    ctrl, ex, io = make(ros_context, [Parameter("stale_timeout_s", value=2.0)])
    ctrl.mode, ctrl.last_state_t, ctrl._last_state_wall = "tracking", 1.0, time.monotonic() - 1000.0
    ctrl._check_stale()  # the first check after a 1000 s pause of this process
    assert ctrl.mode == "tracking"
    for _ in range(4):  # 2 s of checks without a state: stale
        ctrl._check_stale()
    assert ctrl.mode == "stale"
    ex.shutdown()
