"""One table of the physical parameters, declared the same way by every node (plant, planner, controller).

Each node declares all of them: what the plant integrates is the truth, what planner and controller
declare is what they *believe*. One shared YAML (`share/tsr_plant/config/physical.yaml`, node name
`/**`) feeds every node through `--params-file`; per-node overrides model a mismatch
(`tsr-sil --param mu=0.0054` for everyone, `--plant-param mu=0.0054` for the truth only). The orbit
altitude -> orbit rate conversion lives here and nowhere else.
"""
from __future__ import annotations

from tsr_msgs_py.params import ParamSpec

from . import model
from .beads import TetherConfig

_P = model.Params()
_T = TetherConfig()
DEFAULT_ALTITUDE_M = 500e3

PHYSICAL_PARAMS = [
    ParamSpec("m_B", _P.m_B, "robot mass [kg]", (1e-3, 1e4)),
    ParamSpec("I_B", _P.I_B, "robot moment of inertia about y_B [kg m^2]", (1e-6, 1e4)),
    ParamSpec("mu", _P.mu, "tether line density [kg/m]", (0.0, 1.0)),
    ParamSpec("d", _P.d, "distance from tether attachment C to robot centre B [m]", (1e-3, 10.0)),
    ParamSpec("d_M", _P.d_M, "attitude thruster arm [m]", (1e-3, 10.0)),
    ParamSpec("orbit_altitude_m", DEFAULT_ALTITUDE_M, "circular orbit altitude; sets the orbit rate omega [m]",
              (1e5, 4e7)),
    ParamSpec("tether_EA_N", _T.EA_N, "axial stiffness E A of the line, > 0 (Kevlar 4.5 g/m: 3.125e5; beads plant) [N]",
              (0.0, 1e10)),
    ParamSpec("tether_damping_s", _T.alpha_s, "Kelvin-Voigt damping alpha, N_D = alpha EA eps_dot (beads plant) [s]",
              (0.0, 10.0)),
]
PHYSICAL_NAMES = tuple(spec.name for spec in PHYSICAL_PARAMS)


def model_params(values: dict) -> model.Params:
    """model.Params from parameter values (missing names take the defaults); ModelError with the reason."""
    get = lambda name: values.get(name, next(s.default for s in PHYSICAL_PARAMS if s.name == name))  # noqa: E731
    return model.Params(m_B=float(get("m_B")), I_B=float(get("I_B")), mu=float(get("mu")), d=float(get("d")),
                        d_M=float(get("d_M")), omega=model.circular_orbit_rate(float(get("orbit_altitude_m"))))


def defaults() -> dict:
    return {spec.name: spec.default for spec in PHYSICAL_PARAMS}
