"""The controller node: stamped commands, and the safe behaviour on missing, stale or bad input.

Each test runs on its own context and domain (conftest.ros_context)."""
import math

import numpy as np
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from conftest import spin_until
from reference_trajectory import simulated_reference
from tsr_msgs_py import topics
from tsr_msgs_py.views import Command, State


def make(ctx, overrides=()):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory
    from tsr_controller.controller_node import ControllerNode

    # stale_timeout_s 3600 unless a test sets it: a loaded machine must not make a state look stale
    ctrl = ControllerNode(context=ctx, parameter_overrides=[Parameter("stale_timeout_s", value=3600.0), *overrides])
    peer = rclpy.create_node("peer", context=ctx)
    io = {"cmds": [], "diag": [],
          "state": peer.create_publisher(JointState, topics.STATE, topics.STATE_QOS),
          "traj": peer.create_publisher(JointTrajectory, topics.TRAJECTORY, topics.TRAJECTORY_QOS)}
    peer.create_subscription(JointState, topics.COMMAND, lambda m: io["cmds"].append(m), topics.COMMAND_QOS)
    peer.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, lambda m: io["diag"].extend(m.status),
                             topics.DIAGNOSTICS_QOS)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(ctrl)
    ex.add_node(peer)
    assert spin_until(ex, lambda: peer.count_subscribers(topics.STATE) >= 1
                      and peer.count_publishers(topics.COMMAND) >= 1 and peer.count_publishers(topics.DIAGNOSTICS))
    return ctrl, ex, io


def send_state(ex, io, t, x):
    n = len(io["cmds"])
    io["state"].publish(State(t, x).to_msg())
    assert spin_until(ex, lambda: len(io["cmds"]) > n)
    return Command.from_msg(io["cmds"][-1])


def test_safe_command_before_trajectory_then_tracking_then_hold(ros_context):
    ctrl, ex, io = make(ros_context)
    ref = simulated_reference(30.0)
    cmd = send_state(ex, io, 0.0, ref.x[0])
    assert cmd.t == 0.0 and np.array_equal(cmd.u, [0, 0, 0, 0]) and ctrl.mode == "waiting"
    assert spin_until(ex, lambda: any(s.values and s.values[0].value == "waiting" for s in io["diag"]))
    io["traj"].publish(ref.to_msg())
    assert spin_until(ex, lambda: ctrl.trajectory is not None)
    cmd = send_state(ex, io, 10.0, ref.x[100])
    assert ctrl.mode == "tracking" and cmd.t == 10.0
    np.testing.assert_allclose(cmd.u, ref.sample(10.05)[1], atol=1e-9)  # on the reference: u* at mid-period
    x = ref.sample(10.1)[0].copy()  # a new stamp: a state at or before the last answered one is ignored
    x[2] += 0.01
    assert not np.allclose(send_state(ex, io, 10.1, x).u, ref.sample(10.15)[1])
    send_state(ex, io, 31.0, ref.x[-1])
    assert ctrl.mode == "holding_final"
    ex.shutdown()


def test_invalid_state_gives_safe_command_with_its_stamp_and_an_error(ros_context):
    ctrl, ex, io = make(ros_context, [Parameter("safe_deploy_accel", value=-0.01)])
    io["traj"].publish(simulated_reference(30.0).to_msg())
    assert spin_until(ex, lambda: ctrl.trajectory is not None)
    msg = State(2.5, np.ones(6)).to_msg()
    msg.velocity = [1.0, math.nan, 0.0]
    io["state"].publish(msg)
    assert spin_until(ex, lambda: len(io["cmds"]) == 1)
    cmd = Command.from_msg(io["cmds"][0])
    assert cmd.t == 2.5 and np.array_equal(cmd.u, [-0.01, 0, 0, 0])
    assert spin_until(ex, lambda: any(s.level == b"\x02" and "non-finite" in s.message for s in io["diag"]))
    assert ctrl.mode == "invalid_state"
    send_state(ex, io, 2.6, np.array([2.0, 10, 0, 0, 0, 0]))
    assert ctrl.mode == "tracking"  # resumes on valid input
    ex.shutdown()


def test_stale_state_is_reported_and_answered_with_the_safe_command(ros_context):
    ctrl, ex, io = make(ros_context, [Parameter("stale_timeout_s", value=0.2)])
    io["traj"].publish(simulated_reference(30.0).to_msg())
    assert spin_until(ex, lambda: ctrl.trajectory is not None)
    send_state(ex, io, 1.0, np.array([11.0, 10, 0, 0, 0, 0]))
    tracked = len(io["cmds"])
    assert spin_until(ex, lambda: ctrl.mode == "stale")
    assert spin_until(ex, lambda: any("no state" in s.message for s in io["diag"]) and len(io["cmds"]) > tracked)
    last = Command.from_msg(io["cmds"][-1])
    assert last.t == 1.0 and np.array_equal(last.u, [0, 0, 0, 0])
    ex.shutdown()


def test_bad_trajectory_and_bad_parameters_are_refused(ros_context):
    ctrl, ex, io = make(ros_context)
    msg = simulated_reference(10.0).to_msg()
    msg.points[3].positions = [1.0]
    io["traj"].publish(msg)
    assert spin_until(ex, lambda: any("trajectory rejected" in s.message for s in io["diag"]))
    assert ctrl.trajectory is None
    res = ctrl.set_parameters([Parameter("mode", value="fuzzy")])[0]
    assert not res.successful and "coordinated" in res.reason
    res = ctrl.set_parameters([Parameter("deploy_accel_min", value=1.0)])[0]
    assert not res.successful and "min" in res.reason
    ex.shutdown()


def test_absurd_but_finite_states_give_the_safe_command_and_the_node_keeps_going(ros_context):
    ctrl, ex, io = make(ros_context)
    io["traj"].publish(simulated_reference(30.0).to_msg())
    assert spin_until(ex, lambda: ctrl.trajectory is not None)
    for t, x in ((1.0, [1e200, 10, 0, 0, 0, 0]), (1.1, [-5.0, 10, 0, 0, 0, 0]), (1.2, [0.0, 10, 0, 0, 0, 0])):
        cmd = send_state(ex, io, t, np.array(x))
        assert cmd.t == t and np.array_equal(cmd.u, [0, 0, 0, 0]) and ctrl.mode == "invalid_state"
    assert any("tether length" in s.message for s in io["diag"] if s.level == b"\x02")
    send_state(ex, io, 1.3, np.array([14.0, 10, 0, 0, 0, 0]))
    assert ctrl.mode == "tracking"
    ex.shutdown()
