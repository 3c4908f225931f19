"""The plant node in-process: lockstep determinism, bad input, timeouts, saturation, parameters.

Each test runs on its own context and domain (conftest.ros_context): no latched status of another test."""
import math

import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from conftest import private_context, spin_until
from tsr_msgs_py import topics
from tsr_msgs_py.views import Command, State, diagnostic_values


def make_graph(ctx, controller, overrides=(), record_diagnostics=False):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState
    from tsr_plant.plant_node import PlantNode

    # lockstep_timeout_s 60: a loaded machine must not turn a slow answer into a timeout step
    plant = PlantNode(context=ctx, parameter_overrides=[Parameter("autostart", value=False),
                                                         Parameter("publish_visualization", value=False),
                                                         Parameter("lockstep_timeout_s", value=60.0),
                                                         *overrides])
    peer = rclpy.create_node("peer", context=ctx)
    pub = peer.create_publisher(JointState, topics.COMMAND, topics.COMMAND_QOS)
    log = {"states": [], "applied": [], "diag": []}

    def on_state(msg):
        state = State.from_msg(msg)
        log["states"].append(np.concatenate([[state.t], state.x]))
        out = controller(state)
        if out is not None:
            pub.publish(out)

    peer.create_subscription(JointState, topics.STATE, on_state, topics.STATE_QOS)
    peer.create_subscription(JointState, topics.APPLIED_COMMAND,
                             lambda m: log["applied"].append(Command.from_msg(m).u), topics.COMMAND_QOS)
    peer.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, lambda m: log["diag"].extend(m.status),
                             topics.DIAGNOSTICS_QOS)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(plant)
    ex.add_node(peer)
    assert spin_until(ex, lambda: plant.count_subscribers(topics.STATE) >= 1
                      and plant.count_publishers(topics.COMMAND) >= 1
                      and peer.count_publishers(topics.DIAGNOSTICS) >= 1)
    return plant, ex, log, pub


def pd_controller(state):
    l, ld, th, thd, ph, phd = state.x
    u = [-0.04 - 0.01 * (ld - 5.0), -0.5 * th - 5.0 * thd, 0.02 * math.sin(state.t), -0.3 * ph - 0.5 * phd]
    return Command(state.t, u).to_msg()


def run_lockstep(ctx, end=20.0):
    plant, ex, log, _ = make_graph(ctx, pd_controller, [Parameter("end_time_s", value=end)])
    plant.start()
    assert spin_until(ex, lambda: plant.done)
    assert spin_until(ex, lambda: len(log["states"]) > plant.plant.k)  # the final state in flight
    ex.shutdown()
    timeouts = plant.timeouts
    for node in ex.get_nodes():
        node.destroy_node()
    return timeouts, np.array(log["states"])


def test_lockstep_runs_are_bit_identical(ros_context):
    timeouts_a, a = run_lockstep(ros_context)
    with private_context() as ctx2:
        timeouts_b, b = run_lockstep(ctx2)
    assert timeouts_a == 0 and timeouts_b == 0
    assert a.shape == (201, 7)  # t = 0, 0.1, ..., 20 s
    assert np.array_equal(a, b)
    assert np.all(np.diff(a[:, 0]) > 0)


def test_bad_commands_are_rejected_reported_and_the_last_valid_one_held(ros_context):
    sent = {"n": 0}

    def controller(state):
        sent["n"] += 1
        msg = Command(state.t, [-0.05, 0.01, 0.0, 0.0]).to_msg()
        if 10 <= sent["n"] < 13:
            msg.effort = [math.nan, 0.0, 0.0, 0.0]
        elif sent["n"] == 13:
            msg.effort = [0.0, 0.0]  # wrong length
        return msg

    # a rejected command is not answered again: with the hold fault the plant steps on the timeout, holding the
    # last valid one
    plant, ex, log, _ = make_graph(ros_context, controller, [Parameter("end_time_s", value=3.0),
                                                             Parameter("lockstep_timeout_s", value=2.0),
                                                             Parameter("lockstep_timeout_action", value="hold")])
    plant.start()

    def warns():
        return [s for s in log["diag"] if s.level == b"\x01" and "rejected" in s.message]

    assert spin_until(ex, lambda: plant.done and len(warns()) >= 4)
    assert plant.rejected == 4 and plant.plant.k == 30
    assert len(warns()) == 4 and any("non-finite" in s.message for s in warns())
    assert any("expected 4 values" in s.message for s in warns())
    assert all(np.allclose(u, [-0.05, 0.01, 0.0, 0.0]) for u in log["applied"])  # held, never NaN
    ex.shutdown()


def test_hold_fault_missing_commands_time_out_and_hold(ros_context):
    plant, ex, log, _ = make_graph(ros_context, lambda s: None, [Parameter("end_time_s", value=0.5),
                                                                  Parameter("lockstep_timeout_s", value=0.02),
                                                                  Parameter("lockstep_timeout_action", value="hold")])
    plant.start()
    assert spin_until(ex, lambda: plant.done)
    assert plant.timeouts == 5
    assert np.allclose(plant.plant.x[1], 10.0)  # zero deploy acceleration held
    assert spin_until(ex, lambda: any("no command" in s.message for s in log["diag"]))
    ex.shutdown()


def test_inputs_are_saturated_to_plant_limits_and_counted(ros_context):
    plant, ex, log, _ = make_graph(ros_context, lambda s: Command(s.t, [-1.0, 0.5, -0.1, -0.3]).to_msg(),
                                   [Parameter("end_time_s", value=1.0)])
    plant.start()
    assert spin_until(ex, lambda: any(s.message == "finished" for s in log["diag"]))
    np.testing.assert_allclose(log["applied"][-1], [-0.2, 0.2, -0.1, -0.2])
    assert plant.plant.saturated_steps.tolist() == [10, 10, 0, 10]
    last = diagnostic_values([s for s in log["diag"] if s.name == "tsr_plant"][-1])
    assert last["saturated_steps_F_Bz"] == "0" and last["saturated_steps_l_ddot0"] == "10"
    ex.shutdown()


def test_bad_parameters_are_refused_with_a_reason(ros_context):
    from tsr_plant.plant_node import PlantNode

    plant = PlantNode(context=ros_context, parameter_overrides=[Parameter("autostart", value=False)])
    result = plant.set_parameters([Parameter("deploy_accel_min", value=0.5)])[0]
    assert not result.successful and "min 0.5 > max 0.1" in result.reason
    result = plant.set_parameters([Parameter("model_variant", value="lumped")])[0]
    assert not result.successful and "coupled" in result.reason
    result = plant.set_parameters([Parameter("mu", value=-1.0)])[0]
    assert not result.successful
    assert plant.get_parameter("mu").value == pytest.approx(0.0045)
    result = plant.set_parameters([Parameter("apply_deviation", value=True)])[0]
    assert result.successful
    np.testing.assert_allclose(plant.plant.x[[0, 2]], [1.1, math.radians(5)])
    plant.destroy_node()


def test_free_running_as_fast_as_possible_and_terminal_status(ros_context):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray

    plant, ex, log, _ = make_graph(ros_context, lambda s: None, [
        Parameter("end_time_s", value=2.0), Parameter("timing_mode", value="free"),
        Parameter("real_time_factor", value=0.0)])
    plant.start()
    assert spin_until(ex, lambda: plant.done)
    assert plant.plant.k == 20 and plant.timeouts == 0
    late = rclpy.create_node("late", context=ros_context)
    got = []
    late.create_subscription(DiagnosticArray, topics.PLANT_STATUS, lambda m: got.extend(m.status),
                             topics.STATUS_QOS)
    ex.add_node(late)
    assert spin_until(ex, lambda: bool(got))
    assert got[-1].message.startswith("finished at t=2.000")
    ex.shutdown()


def test_slack_tether_is_reported(ros_context):
    # accelerating the deployment outward with no thrust: the straight tether would have to push
    plant, ex, log, _ = make_graph(ros_context, lambda s: Command(s.t, [0.1, 0.0, 0.0, 0.0]).to_msg(),
                                   [Parameter("end_time_s", value=1.0)])
    plant.start()
    assert spin_until(ex, lambda: any(s.message == "finished" for s in log["diag"]))
    assert plant.plant.slack_steps == 10 and plant.plant.min_tension < 0
    assert any("slack" in s.message for s in log["diag"])
    last = diagnostic_values([s for s in log["diag"] if s.name == "tsr_plant"][-1])
    assert float(last["min_tether_tension_N"]) < 0 and last["slack_steps"] == "10"
    ex.shutdown()


# --- sensors and the beads truth plant in the node ------------------------------------------------
def run_with_truth(ctx, overrides, end=3.0, controller=pd_controller, visual=False):
    """Lockstep run; returns (plant node, measured [t, x], truth [t, x], deployer [t, l0, l0_dot, T_P],
    markers, status and diagnostics)."""
    import rclpy
    from sensor_msgs.msg import JointState
    from visualization_msgs.msg import Marker

    plant, ex, log, _ = make_graph(ctx, controller, [Parameter("end_time_s", value=end), *overrides])
    if visual:
        plant.set_parameters([Parameter("publish_visualization", value=True)])
    probe = rclpy.create_node("probe", context=ctx)
    got = {"truth": [], "deployer": [], "markers": []}
    probe.create_subscription(JointState, topics.TRUTH_STATE, lambda m: got["truth"].append(
        np.concatenate([[State.from_msg(m).t], State.from_msg(m).x])), topics.STATE_QOS)
    probe.create_subscription(JointState, topics.DEPLOYER_STATE, lambda m: got["deployer"].append(
        [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec, m.position[0], m.velocity[0], m.effort[0]]),
        topics.STATE_QOS)
    probe.create_subscription(Marker, topics.TETHER_MARKER, lambda m: got["markers"].append(m), topics.VIS_QOS)
    ex.add_node(probe)
    assert spin_until(ex, lambda: plant.count_subscribers(topics.TRUTH_STATE) >= 1
                      and plant.count_subscribers(topics.DEPLOYER_STATE) >= 1)
    plant.start()
    assert spin_until(ex, lambda: plant.done, 120)
    n = plant.plant.k + 1
    spin_until(ex, lambda: len(log["states"]) >= n and len(got["truth"]) >= n and len(got["deployer"]) >= n, 5)
    ex.shutdown()
    return plant, np.array(log["states"]), np.array(got["truth"]), np.array(got["deployer"]), got["markers"], log


def test_ideal_sensor_measures_the_truth_bit_for_bit(ros_context):
    plant, meas, truth, dep, _, _ = run_with_truth(ros_context, [])
    assert meas.shape == truth.shape == (31, 7)
    assert np.array_equal(meas, truth)
    np.testing.assert_allclose(dep[:, 1:3], truth[:, [1, 2]])  # straight tether: paid out = |PC|


def test_sensor_noise_is_seeded_and_latency_delays_by_whole_periods(ros_context):
    noise = [0.01, 0.001, 1e-4, 1e-5, 1e-4, 1e-5]
    runs = []
    for seed in (7, 7, 8):
        # a domain per run: the lockstep streams are transient-local, so a previous run's writer not yet
        # cleaned up would replay its states to this run's subscribers
        with private_context() as ctx:
            runs.append(run_with_truth(ctx, [Parameter("sensor_noise_std", value=noise),
                                             Parameter("sensor_seed", value=seed)], end=2.0)[1:3])
    (m_a, t_a), (m_b, t_b), (m_c, _) = runs
    assert np.array_equal(m_a, m_b) and np.array_equal(t_a, t_b)  # same seed: bit-identical
    assert not np.array_equal(m_a[:, 1:], m_c[:, 1:])  # another seed: other noise
    err = m_a[:, 1:] - t_a[:, 1:]
    assert np.all(np.abs(err[:, 0]) > 0) and np.std(err[:, 0]) == pytest.approx(0.01, rel=0.35)

    k = 3
    plant, meas, truth, _, _, _ = run_with_truth(ros_context, [Parameter("sensor_latency_periods", value=k),
                                                               Parameter("sensor_bias", value=[0.5] + [0.0] * 5)])
    np.testing.assert_array_equal(meas[:, 0], truth[:, 0])  # stamped with the plant time
    np.testing.assert_array_equal(meas[k:, 2:], truth[:-k, 2:])  # exactly k periods late
    np.testing.assert_array_equal(meas[k:, 1], truth[:-k, 1] + 0.5)  # plus the bias
    assert np.all(meas[:k, 2:] == truth[0, 2:])  # before k samples exist: the initial state


def test_beads_plant_in_the_node_reports_tether_and_draws_every_bead(ros_context):
    overrides = [Parameter("model_variant", value="beads"), Parameter("initial_length_m", value=300.0),
                 Parameter("initial_deploy_rate_mps", value=1.0), Parameter("n_beads", value=6),
                 Parameter("tether_reference_length_m", value=300.0), Parameter("diagnostics_period_s", value=0.5)]
    plant, meas, truth, dep, markers, log = run_with_truth(ros_context, overrides, end=4.0, visual=True)
    assert plant.plant.beads is not None and plant.plant.beads.k == 6
    assert np.array_equal(meas, truth) and len(dep) == len(truth)
    # the deployer's own length and rate: paid out 300 m + 1 m/s; |PC| is the measured l
    assert dep[0, 1] == pytest.approx(300.0) and dep[-1, 2] > 0
    last = plant.plant.tether_state()
    assert dep[-1, 1] == pytest.approx(last["paid_out_length_m"])
    assert truth[-1, 1] == pytest.approx(last["chord_length_m"])
    diag = diagnostic_values([s for s in log["diag"] if s.name == "tsr_plant"][-1])
    for key in ("tension_C_N", "tension_P_N", "slack", "max_bow_m", "paid_out_length_m", "n_beads_active"):
        assert key in diag
    assert diag["n_beads_active"] == "6"
    assert markers and len(markers[-1].points) == 6 + 3  # P, 6 beads, C, B


@pytest.mark.parametrize("name, value, reason", [
    ("tether_EA_N", 0.0, "EA_N"), ("tether_EA_N", -1.0, ""), ("tether_damping_s", -0.1, ""),
    ("n_beads", 0, ""), ("n_beads", 5000, ""), ("sensor_noise_std", [0.1, -0.1, 0.0, 0.0, 0.0, 0.0], "noise_std must be >= 0"),
    ("sensor_bias", [0.0, 0.0], "needs 6 values"),
])
def test_bad_tether_and_sensor_parameters_are_refused(ros_context, name, value, reason):
    from tsr_plant.plant_node import PlantNode

    plant = PlantNode(context=ros_context, parameter_overrides=[Parameter("autostart", value=False)])
    result = plant.set_parameters([Parameter(name, value=value)])[0]
    assert not result.successful and reason in result.reason and result.reason
    plant.destroy_node()


def test_beads_nan_integration_reports_diverged_without_traceback(ros_context):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray

    def controller(state):
        if state.t >= 0.45:  # a numerical failure inside the integration
            plant.plant.beads.v_c[:] = math.nan
        return Command(state.t, [-0.02, 0.0, 0.0, 0.0]).to_msg()

    plant, ex, log, _ = make_graph(ros_context, controller, [Parameter("model_variant", value="beads"),
                                                             Parameter("end_time_s", value=2.0)])
    status = []
    probe = rclpy.create_node("status_probe", context=ros_context)
    probe.create_subscription(DiagnosticArray, topics.PLANT_STATUS, lambda m: status.extend(m.status),
                              topics.STATUS_QOS)
    ex.add_node(probe)
    plant.start()
    assert spin_until(ex, lambda: plant.done, 30)
    assert spin_until(ex, lambda: any("diverged" in s.message for s in status), 5)
    msg = [s for s in status if "diverged" in s.message][-1].message
    assert "diverged at t=0.500" in msg and "Traceback" not in msg
    assert plant.plant.k == 5  # stopped stepping
    ex.shutdown()


@pytest.fixture(autouse=True)
def _collect_nodes_of_earlier_tests():
    """Nodes of earlier tests live until the cyclic GC runs; a live one would hand its latched status to a
    later test's late subscriber. Collect them before each test (deterministic, whatever the allocations)."""
    import gc

    gc.collect()
    yield
