"""Navigation and estimate messages: round trips through nav_msgs/Odometry and geometry_msgs/WrenchStamped from
the readings and the estimator's output, and validation errors (NaN, wrong length, non-planar, wrong frame)."""
import math

import numpy as np
import pytest

from tsr_msgs_py import topics as T
from tsr_msgs_py.nav_views import ROBOT_FRAME, LineForce, Odometry
from tsr_msgs_py.views import ValidationError


def test_odometry_round_trip_and_layout():
    od = Odometry(12.5, [700.0, -650.0], [1.5, -2.0], 0.3, -0.01, pose_var=[9e-4, 9e-4, 2.5e-7],
                  twist_var=[9e-6, 9e-6, 1e-8])
    msg = od.to_msg()
    assert msg.header.frame_id == "orbital" and msg.child_frame_id == ROBOT_FRAME
    assert (msg.pose.pose.position.x, msg.pose.pose.position.y, msg.pose.pose.position.z) == (700.0, 0.0, -650.0)
    q = msg.pose.pose.orientation
    # q rotates x_o onto x_B = (cos phi, 0, -sin phi): a rotation about y
    x_b = np.array([1 - 2 * q.y**2, 0.0, -2 * q.w * q.y])
    assert np.allclose(x_b, [math.cos(0.3), 0.0, -math.sin(0.3)])
    assert msg.twist.twist.angular.y == -0.01 and msg.pose.covariance[0] == 9e-4 and msg.pose.covariance[28] == 2.5e-7
    back = Odometry.from_msg(msg)
    assert back.t == 12.5 and np.array_equal(back.r_C, od.r_C) and np.array_equal(back.v_C, od.v_C)
    assert back.phi == pytest.approx(0.3, abs=1e-15) and back.phi_dot == -0.01
    assert np.array_equal(back.pose_var, od.pose_var) and np.array_equal(back.twist_var, od.twist_var)


def test_nav_reading_and_estimate_convert():
    from tsr_controller.estimator import LineForceEstimator
    from tsr_plant.navigation import DeployerReading, NavReading

    nav = NavReading(0.0, [10.0, -1.0], [9.0, 0.1], 0.02, 0.001)
    est = LineForceEstimator().step(0.0, nav, DeployerReading(0.0, 10.0, 9.0, 0.01), [0.0, 0.0, 0.0])
    for t, r, v, ph, ph_dot in ((nav.t_s, nav.r_C, nav.v_C, nav.phi, nav.phi_dot),
                                (est.t_s, est.r_C, est.v_C, est.phi, est.phi_dot)):
        back = Odometry.from_msg(Odometry(t, r, v, ph, ph_dot).to_msg())
        assert np.array_equal(back.r_C, r) and np.array_equal(back.v_C, v)
    lf = LineForce.from_msg(LineForce(est.t_s, est.force_C).to_msg())
    assert np.array_equal(lf.force, est.force_C)


def test_line_force_round_trip():
    msg = LineForce(3.0, [-0.05, 0.012]).to_msg()
    assert (msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z) == (-0.05, 0.0, 0.012)
    assert np.array_equal(LineForce.from_msg(msg).force, [-0.05, 0.012])


@pytest.mark.parametrize("mutate, match", [
    (lambda m: setattr(m.pose.pose.position, "x", math.nan), "non-finite"),
    (lambda m: setattr(m.twist.twist.linear, "z", math.inf), "non-finite"),
    (lambda m: setattr(m.pose.pose.position, "y", 1.0), "y = 1.0 must be 0"),
    (lambda m: setattr(m.pose.pose.orientation, "x", 0.1), "rotation about y"),
    (lambda m: setattr(m.pose.pose.orientation, "w", 2.0), "rotation about y"),
    (lambda m: setattr(m.twist.twist.angular, "z", 0.1), "only the y component"),
    (lambda m: setattr(m.header, "frame_id", "map"), "frames"),
    (lambda m: setattr(m, "child_frame_id", "base_link"), "frames"),
])
def test_bad_odometry_raises_one_clear_error(mutate, match):
    msg = Odometry(1.0, [1.0, 2.0], [0.0, 0.0], 0.0, 0.0).to_msg()
    mutate(msg)
    with pytest.raises(ValidationError, match=match):
        Odometry.from_msg(msg)


@pytest.mark.parametrize("kwargs, match", [
    ({"r_C": [1.0, math.nan]}, "non-finite"), ({"v_C": [1.0]}, "expected 2 values"), ({"phi": math.inf}, "phi"),
    ({"pose_var": [1.0, -1.0, 0.0]}, "variances"), ({"twist_var": [0.0] * 4}, "expected 3"), ({"t": -1.0}, "time")])
def test_bad_odometry_values_raise(kwargs, match):
    good = dict(t=0.0, r_C=[1.0, 2.0], v_C=[0.0, 0.0], phi=0.0, phi_dot=0.0)
    with pytest.raises(ValidationError, match=match):
        Odometry(**{**good, **kwargs})


@pytest.mark.parametrize("mutate, match", [
    (lambda m: setattr(m.wrench.force, "x", math.nan), "non-finite"),
    (lambda m: setattr(m.wrench.force, "y", 0.1), "must be 0"),
    (lambda m: setattr(m.wrench.torque, "y", 0.1), "torque"),
    (lambda m: setattr(m.header, "frame_id", ""), "frame")])
def test_bad_line_force_raises(mutate, match):
    msg = LineForce(0.0, [0.0, 0.0]).to_msg()
    mutate(msg)
    with pytest.raises(ValidationError, match=match):
        LineForce.from_msg(msg)
    with pytest.raises(ValidationError, match="expected 2 values"):
        LineForce(0.0, [0.0, 0.0, 0.0])


def test_topics_are_registered_with_their_types():
    assert T.TOPIC_TYPES[T.NAV_ODOMETRY][0] == "nav_msgs/msg/Odometry"
    assert T.TOPIC_TYPES[T.ESTIMATE_ODOMETRY][0] == "nav_msgs/msg/Odometry"
    assert T.TOPIC_TYPES[T.LINE_FORCE_ESTIMATE][0] == "geometry_msgs/msg/WrenchStamped"
