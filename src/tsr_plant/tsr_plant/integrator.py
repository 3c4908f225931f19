"""Fast fixed-step integration of the model, and an adaptive CasADi (CVODES) alternative."""
from __future__ import annotations

import casadi as ca
import numpy as np

from . import model

INTEGRATORS = ("rk4", "cvodes")


class Stepper:
    """x(t + dt) under a held input u. The RK4 path calls the casadi.Function through its buffer
    interface (about 1 us per step instead of ~40 us for a numpy call)."""

    def __init__(self, variant: str = "coupled", params: model.Params | None = None, dt: float = 0.1,
                 substeps: int = 1, method: str = "rk4", rtol: float = 1e-10, atol: float = 1e-10):
        if method not in INTEGRATORS:
            raise model.ModelError(f"unknown integrator {method!r}; choose one of {INTEGRATORS}")
        if not dt > 0:
            raise model.ModelError(f"step dt={dt} must be > 0")
        self.variant, self.dt, self.method = model.check_variant(variant), float(dt), method
        self.params = params or model.Params()
        if method == "rk4":
            step = model.rk4_step(variant, int(substeps))
            z = ca.SX.sym("z", 17)
            self._packed = BufferedFunction(ca.Function("step_packed", [z], [step(z[:6], z[6:10], z[10:16], z[16])]),
                                            17, 6)
            self._in = self._packed.inputs
            self._in[10:16] = self.params.vector()
            self._in[16] = self.dt
        else:
            x, u, p = ca.SX.sym("x", 6), ca.SX.sym("u", 4), ca.SX.sym("p", 6)
            dae = {"x": x, "p": ca.vertcat(u, p), "ode": model.dynamics(variant)(x, u, p)}
            self._cvodes = ca.integrator("plant_cvodes", "cvodes", dae, 0.0, self.dt,
                                         {"abstol": atol, "reltol": rtol})

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        if self.method == "rk4":
            self._in[:6] = x
            self._in[6:10] = u
            return self._packed().copy()
        res = self._cvodes(x0=x, p=np.concatenate([u, self.params.vector()]))
        return np.asarray(res["xf"], dtype=float).reshape(6)


class BufferedFunction:
    """Call a casadi.Function of one packed input vector through its buffer interface (~1 us)."""

    def __init__(self, fn: ca.Function, n_in: int, n_out: int):
        self._fn = fn
        self.inputs = np.zeros(n_in)
        self.outputs = np.zeros(n_out)
        self._buf, self._eval = fn.buffer()
        self._buf.set_arg(0, memoryview(self.inputs))
        self._buf.set_res(0, memoryview(self.outputs))

    def __call__(self) -> np.ndarray:
        self._eval()
        return self.outputs


def tether_force_evaluator(variant: str, params: model.Params) -> "callable":
    """f(x, u) -> (tension, shear) [N] of the tether at C, buffered."""
    z = ca.SX.sym("z", 10)
    packed = BufferedFunction(ca.Function("tension_packed", [z], [model.tether_force(variant)(
        z[:6], z[6:10], params.vector())]), 10, 2)

    def evaluate(x, u):
        packed.inputs[:6] = x
        packed.inputs[6:] = u
        out = packed()
        return float(out[0]), float(out[1])

    return evaluate
