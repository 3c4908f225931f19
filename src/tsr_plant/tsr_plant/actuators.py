"""Actuator errors and faults between the command the plant accepts and the input its dynamics see.

Per control period, in this order (what `plant_node` does once the integrator wires it, and what
`tsr_sil.core_loop` does):
  1. command drop: with probability `command_drop_probability` the period's command is lost and the
     plant holds the last one it accepted (seeded, one draw per command, in time order);
  2. deploy acceleration: l_ddot0 -> deploy_accel_scale * l_ddot0 + deploy_accel_bias_mps2;
  3. thrust magnitude: each thruster's output is actuator_thrust_scale[i] * its command (F_Bx, F_Bz, F_M);
  4. fault: over fault_start_s <= t < fault_end_s the thruster `fault_thruster` is either scaled by
     `fault_value` (fault_mode "scale"; 0 = dead) or stuck at `fault_value` newtons ("stuck");
  5. misalignment: the F_Bx and F_Bz thrusters are rotated in the body x_B-z_B plane by
     actuator_misalignment_rad[0], [1]: F_Bx' = cos(a_x) F_Bx - sin(a_z) F_Bz, F_Bz' = sin(a_x) F_Bx + cos(a_z) F_Bz;
then the plant saturates the result to its limits (the physical bounds of the delivered input) and
integrates it; the applied command (published, and used for fuel) is that effective input.
With every value nominal (`ActuatorConfig().ideal`) the input passes through unchanged, bit for bit.

`PARAMS` is the table the plant node declares (name, default, description, range), as ROS
parameters; `config_from_values` builds the validated `ActuatorConfig` from those values.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from tsr_msgs_py.params import ParamSpec

from .model import ModelError

THRUSTERS = ("F_Bx", "F_Bz", "F_M")
FAULT_MODES = ("none", "scale", "stuck")
FAULT_THRUSTERS = ("none",) + THRUSTERS


def _table():
    return [
        ParamSpec("actuator_thrust_scale", [1.0, 1.0, 1.0],
                  "thrust magnitude scale of F_Bx, F_Bz, F_M (1 = nominal; each in [0, 10])"),
        ParamSpec("actuator_misalignment_rad", [0.0, 0.0],
                  "rotation of the F_Bx and F_Bz thrust directions in the body x_B-z_B plane [rad] "
                  "(each within +-pi/2)"),
        ParamSpec("deploy_accel_scale", 1.0, "deployer: delivered l_ddot0 = scale * command + bias", (0.0, 10.0)),
        ParamSpec("deploy_accel_bias_mps2", 0.0, "deployer: constant offset of the delivered l_ddot0 [m/s^2]",
                  (-1.0, 1.0)),
        ParamSpec("fault_thruster", "none", "thruster with a fault over the fault window", choices=FAULT_THRUSTERS),
        ParamSpec("fault_mode", "none", "none; scale: output x fault_value; stuck: output = fault_value [N]",
                  choices=FAULT_MODES),
        ParamSpec("fault_value", 0.0, "scale factor (mode scale) or stuck thrust [N] (mode stuck)", (-10.0, 10.0)),
        ParamSpec("fault_start_s", 0.0, "fault window start, simulated time [s]", (0.0, 1e7)),
        ParamSpec("fault_end_s", 1e7, "fault window end (exclusive), simulated time [s]", (0.0, 1e7)),
        ParamSpec("command_drop_probability", 0.0, "probability that a period's command is lost (the plant holds "
                  "the last one)", (0.0, 1.0)),
        ParamSpec("actuator_seed", 0, "seed of the command-drop draws (numpy PCG64)", (0, 2**31 - 1)),
    ]


# Initial rates: the plant node starts with theta_dot = phi_dot = 0; a campaign disperses them too.
def _initial_rate_table():
    return [
        ParamSpec("initial_theta_rate_radps", 0.0, "initial tether angle rate theta_dot [rad/s]", (-1.0, 1.0)),
        ParamSpec("initial_phi_rate_radps", 0.0, "initial attitude rate phi_dot [rad/s]", (-10.0, 10.0)),
    ]


PARAMS = _table()
INITIAL_RATE_PARAMS = _initial_rate_table()
NAMES = tuple(p.name for p in PARAMS)


@dataclasses.dataclass(frozen=True)
class ActuatorConfig:
    thrust_scale: tuple = (1.0, 1.0, 1.0)
    misalignment_rad: tuple = (0.0, 0.0)
    deploy_accel_scale: float = 1.0
    deploy_accel_bias_mps2: float = 0.0
    fault_thruster: str = "none"
    fault_mode: str = "none"
    fault_value: float = 0.0
    fault_start_s: float = 0.0
    fault_end_s: float = 1e7
    command_drop_probability: float = 0.0
    seed: int = 0

    def __post_init__(self):
        scale = tuple(float(v) for v in self.thrust_scale)
        mis = tuple(float(v) for v in self.misalignment_rad)
        if len(scale) != 3:
            raise ModelError(f"actuator_thrust_scale needs 3 values (F_Bx, F_Bz, F_M), got {len(scale)}")
        if len(mis) != 2:
            raise ModelError(f"actuator_misalignment_rad needs 2 values (F_Bx, F_Bz), got {len(mis)}")
        for name, vals in (("actuator_thrust_scale", scale), ("actuator_misalignment_rad", mis)):
            if not all(math.isfinite(v) for v in vals):
                raise ModelError(f"{name} must be finite, got {vals}")
        if any(not 0 <= v <= 10 for v in scale):
            raise ModelError(f"actuator_thrust_scale must be in [0, 10], got {scale}")
        if any(abs(v) > math.pi / 2 for v in mis):
            raise ModelError(f"actuator_misalignment_rad must be within +-pi/2, got {mis}")
        object.__setattr__(self, "thrust_scale", scale)
        object.__setattr__(self, "misalignment_rad", mis)
        for name in ("deploy_accel_scale", "deploy_accel_bias_mps2", "fault_value", "fault_start_s", "fault_end_s",
                     "command_drop_probability"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ModelError(f"{name}={v!r} must be a finite number")
            object.__setattr__(self, name, float(v))
        if self.deploy_accel_scale < 0:
            raise ModelError(f"deploy_accel_scale={self.deploy_accel_scale} must be >= 0")
        if self.fault_thruster not in FAULT_THRUSTERS:
            raise ModelError(f"fault_thruster={self.fault_thruster!r} is not one of {list(FAULT_THRUSTERS)}")
        if self.fault_mode not in FAULT_MODES:
            raise ModelError(f"fault_mode={self.fault_mode!r} is not one of {list(FAULT_MODES)}")
        if (self.fault_mode == "none") != (self.fault_thruster == "none"):
            raise ModelError(f"fault_mode={self.fault_mode!r} with fault_thruster={self.fault_thruster!r}: "
                             "both must be 'none' or neither")
        if self.fault_mode == "scale" and self.fault_value < 0:
            raise ModelError(f"fault_value={self.fault_value} must be >= 0 for fault_mode 'scale'")
        if self.fault_end_s < self.fault_start_s:
            raise ModelError(f"fault window [{self.fault_start_s}, {self.fault_end_s}) s is empty or reversed")
        if not 0.0 <= self.command_drop_probability <= 1.0:
            raise ModelError(f"command_drop_probability={self.command_drop_probability} must be in [0, 1]")
        if isinstance(self.seed, bool) or int(self.seed) != self.seed or self.seed < 0:
            raise ModelError(f"actuator_seed={self.seed!r} must be an integer >= 0")
        object.__setattr__(self, "seed", int(self.seed))

    @property
    def ideal(self) -> bool:
        return (self.thrust_scale == (1.0, 1.0, 1.0) and self.misalignment_rad == (0.0, 0.0)
                and self.deploy_accel_scale == 1.0 and self.deploy_accel_bias_mps2 == 0.0
                and self.fault_mode == "none" and self.command_drop_probability == 0.0)


def config_from_values(v: dict) -> ActuatorConfig:
    """ActuatorConfig from plant-node parameter values (names of PARAMS; missing ones take their default)."""
    d = {p.name: p.default for p in PARAMS}
    d.update({k: v[k] for k in NAMES if k in v})
    return ActuatorConfig(thrust_scale=tuple(d["actuator_thrust_scale"]),
                          misalignment_rad=tuple(d["actuator_misalignment_rad"]),
                          deploy_accel_scale=d["deploy_accel_scale"], deploy_accel_bias_mps2=d["deploy_accel_bias_mps2"],
                          fault_thruster=d["fault_thruster"], fault_mode=d["fault_mode"], fault_value=d["fault_value"],
                          fault_start_s=d["fault_start_s"], fault_end_s=d["fault_end_s"],
                          command_drop_probability=d["command_drop_probability"], seed=d["actuator_seed"])


class Actuators:
    """Call `accept(u)` once per received command (in time order), then `apply(t, u_hold)` per period."""

    def __init__(self, config: ActuatorConfig | None = None):
        self.config = c = config or ActuatorConfig()
        self.ideal = c.ideal
        self._rng = np.random.Generator(np.random.PCG64(c.seed))
        self._p_drop = c.command_drop_probability
        self.dropped = 0
        self._sx, self._sz, self._sm = c.thrust_scale
        ax, az = c.misalignment_rad
        self._misaligned = (ax, az) != (0.0, 0.0)
        self._cx, self._sx_a, self._cz, self._sz_a = math.cos(ax), math.sin(ax), math.cos(az), math.sin(az)
        self._fault_index = THRUSTERS.index(c.fault_thruster) + 1 if c.fault_mode != "none" else 0

    def accept(self) -> bool:
        """Whether this period's command gets through (False: dropped, hold the last one)."""
        if self._p_drop <= 0.0:
            return True
        if self._rng.random() < self._p_drop:
            self.dropped += 1
            return False
        return True

    def apply(self, t: float, u) -> tuple:
        """The input the dynamics see over [t, t + period) for the held command u (before plant saturation)."""
        if self.ideal:
            return u
        c = self.config
        out = [c.deploy_accel_scale * u[0] + c.deploy_accel_bias_mps2, self._sx * u[1], self._sz * u[2],
               self._sm * u[3]]
        i = self._fault_index
        if i and c.fault_start_s <= t < c.fault_end_s:
            out[i] = out[i] * c.fault_value if c.fault_mode == "scale" else c.fault_value
        if self._misaligned:
            fx, fz = out[1], out[2]
            out[1] = self._cx * fx - self._sz_a * fz
            out[2] = self._sx_a * fx + self._cz * fz
        return tuple(out)
