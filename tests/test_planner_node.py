"""Planner node in-process: services, latched trajectory for late subscribers, status, replan, bad requests.

Each test has its own graph (context, domain): no test sees another's latched trajectory. The executor spins
in the test thread (spin_until); nodes and subscriptions are created and destroyed only there."""
import math

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from conftest import spin_until
from tsr_msgs_py import topics, views
from tsr_plant import scenario
from tsr_planner.planner_node import PlannerNode


class Graph:
    """Planner node + a client node on one SingleThreadedExecutor, spun by the test thread."""

    def __init__(self, ctx):
        # the solver's wall-time limit off the test's path: a loaded machine must not fail a plan
        overrides = [Parameter("model", value="rod"), Parameter("mesh_tolerance", value=1e-4),
                     Parameter("max_wall_time_s", value=600.0)]
        self.node = PlannerNode(context=ctx, parameter_overrides=overrides)
        self.client = rclpy.create_node("planner_test_client", context=ctx)
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.node)
        self.executor.add_node(self.client)
        self.plan = self.client.create_client(Trigger, topics.PLAN_SERVICE)
        self.replan = self.client.create_client(Trigger, topics.REPLAN_SERVICE)
        self.state_pub = self.client.create_publisher(JointState, topics.STATE, topics.STATE_QOS)
        assert self.wait(lambda: self.plan.service_is_ready() and self.replan.service_is_ready()
                         and self.state_pub.get_subscription_count() >= 1)

    def wait(self, predicate, timeout=60.0):
        return spin_until(self.executor, predicate, timeout)

    def call(self, cli):
        future = cli.call_async(Trigger.Request())
        assert self.wait(future.done), "service did not answer"
        return future.result()

    def latched(self, msg_type, topic, qos):
        """Messages received by a new (late) subscriber."""
        got = []
        sub = self.client.create_subscription(msg_type, topic, got.append, qos)
        self.wait(lambda: got)
        self.client.destroy_subscription(sub)
        return got

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.client.destroy_node()


@pytest.fixture
def graph(ros_context):
    g = Graph(ros_context)
    yield g
    g.close()


def test_plan_service_serves_a_latched_trajectory_and_status(graph):
    resp = graph.call(graph.plan)
    assert resp.success, resp.message
    assert "cost" in resp.message
    msgs = graph.latched(JointTrajectory, topics.TRAJECTORY, topics.TRAJECTORY_QOS)  # subscriber joins after
    assert len(msgs) == 1
    traj = views.Trajectory.from_msg(msgs[0])
    assert traj.start_time == 0.0 and traj.t[0] == 0.0 and traj.t[-1] == pytest.approx(230.0)
    assert np.allclose(traj.x[0], scenario.initial_state(), atol=1e-9)
    assert np.allclose(traj.x[-1], scenario.final_state(), atol=1e-6)
    assert np.all(traj.u[:, 0] <= -0.02 + 1e-9) and np.all(np.abs(traj.u[:, 1:]) <= 0.15 + 1e-9)
    status = graph.latched(DiagnosticArray, topics.PLANNER_STATUS, topics.STATUS_QOS)
    values = views.diagnostic_values(status[-1].status[0])
    assert values["status"] == "success" and values["model"] == "rod" and values["request"] == "plan"
    for key in ("cost", "solve_time_s", "iterations", "mesh_intervals", "error_estimate"):
        assert float(values[key]) > 0


def test_node_stays_responsive_during_a_solve(graph):
    first = graph.plan.call_async(Trigger.Request())
    assert graph.wait(lambda: graph.node._busy)
    # while solving, the executor still answers: a parameter read and a second request ("busy")
    assert graph.node.get_parameter("model").value == "rod"
    second = graph.plan.call_async(Trigger.Request())
    assert graph.wait(second.done)
    answered_while_busy = not first.done()
    assert not second.result().success and "busy" in second.result().message
    assert graph.wait(first.done) and first.result().success
    assert answered_while_busy


def test_replan_from_latest_state_is_warm_and_time_shifted(graph):
    assert graph.call(graph.plan).success
    base = views.Trajectory.from_msg(graph.latched(JointTrajectory, topics.TRAJECTORY, topics.TRAJECTORY_QOS)[0])
    x, _ = base.sample(30.0)
    x = x + np.array([0.1, 0.0, math.radians(0.01), 0, 0, 0])
    graph.state_pub.publish(views.State(30.0, x).to_msg())
    assert graph.wait(lambda: graph.node._state is not None and graph.node._state.t == 30.0)
    resp = graph.call(graph.replan)
    assert resp.success, resp.message
    traj = views.Trajectory.from_msg(graph.latched(JointTrajectory, topics.TRAJECTORY, topics.TRAJECTORY_QOS)[0])
    assert traj.start_time == pytest.approx(30.0)
    assert traj.t[-1] == pytest.approx(200.0)  # same capture time: 230 s on the plan clock
    assert np.allclose(traj.x[0], x, atol=1e-9)
    assert graph.node._last.mesh_history[0]["warm_start"]


def test_bad_requests_fail_with_reason_and_keep_the_last_trajectory(graph):
    assert graph.call(graph.plan).success
    before = graph.latched(JointTrajectory, topics.TRAJECTORY, topics.TRAJECTORY_QOS)[0]
    # parameters: rejected with a reason
    res = graph.node.set_parameters([Parameter("deploy_accel_min", value=0.0)])[0]
    assert not res.successful and "min" in res.reason
    res = graph.node.set_parameters([Parameter("model", value="spring")])[0]
    assert not res.successful and "model" in res.reason
    # infeasible boundary conditions: a 120 s approach cannot pay out the tether
    assert graph.node.set_parameters([Parameter("tf_s", value=120.0)])[0].successful
    try:
        resp = graph.call(graph.plan)
        assert not resp.success and "infeasible" in resp.message
        status = graph.latched(DiagnosticArray, topics.PLANNER_STATUS, topics.STATUS_QOS)[-1].status[0]
        assert views.diagnostic_values(status)["status"] == "failure" and status.level == bytes([views.DIAG_ERROR])
    finally:
        graph.node.set_parameters([Parameter("tf_s", value=230.0)])
    # a NaN state
    bad = views.State(40.0, np.zeros(6)).to_msg()
    bad.position = [float("nan"), 0.0, 0.0]
    graph.state_pub.publish(bad)
    assert graph.wait(lambda: graph.node._state_error is not None)
    resp = graph.call(graph.replan)
    assert not resp.success and "non-finite" in resp.message
    after = graph.latched(JointTrajectory, topics.TRAJECTORY, topics.TRAJECTORY_QOS)[0]
    assert after.header.stamp == before.header.stamp and len(after.points) == len(before.points)


def test_min_tether_tension_parameter(graph):
    from tsr_planner.planner_node import config_from_values

    assert graph.node.get_parameter("min_tether_tension_N").value == -1.0  # off
    assert graph.node.describe_parameter("min_tether_tension_N").floating_point_range[0].from_value == -1.0
    assert config_from_values(graph.node._values()).min_tether_tension_N is None
    assert config_from_values({"min_tether_tension_N": 0.01}).min_tether_tension_N == 0.01
    assert config_from_values({"min_tether_tension_N": 0.0}).tension_constrained
    assert not graph.node.set_parameters([Parameter("min_tether_tension_N", value=50.0)])[0].successful  # range
    assert graph.node.set_parameters([Parameter("min_tether_tension_N", value=0.0)])[0].successful
    try:
        resp = graph.call(graph.plan)
        assert resp.success, resp.message
        assert graph.node._last.config.min_tether_tension_N == 0.0
        assert graph.node._last.trajectory.info["tension_min_at_nodes_N"] >= -1e-6
    finally:
        graph.node.set_parameters([Parameter("min_tether_tension_N", value=-1.0)])


def test_cost_parameter(graph):
    from tsr_planner.planner_node import config_from_values

    assert graph.node.get_parameter("cost").value == "energy"
    assert "fuel" in graph.node.describe_parameter("cost").description
    assert config_from_values({"cost": "fuel"}).cost == "fuel"
    res = graph.node.set_parameters([Parameter("cost", value="time")])[0]
    assert not res.successful and "cost" in res.reason
    assert graph.node.get_parameter("cost").value == "energy"
