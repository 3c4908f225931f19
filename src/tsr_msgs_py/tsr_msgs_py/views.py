"""Typed views of the TSR state, command and trajectory over standard common_interfaces messages.

State       sensor_msgs/JointState   name = STATE_JOINTS, position = [l, theta, phi],
                                      velocity = [l_dot, theta_dot, phi_dot]
Command     sensor_msgs/JointState   name = COMMAND_NAMES, effort = [l_ddot0, F_Bx, F_Bz, F_M]
Trajectory  trajectory_msgs/JointTrajectory  joint_names = STATE_JOINTS; each point: positions,
            velocities, accelerations (3 each, from the model) and effort = u* (4 values)
The header stamp of state and command is the simulated time they hold for; a command answers the
state with the same stamp. A trajectory's header stamp is the time its t = 0 refers to.
"""
from __future__ import annotations

import bisect
import dataclasses
import functools
import math
from typing import Mapping, Sequence

import numpy as np

FRAME_ID = "orbital"
STATE_JOINTS = ("tether_length", "tether_angle", "attitude")
COMMAND_NAMES = ("deploy_acceleration", "thrust_body_x", "thrust_body_z", "thrust_attitude")


class ValidationError(ValueError):
    """A message or value does not describe a valid TSR quantity; the message says what is wrong."""


def _finite_vector(values, n: int, what: str) -> np.ndarray:
    try:
        arr = np.asarray(values, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"{what}: not numeric ({exc})") from None
    if arr.shape != (n,):
        raise ValidationError(f"{what}: expected {n} values, got {arr.size}")
    bad = [i for i in range(n) if not math.isfinite(arr[i])]
    if bad:
        raise ValidationError(f"{what}: non-finite value(s) at index {bad}: {arr[bad].tolist()}")
    return arr


def _check_names(names: Sequence[str], expected: Sequence[str], what: str) -> None:
    if tuple(names) != tuple(expected):
        raise ValidationError(f"{what}: names {list(names)} do not match the expected {list(expected)}")


def stamp_to_seconds(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def seconds_to_stamp(t: float):
    from builtin_interfaces.msg import Time

    if not math.isfinite(t) or t < 0:
        raise ValidationError(f"time {t} must be finite and >= 0")
    ns = int(round(t * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def stamp_to_nanoseconds(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


@dataclasses.dataclass(frozen=True)
class State:
    """x = [l, l_dot, theta, theta_dot, phi, phi_dot] at simulated time t [s]."""

    t: float
    x: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "x", _finite_vector(self.x, 6, "state"))
        if not math.isfinite(self.t) or self.t < 0:
            raise ValidationError(f"state: time {self.t} must be finite and >= 0")

    def to_msg(self):
        from sensor_msgs.msg import JointState

        msg = JointState()
        msg.header.stamp = seconds_to_stamp(self.t)
        msg.header.frame_id = FRAME_ID
        msg.name = list(STATE_JOINTS)
        msg.position = [float(self.x[0]), float(self.x[2]), float(self.x[4])]
        msg.velocity = [float(self.x[1]), float(self.x[3]), float(self.x[5])]
        return msg

    @classmethod
    def from_msg(cls, msg) -> "State":
        _check_names(msg.name, STATE_JOINTS, "state")
        pos = _finite_vector(msg.position, 3, "state position")
        vel = _finite_vector(msg.velocity, 3, "state velocity")
        return cls(stamp_to_seconds(msg.header.stamp), np.array([pos[0], vel[0], pos[1], vel[1], pos[2], vel[2]]))


@dataclasses.dataclass(frozen=True)
class Command:
    """u = [l_ddot0, F_Bx, F_Bz, F_M] for the state at simulated time t [s]."""

    t: float
    u: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "u", _finite_vector(self.u, 4, "command"))
        if not math.isfinite(self.t) or self.t < 0:
            raise ValidationError(f"command: time {self.t} must be finite and >= 0")

    def to_msg(self):
        from sensor_msgs.msg import JointState

        msg = JointState()
        msg.header.stamp = seconds_to_stamp(self.t)
        msg.header.frame_id = FRAME_ID
        msg.name = list(COMMAND_NAMES)
        msg.effort = [float(v) for v in self.u]
        return msg

    @classmethod
    def from_msg(cls, msg) -> "Command":
        _check_names(msg.name, COMMAND_NAMES, "command")
        return cls(stamp_to_seconds(msg.header.stamp), _finite_vector(msg.effort, 4, "command effort"))


@dataclasses.dataclass(frozen=True)
class Trajectory:
    """A planned trajectory: times t [s] (N,), states x* (N, 6), inputs u* (N, 4), state rates (N, 6).

    `info` carries metadata (model variant, cost, solver status, ...) as plain strings/numbers.
    `start_time` is the simulated time that t = 0 refers to.
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    xdot: np.ndarray | None = None
    info: Mapping[str, object] = dataclasses.field(default_factory=dict)
    start_time: float = 0.0

    def __post_init__(self):
        t = np.asarray(self.t, dtype=float).reshape(-1)
        n = t.size
        if n < 2:
            raise ValidationError(f"trajectory: needs at least 2 points, got {n}")
        if not np.all(np.isfinite(t)):
            raise ValidationError("trajectory: non-finite time")
        if np.any(np.diff(t) <= 0):
            i = int(np.argmax(np.diff(t) <= 0))
            raise ValidationError(f"trajectory: times not strictly increasing at index {i + 1} ({t[i]} -> {t[i + 1]})")
        x = np.asarray(self.x, dtype=float)
        u = np.asarray(self.u, dtype=float)
        if x.shape != (n, 6):
            raise ValidationError(f"trajectory: states must have shape ({n}, 6), got {x.shape}")
        if u.shape != (n, 4):
            raise ValidationError(f"trajectory: inputs must have shape ({n}, 4), got {u.shape}")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(u))):
            raise ValidationError("trajectory: non-finite state or input value")
        if self.xdot is not None:
            xd = np.asarray(self.xdot, dtype=float)
            if xd.shape != (n, 6) or not np.all(np.isfinite(xd)):
                raise ValidationError(f"trajectory: state rates must be finite with shape ({n}, 6)")
            object.__setattr__(self, "xdot", xd)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "u", u)
        object.__setattr__(self, "info", dict(self.info))

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """x*(t), u*(t) at trajectory time t, held at the ends (arrays; see `Sampler` for the interpolation)."""
        smp = self.sampler
        return np.array(smp.state(t)), np.array(smp.input(t))

    @functools.cached_property
    def sampler(self) -> "Sampler":
        """The trajectory's `Sampler` (built once: the controller asks it every period)."""
        return Sampler(self)

    def to_msg(self):
        from builtin_interfaces.msg import Duration
        from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

        msg = JointTrajectory()
        msg.header.stamp = seconds_to_stamp(self.start_time)
        msg.header.frame_id = FRAME_ID
        msg.joint_names = list(STATE_JOINTS)
        xd = self.xdot
        for i in range(self.t.size):
            p = JointTrajectoryPoint()
            x = self.x[i]
            p.positions = [float(x[0]), float(x[2]), float(x[4])]
            p.velocities = [float(x[1]), float(x[3]), float(x[5])]
            if xd is not None:
                p.accelerations = [float(xd[i, 1]), float(xd[i, 3]), float(xd[i, 5])]
            p.effort = [float(v) for v in self.u[i]]
            ns = int(round(float(self.t[i]) * 1e9))
            p.time_from_start = Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
            msg.points.append(p)
        return msg

    @classmethod
    def from_msg(cls, msg, info: Mapping[str, object] | None = None) -> "Trajectory":
        _check_names(msg.joint_names, STATE_JOINTS, "trajectory")
        n = len(msg.points)
        if n < 2:
            raise ValidationError(f"trajectory: needs at least 2 points, got {n}")
        t = np.empty(n)
        x = np.empty((n, 6))
        u = np.empty((n, 4))
        has_acc = all(len(p.accelerations) == 3 for p in msg.points)
        xd = np.empty((n, 6)) if has_acc else None
        for i, p in enumerate(msg.points):
            t[i] = p.time_from_start.sec + p.time_from_start.nanosec * 1e-9
            pos = _finite_vector(p.positions, 3, f"trajectory point {i} positions")
            vel = _finite_vector(p.velocities, 3, f"trajectory point {i} velocities")
            x[i] = [pos[0], vel[0], pos[1], vel[1], pos[2], vel[2]]
            u[i] = _finite_vector(p.effort, 4, f"trajectory point {i} effort (inputs)")
            if xd is not None:
                acc = _finite_vector(p.accelerations, 3, f"trajectory point {i} accelerations")
                xd[i] = [vel[0], acc[0], vel[1], acc[1], vel[2], acc[2]]
        return cls(t, x, u, xd, info or {}, stamp_to_seconds(msg.header.stamp))

    # --- file format (npz): t, x, u, xdot, info_json; what `tsr-plan --out` writes -------------
    def save(self, path, **extra_arrays) -> None:
        import json

        arrays = {"t": self.t, "x": self.x, "u": self.u, "start_time": np.array(self.start_time)}
        if self.xdot is not None:
            arrays["xdot"] = self.xdot
        arrays["info_json"] = np.array(json.dumps(self.info, default=_json_default))
        for key, value in extra_arrays.items():
            arrays[key] = np.asarray(value)
        with open(path, "wb") as fh:
            np.savez(fh, **arrays)

    @classmethod
    def load(cls, path) -> "Trajectory":
        import json

        try:
            data = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise ValidationError(f"trajectory file {path}: cannot read ({exc})") from None
        missing = {"t", "x", "u"} - set(data.files)
        if missing:
            raise ValidationError(f"trajectory file {path}: missing arrays {sorted(missing)}")
        info = json.loads(str(data["info_json"])) if "info_json" in data.files else {}
        xdot = data["xdot"] if "xdot" in data.files else None
        start = float(data["start_time"]) if "start_time" in data.files else 0.0
        return cls(data["t"], data["x"], data["u"], xdot, info, start)




class Sampler:
    """The reference sampling of a trajectory, on Python floats (one implementation: `Trajectory.sample`, the
    controller's tracker and the metrics all use it; a 6-vector through numpy would cost ~1 us per operation).

    state(t): cubic Hermite on (value, rate) where rates are known, else linear; input(t): linear (never outside
    the range of the neighbouring samples, so bounds hold); both held at the ends. t is trajectory time.
    """

    def __init__(self, trajectory: "Trajectory"):
        self.t = [float(v) for v in trajectory.t]
        self.x = [tuple(float(v) for v in row) for row in trajectory.x]
        self.u = [tuple(float(v) for v in row) for row in trajectory.u]
        self.xd = None if trajectory.xdot is None else [tuple(float(v) for v in row) for row in trajectory.xdot]
        self.start_time = float(trajectory.start_time)
        self.t_end = self.t[-1]

    def state(self, t: float) -> tuple:
        """x*(t) (6 floats)."""
        tt = self.t
        if t <= tt[0]:
            return self.x[0]
        if t >= tt[-1]:
            return self.x[-1]
        k = bisect.bisect_right(tt, t) - 1
        t0 = tt[k]
        h = tt[k + 1] - t0
        s = (t - t0) / h
        xa, xb = self.x[k], self.x[k + 1]
        if self.xd is None:
            a = 1 - s
            return (a * xa[0] + s * xb[0], a * xa[1] + s * xb[1], a * xa[2] + s * xb[2],
                    a * xa[3] + s * xb[3], a * xa[4] + s * xb[4], a * xa[5] + s * xb[5])
        # Hermite basis on s in [0, 1]; the rate terms scale with the interval h
        s2, s3 = s**2, s**3
        h00, h10 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s
        h01, h11 = -2 * s3 + 3 * s2, s3 - s2
        ha, hb = h10 * h, h11 * h
        da, db = self.xd[k], self.xd[k + 1]
        return (h00 * xa[0] + ha * da[0] + h01 * xb[0] + hb * db[0],
                h00 * xa[1] + ha * da[1] + h01 * xb[1] + hb * db[1],
                h00 * xa[2] + ha * da[2] + h01 * xb[2] + hb * db[2],
                h00 * xa[3] + ha * da[3] + h01 * xb[3] + hb * db[3],
                h00 * xa[4] + ha * da[4] + h01 * xb[4] + hb * db[4],
                h00 * xa[5] + ha * da[5] + h01 * xb[5] + hb * db[5])

    def input(self, t: float) -> tuple:
        """u*(t) (4 floats)."""
        tt = self.t
        if t <= tt[0]:
            return self.u[0]
        if t >= tt[-1]:
            return self.u[-1]
        k = bisect.bisect_right(tt, t) - 1
        t0 = tt[k]
        s = (t - t0) / (tt[k + 1] - t0)
        ua, ub = self.u[k], self.u[k + 1]
        a = 1 - s
        return (a * ua[0] + s * ub[0], a * ua[1] + s * ub[1], a * ua[2] + s * ub[2], a * ua[3] + s * ub[3])
def _json_default(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serializable: {type(value).__name__}")


def diagnostic_values(status) -> dict[str, str]:
    """KeyValue list of a diagnostic_msgs/DiagnosticStatus as a dict."""
    return {kv.key: kv.value for kv in status.values}


def make_diagnostic_status(name: str, level: int, message: str, values: Mapping[str, object], hardware_id="tsr"):
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

    st = DiagnosticStatus()
    st.level = bytes([level])  # byte fields take bytes
    st.name = name
    st.message = message
    st.hardware_id = hardware_id
    st.values = [KeyValue(key=str(k), value=_format_value(v)) for k, v in values.items()]
    return st


def _format_value(v) -> str:
    if isinstance(v, float):
        return repr(v)
    return str(v)


def make_diagnostic_array(stamp_s: float, statuses):
    from diagnostic_msgs.msg import DiagnosticArray

    arr = DiagnosticArray()
    arr.header.stamp = seconds_to_stamp(max(0.0, stamp_s))
    arr.status = list(statuses)
    return arr


DIAG_OK, DIAG_WARN, DIAG_ERROR, DIAG_STALE = 0, 1, 2, 3
