"""A dynamically consistent reference for controller tests, made by simulating the plant model."""
import math

import numpy as np

from tsr_msgs_py.views import Trajectory
from tsr_plant import model, scenario
from tsr_plant.integrator import Stepper


def simulated_reference(duration=120.0, dt=0.1):
    step = Stepper(dt=dt, substeps=10)
    x = scenario.initial_state()
    xs, us = [x], []
    n = int(round(duration / dt))
    for k in range(n):
        t = k * dt
        u = np.array([-0.0357, 0.05 * math.sin(2 * math.pi * t / duration), -0.03 * math.cos(math.pi * t / duration),
                      0.0])
        u[3] = -1.4 * x[4] - 2.8 * x[5] + (u[2] * 0.3 - 0.6 * math.sin(x[4] - x[2]) * u[0]) / 0.2
        us.append(u)
        x = step.step(x, u)
        xs.append(x)
    us.append(us[-1])
    xs, us = np.array(xs), np.array(us)
    xd = np.array([model.xdot(a, b) for a, b in zip(xs, us)])
    return Trajectory(np.arange(n + 1) * dt, xs, us, xd, {"model": "coupled", "source": "simulated"})
