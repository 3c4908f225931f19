"""The own-guidance approaches in the ROS graph: the controller node runs tether-aware on the plant node's
navigation and deployer readings, in lockstep, bit for bit the core loop's run; the bag carries the readings
and the estimate; a bad reading is rejected with a diagnostic and the node keeps answering."""
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from conftest import acquire_domain, spin_until
from tsr_msgs_py import topics
from tsr_sil import core_loop, sil

TSR_SIL = str(Path(sys.executable).with_name("tsr-sil"))
READING_TOPICS = (topics.NAV_ODOMETRY, topics.DEPLOYER_STATE, topics.ESTIMATE_ODOMETRY, topics.LINE_FORCE_ESTIMATE)


def _ros_run(argv, bag):
    """sil.run on a domain of its own (conftest.acquire_domain); the summary and the bag's streams."""
    from tsr_msgs_py.bag import BagReader, decode
    from tsr_msgs_py.views import Command, State

    args = sil.build_parser().parse_args([*argv, "--json", "--quiet", "--bag", str(bag), "--bag-topics",
                                          topics.STATE, topics.APPLIED_COMMAND, *READING_TOPICS])
    domain, lock = acquire_domain()
    saved = os.environ.get("ROS_DOMAIN_ID")
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    try:
        summary = sil.run(args)
    finally:
        os.environ["ROS_DOMAIN_ID"] = saved if saved is not None else ""
        if saved is None:
            os.environ.pop("ROS_DOMAIN_ID")
        lock.close()
    streams = {t: [] for t in (topics.STATE, topics.APPLIED_COMMAND, *READING_TOPICS)}
    for m in BagReader(bag).messages(list(streams)):
        streams[m.topic].append(decode(m))
    states = np.array(sorted((s.t, *s.x) for s in map(State.from_msg, streams[topics.STATE])))
    applied = np.array(sorted((c.t, *c.u) for c in map(Command.from_msg, streams[topics.APPLIED_COMMAND])))
    return args, summary, states, applied, streams


def _core_run(args):
    cfg, _ = core_loop.config_from_sil_args(args)
    res = core_loop.fly(cfg, None)
    return res, core_loop.summarize(res, None)


def _assert_same_flight(summary, states, applied, res, core):
    assert res.status == "ok" and summary["lockstep_timeouts"] == 0 and summary["rejected_commands"] == 0
    assert states.shape == (res.t.size, 7) and applied.shape == (res.applied.shape[0], 5)
    assert np.array_equal(states[:, 0], res.t)
    assert np.array_equal(states[:, 1:], res.x), f"max |diff| {np.max(np.abs(states[:, 1:] - res.x))}"
    assert np.array_equal(applied[:, 1:], res.applied)
    for key in ("final_error_C_m", "final_error_B_m", "fuel", "saturation_percent", "min_tether_tension_N",
                "slack_percent", "captured", "tf_s", "capture", "approach"):
        assert summary[key] == core[key], key
    assert summary["runner"] == "ros" and core["runner"] == "core"


def test_tether_aware_on_the_coupled_plant_flies_the_core_loops_run_bit_for_bit_to_the_capture(tmp_path):
    """To t_f + 20 s: the capture block (error at t_f, over the hold, fuel to t_f) is the core loop's."""
    args, summary, states, applied, streams = _ros_run(
        ["--approach", "tether-aware", "--plant-model", "coupled", "--deviation"], tmp_path / "coupled.mcap")
    res, core = _core_run(args)
    _assert_same_flight(summary, states, applied, res, core)
    assert summary["capture"]["error_C_at_tf_m"] is not None and summary["tf_s"] == 230.0
    assert summary["sim_time_s"] == pytest.approx(250.0)
    _assert_readings_decode(streams, res.t.size)


def test_tether_aware_on_beads_with_noisy_late_readings_flies_the_core_loops_run_bit_for_bit(tmp_path):
    """Beads N = 6, navigation noise and a 2-period latency, deployer noise, seeded: the plant node samples the
    same readings as the core loop, and the controller pairs each state with its period's readings."""
    params = ["nav_noise_std=[0.03, 0.03, 0.003, 0.003, 5e-4, 1e-4]", "nav_latency_periods=2",
              "deployer_noise_std=[0.01, 0.002, 0.005]", "deployer_latency_periods=1", "sensor_seed=9",
              "end_time_s=40"]
    args, summary, states, applied, streams = _ros_run(
        ["--approach", "tether-aware", "--plant-model", "beads", "--beads", "6", "--deviation",
         *[a for p in params for a in ("--plant-param", p)]], tmp_path / "beads.mcap")
    res, core = _core_run(args)
    _assert_same_flight(summary, states, applied, res, core)
    nav = _assert_readings_decode(streams, res.t.size)
    # the latency reaches the wire: the reading delivered with the state at t_k was sampled at t_k-2
    assert [round(n.t, 6) for n in nav[3:6]] == [round(t, 6) for t in res.t[1:4]]


def _assert_readings_decode(streams, n_states):
    """One reading of each kind per state and one estimate per command, all valid views (the answer to the
    final state may come after the run closed the bag: nothing is applied after it)."""
    from tsr_msgs_py.nav_views import DeployerState, LineForce, Odometry

    nav = [Odometry.from_msg(m) for m in streams[topics.NAV_ODOMETRY]]
    dep = [DeployerState.from_msg(m) for m in streams[topics.DEPLOYER_STATE]]
    est = [Odometry.from_msg(m) for m in streams[topics.ESTIMATE_ODOMETRY]]
    force = [LineForce.from_msg(m) for m in streams[topics.LINE_FORCE_ESTIMATE]]
    assert len(nav) == len(dep) == n_states
    est_t = sorted(e.t for e in est)
    assert est_t == sorted(f.t for f in force) and len(set(est_t)) == len(est_t)  # one per period
    assert len(est_t) in (n_states - 1, n_states) and np.allclose(est_t, 0.1 * np.arange(len(est_t)), atol=1e-9)
    assert all(np.all(np.isfinite(f.force)) for f in force) and all(d.l0 > 0 for d in dep)
    return sorted(nav, key=lambda n: n.t)


# ------------------------------------------------------------------ the node alone: waits, rejects, recovers
def _node(ctx):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from nav_msgs.msg import Odometry as OdometryMsg
    from sensor_msgs.msg import JointState
    from tsr_controller.controller_node import ControllerNode

    ctrl = ControllerNode(context=ctx, parameter_overrides=[Parameter("stale_timeout_s", value=3600.0),
                                                            Parameter("approach", value="tether-aware")])
    peer = rclpy.create_node("peer", context=ctx)
    io = {"cmds": [], "diag": [], "est": [],
          "state": peer.create_publisher(JointState, topics.STATE, topics.STATE_QOS),
          "nav": peer.create_publisher(OdometryMsg, topics.NAV_ODOMETRY, topics.STATE_QOS),
          "dep": peer.create_publisher(JointState, topics.DEPLOYER_STATE, topics.STATE_QOS)}
    peer.create_subscription(JointState, topics.COMMAND, lambda m: io["cmds"].append(m), topics.COMMAND_QOS)
    peer.create_subscription(OdometryMsg, topics.ESTIMATE_ODOMETRY, lambda m: io["est"].append(m), topics.STATE_QOS)
    peer.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, lambda m: io["diag"].extend(m.status),
                             topics.DIAGNOSTICS_QOS)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(ctrl)
    ex.add_node(peer)
    assert spin_until(ex, lambda: all(peer.count_subscribers(t) >= 1 for t in
                                      (topics.STATE, topics.NAV_ODOMETRY, topics.DEPLOYER_STATE))
                      and peer.count_publishers(topics.COMMAND) >= 1 and peer.count_publishers(topics.DIAGNOSTICS)
                      and ctrl.count_subscribers(topics.ESTIMATE_ODOMETRY) >= 1)
    return ctrl, ex, io


def _readings(k: int):
    """The nominal start flown at 10 m/s along x: C at (1 + k, 0) at t = 0.1 k (a straight tether)."""
    from tsr_msgs_py.nav_views import DeployerState, Odometry
    t = 0.1 * k
    return (Odometry(t, [1.0 + k, 0.0], [10.0, 0.0], 0.0, 0.0).to_msg(),
            DeployerState(t, 1.0 + k, 10.0, 0.0).to_msg())


def _state(k: int):
    from tsr_msgs_py.views import State
    return State(0.1 * k, [1.0 + k, 10.0, 0.0, 0.0, 0.0, 0.0]).to_msg()


def test_the_node_waits_for_the_periods_readings_then_answers_from_them(ros_context):
    from tsr_msgs_py.views import Command
    ctrl, ex, io = _node(ros_context)
    io["state"].publish(_state(0))
    nav, dep = _readings(0)
    io["nav"].publish(nav)
    assert not spin_until(ex, lambda: io["cmds"], timeout_s=1.0)  # no deployer reading yet: no answer
    assert ctrl.readings.waiting() == "deployer"
    io["dep"].publish(dep)
    assert spin_until(ex, lambda: io["cmds"] and io["est"])
    c = Command.from_msg(io["cmds"][-1])
    assert c.t == 0.0 and np.all(np.isfinite(c.u)) and np.any(c.u != 0.0) and ctrl.mode == "tracking"


def test_a_nan_reading_is_rejected_with_a_diagnostic_and_the_node_keeps_answering(ros_context):
    from tsr_msgs_py.views import Command
    ctrl, ex, io = _node(ros_context)
    for k in range(3):
        nav, dep = _readings(k)
        if k == 1:
            nav.pose.pose.position.x = math.nan
        io["nav"].publish(nav)
        io["dep"].publish(dep)
        io["state"].publish(_state(k))
        assert spin_until(ex, lambda: len(io["cmds"]) > k)
        c = Command.from_msg(io["cmds"][-1])
        assert c.t == pytest.approx(0.1 * k)
        if k == 1:
            assert np.array_equal(c.u, np.zeros(4))  # the safe command
            assert spin_until(ex, lambda: any("navigation reading rejected" in s.message for s in io["diag"]))
            bad = next(s for s in io["diag"] if "navigation reading rejected" in s.message)
            assert bad.level == bad.ERROR and "non-finite" in bad.message
        else:
            assert np.any(c.u != 0.0)
    assert ctrl.nav_ctrl.rejected == 1 and ctrl.mode == "tracking"  # recovered on the next valid readings


def test_a_reading_from_the_future_is_rejected_and_the_approach_cannot_be_switched_mid_run(ros_context):
    from rcl_interfaces.msg import SetParametersResult  # noqa: F401
    ctrl, ex, io = _node(ros_context)
    nav, dep = _readings(3)  # stamped 0.3 s, delivered with the state at 0 s
    io["nav"].publish(nav)
    io["dep"].publish(_readings(0)[1])
    io["state"].publish(_state(0))
    assert spin_until(ex, lambda: io["cmds"])
    assert spin_until(ex, lambda: any("is after the state" in s.message for s in io["diag"]))
    res = ctrl.set_parameters([Parameter("approach", value="chapter")])
    assert not res[0].successful and "approach" in res[0].reason
    res = ctrl.set_parameters([Parameter("approach", value="no-such")])
    assert not res[0].successful


# ------------------------------------------------------------------ tsr-sil --processes
def test_tsr_sil_processes_flies_tether_aware_as_the_core_loop(tmp_path):
    """Each node its own process (the installed executables): the same flight as the core loop."""
    from tsr_msgs_py.bag import BagReader, decode
    from tsr_msgs_py.views import State

    bag = tmp_path / "p.mcap"
    argv = ["--approach", "tether-aware", "--plant-model", "beads", "--beads", "6", "--deviation",
            "--plant-param", "end_time_s=20", "--processes", "--json", "--quiet", "--bag", str(bag),
            "--bag-topics", topics.STATE, topics.NAV_ODOMETRY, topics.ESTIMATE_ODOMETRY]
    domain, lock = acquire_domain()
    try:
        r = subprocess.run([TSR_SIL, *argv], env=dict(os.environ, ROS_DOMAIN_ID=str(domain)), capture_output=True,
                           text=True, timeout=600)
    finally:
        lock.close()
    assert r.returncode in (0, 3), r.stderr[-2000:]
    states = np.array(sorted((s.t, *s.x) for s in (State.from_msg(decode(m))
                                                   for m in BagReader(bag).messages([topics.STATE]))))
    res, _core = _core_run(sil.build_parser().parse_args(argv))
    assert np.array_equal(states[:, 1:], res.x), f"max |diff| {np.max(np.abs(states[:, 1:] - res.x))}"
    counts = {t: sum(1 for _ in BagReader(bag).messages([t])) for t in (topics.NAV_ODOMETRY, topics.ESTIMATE_ODOMETRY)}
    assert counts == {topics.NAV_ODOMETRY: res.t.size, topics.ESTIMATE_ODOMETRY: res.t.size}


def test_the_load_cell_idealization_stays_on_the_core_loop_refused_in_one_line():
    r = subprocess.run([TSR_SIL, "--approach", "tether-aware-loadcell", "--processes"], capture_output=True,
                       text=True, timeout=120)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and "load cell" in lines[0] and "Traceback" not in r.stderr
    with pytest.raises(sil.UsageError, match="load cell"):
        sil.run(sil.RunSpec(approach="tether-aware-loadcell"))


def test_the_controller_approach_is_set_by_approach_not_by_a_controller_param():
    r = subprocess.run([TSR_SIL, "--controller-param", "approach=tether-aware"], capture_output=True, text=True,
                       timeout=120)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and "--approach" in lines[0], r.stderr


def test_a_chapter_node_keeps_its_runtime_parameters_and_refuses_to_become_an_approach(ros_context):
    import rclpy
    from sensor_msgs.msg import JointState
    from tsr_controller.controller_node import ControllerNode

    ctrl = ControllerNode(context=ros_context, parameter_overrides=[Parameter("stale_timeout_s", value=3600.0)])
    peer = rclpy.create_node("peer", context=ros_context)
    cmds = []
    pub = peer.create_publisher(JointState, topics.STATE, topics.STATE_QOS)
    peer.create_subscription(JointState, topics.COMMAND, cmds.append, topics.COMMAND_QOS)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(ctrl)
    ex.add_node(peer)
    assert spin_until(ex, lambda: peer.count_subscribers(topics.STATE) >= 1 and peer.count_publishers(topics.COMMAND))
    pub.publish(_state(0))
    assert spin_until(ex, lambda: cmds) and ctrl.commands == 1 and ctrl.nav_ctrl is None
    assert ctrl.set_parameters([Parameter("m_B", value=2.1)])[0].successful  # the chapter's law: as before
    res = ctrl.set_parameters([Parameter("approach", value="tether-aware")])[0]
    assert not res.successful and "approach" in res.reason
