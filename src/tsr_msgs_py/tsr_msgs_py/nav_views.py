"""Typed views of the navigation reading, the estimated robot state and the estimated line force over standard
common_interfaces messages (the style of views.py).

The motion is planar in the orbital frame's x-z plane (x along-track, z toward Earth, y = z x x completes a
right-handed frame, normal to the orbit plane), so every y component is 0:

Odometry    nav_msgs/Odometry         header.frame_id = FRAME_ID ("orbital"), child_frame_id = ROBOT_FRAME;
            (nav reading or estimate)  pose.position = (x_C, 0, z_C) [m]; orientation = rotation by phi about y,
                                      q = (0, sin(phi/2), 0, cos(phi/2)), which turns x_o into x_B = (cos phi, 0,
                                      -sin phi); twist.linear = (vx_C, 0, vz_C) [m/s] and twist.angular =
                                      (0, phi_dot, 0) [rad/s], both IN THE ORBITAL FRAME (the velocity of C
                                      relative to P; REP 105 would put the twist in the child frame);
                                      covariances: x, z, rotation-about-y entries (6x6 row-major, the rest 0).
LineForce   geometry_msgs/WrenchStamped  header.frame_id = "orbital"; wrench.force = (f_x, 0, f_z) [N], the
                                      line's force on the robot at C; torque 0 (no room for its covariance:
                                      it travels with the estimate's diagnostics if needed).
Header stamps: the simulated time the values hold for (a navigation reading: the time it was sampled).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from .views import FRAME_ID, ValidationError, _finite_vector, seconds_to_stamp, stamp_to_seconds

ROBOT_FRAME = "robot_C"  # the attachment point C, x_B along the body axis
_XZ = (0, 2)  # indices of x and z in (x, y, z)
_COV_IDX = (0, 2, 4)  # x, z, rotation about y in the 6x6 (x, y, z, rot x, rot y, rot z) covariance


def _time(t, what: str) -> float:
    if isinstance(t, bool) or not isinstance(t, (int, float, np.floating)) or not math.isfinite(t) or t < 0:
        raise ValidationError(f"{what}: time {t!r} must be finite and >= 0")
    return float(t)


def _planar(vec, what: str) -> np.ndarray:
    """(x, z) of a geometry_msgs vector/point whose y component must be 0."""
    v = _finite_vector([vec.x, vec.y, vec.z], 3, what)
    if v[1] != 0.0:
        raise ValidationError(f"{what}: y = {v[1]} must be 0 (planar motion in the orbital x-z plane)")
    return v[list(_XZ)]


def _cov6(var3) -> list[float]:
    cov = np.zeros((6, 6))
    for i, v in zip(_COV_IDX, var3):
        cov[i, i] = v
    return cov.ravel().tolist()


def _var3(cov, what: str) -> np.ndarray:
    c = _finite_vector(cov, 36, what).reshape(6, 6)
    var = np.array([c[i, i] for i in _COV_IDX])
    if np.any(var < 0):
        raise ValidationError(f"{what}: negative variance {var.tolist()}")
    return var


def angle_received(phi: float) -> float:
    """phi as a subscriber decodes it from the Odometry quaternion (to_msg, then from_msg): the ROS-free loop
    passes the navigation reading's attitude through this, so that it reads what the controller node reads."""
    return 2.0 * math.atan2(math.sin(phi / 2), math.cos(phi / 2))


@dataclasses.dataclass(frozen=True)
class Odometry:
    """C relative to P in the orbital frame at time t [s]: r_C [m], v_C [m/s], phi [rad], phi_dot [rad/s];
    variances (x, z, phi) of the pose and (vx, vz, phi_dot) of the twist [SI units squared], default 0."""

    t: float
    r_C: np.ndarray
    v_C: np.ndarray
    phi: float
    phi_dot: float
    pose_var: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    twist_var: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))

    def __post_init__(self):
        object.__setattr__(self, "t", _time(self.t, "odometry"))
        object.__setattr__(self, "r_C", _finite_vector(self.r_C, 2, "odometry r_C"))
        object.__setattr__(self, "v_C", _finite_vector(self.v_C, 2, "odometry v_C"))
        ang = _finite_vector([self.phi, self.phi_dot], 2, "odometry phi, phi_dot")
        object.__setattr__(self, "phi", float(ang[0]))
        object.__setattr__(self, "phi_dot", float(ang[1]))
        for name in ("pose_var", "twist_var"):
            var = _finite_vector(getattr(self, name), 3, f"odometry {name}")
            if np.any(var < 0):
                raise ValidationError(f"odometry {name}: variances must be >= 0, got {var.tolist()}")
            object.__setattr__(self, name, var)

    def to_msg(self):
        from nav_msgs.msg import Odometry as OdometryMsg

        msg = OdometryMsg()
        msg.header.stamp = seconds_to_stamp(self.t)
        msg.header.frame_id = FRAME_ID
        msg.child_frame_id = ROBOT_FRAME
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        p.x, p.y, p.z = float(self.r_C[0]), 0.0, float(self.r_C[1])
        q.x, q.y, q.z, q.w = 0.0, math.sin(self.phi / 2), 0.0, math.cos(self.phi / 2)
        lin, ang = msg.twist.twist.linear, msg.twist.twist.angular
        lin.x, lin.y, lin.z = float(self.v_C[0]), 0.0, float(self.v_C[1])
        ang.x, ang.y, ang.z = 0.0, float(self.phi_dot), 0.0
        msg.pose.covariance = _cov6(self.pose_var)
        msg.twist.covariance = _cov6(self.twist_var)
        return msg

    @classmethod
    def from_msg(cls, msg) -> "Odometry":
        if msg.header.frame_id != FRAME_ID or msg.child_frame_id != ROBOT_FRAME:
            raise ValidationError(f"odometry: frames {msg.header.frame_id!r} -> {msg.child_frame_id!r}, expected "
                                  f"{FRAME_ID!r} -> {ROBOT_FRAME!r}")
        q = msg.pose.pose.orientation
        qv = _finite_vector([q.x, q.y, q.z, q.w], 4, "odometry orientation")
        if qv[0] != 0.0 or qv[2] != 0.0 or abs(math.hypot(qv[1], qv[3]) - 1.0) > 1e-9:
            raise ValidationError(f"odometry orientation {qv.tolist()}: must be a unit rotation about y only")
        ang = _finite_vector([msg.twist.twist.angular.x, msg.twist.twist.angular.y, msg.twist.twist.angular.z], 3,
                             "odometry angular rate")
        if ang[0] != 0.0 or ang[2] != 0.0:
            raise ValidationError(f"odometry angular rate {ang.tolist()}: only the y component (phi_dot) may be set")
        return cls(stamp_to_seconds(msg.header.stamp), _planar(msg.pose.pose.position, "odometry position"),
                   _planar(msg.twist.twist.linear, "odometry velocity"), 2.0 * math.atan2(qv[1], qv[3]),
                   float(ang[1]), _var3(msg.pose.covariance, "odometry pose covariance"),
                   _var3(msg.twist.covariance, "odometry twist covariance"))


@dataclasses.dataclass(frozen=True)
class LineForce:
    """The line's force on the robot at C at time t [s], (f_x, f_z) [N] in the orbital frame."""

    t: float
    force: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "t", _time(self.t, "line force"))
        object.__setattr__(self, "force", _finite_vector(self.force, 2, "line force"))

    def to_msg(self):
        from geometry_msgs.msg import WrenchStamped

        msg = WrenchStamped()
        msg.header.stamp = seconds_to_stamp(self.t)
        msg.header.frame_id = FRAME_ID
        f = msg.wrench.force
        f.x, f.y, f.z = float(self.force[0]), 0.0, float(self.force[1])
        return msg

    @classmethod
    def from_msg(cls, msg) -> "LineForce":
        if msg.header.frame_id != FRAME_ID:
            raise ValidationError(f"line force: frame {msg.header.frame_id!r}, expected {FRAME_ID!r}")
        tq = msg.wrench.torque
        if _finite_vector([tq.x, tq.y, tq.z], 3, "line force torque").any():
            raise ValidationError("line force: torque must be 0 (a force at C)")
        return cls(stamp_to_seconds(msg.header.stamp), _planar(msg.wrench.force, "line force"))


DEPLOYER_JOINT = "l0"


@dataclasses.dataclass(frozen=True)
class DeployerState:
    """The deployer reading on /tsr/deployer/state (sensor_msgs/JointState, joint "l0"): position = paid-out
    length l0 [m], velocity = its rate l0_dot [m/s], effort = the line tension at the reel tension_P [N]; the
    stamp: the time it was sampled."""

    t: float
    l0: float
    l0_dot: float
    tension_P: float

    def __post_init__(self):
        object.__setattr__(self, "t", _time(self.t, "deployer"))
        v = _finite_vector([self.l0, self.l0_dot, self.tension_P], 3, "deployer l0, l0_dot, tension_P")
        for name, value in zip(("l0", "l0_dot", "tension_P"), v):
            object.__setattr__(self, name, float(value))

    def to_msg(self):
        from sensor_msgs.msg import JointState

        msg = JointState()
        msg.header.stamp = seconds_to_stamp(self.t)
        msg.header.frame_id = FRAME_ID
        msg.name = [DEPLOYER_JOINT]
        msg.position, msg.velocity, msg.effort = [self.l0], [self.l0_dot], [self.tension_P]
        return msg

    @classmethod
    def from_msg(cls, msg) -> "DeployerState":
        if list(msg.name) != [DEPLOYER_JOINT]:
            raise ValidationError(f"deployer: joints {list(msg.name)}, expected [{DEPLOYER_JOINT!r}]")
        if not (len(msg.position) == len(msg.velocity) == len(msg.effort) == 1):
            raise ValidationError("deployer: position, velocity and effort need one value each")
        return cls(stamp_to_seconds(msg.header.stamp), msg.position[0], msg.velocity[0], msg.effort[0])
