"""Plant benchmarks (JSON lines): model evaluation, one RK4 step, plant node steps per second."""
import json
import os
import statistics
import time

import numpy as np

from tsr_plant import model, scenario
from tsr_plant.integrator import Stepper

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # never multicast on the machine's network


def per_call_us(fn, n=20000, repeats=5):
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        times.append((time.perf_counter() - t0) / n * 1e6)
    return statistics.median(times)


def main():
    x, u = scenario.initial_state(deviation=True), np.array([-0.05, 0.01, 0.02, 0.001])
    p = model.Params().vector()
    f = model.dynamics("coupled")
    print(json.dumps({"bench": "model_eval_numpy_api", "us_per_call": round(per_call_us(lambda: model.xdot(x, u)), 2)}))
    print(json.dumps({"bench": "model_eval_casadi_function", "us_per_call": round(per_call_us(lambda: f(x, u, p)), 2)}))
    for sub in (1, 10):
        s = Stepper(substeps=sub)
        print(json.dumps({"bench": "rk4_step", "substeps": sub, "us_per_call": round(per_call_us(lambda: s.step(x, u)), 2),
                          "target_us": 20.0}))
    print(json.dumps(plant_node_steps_per_second()))


def plant_node_steps_per_second(end_time=200.0):
    """Free-running plant (as fast as possible) against an in-process command echo."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState

    from tsr_msgs_py import topics
    from tsr_msgs_py.views import Command, State
    from tsr_plant.plant_node import PlantNode

    os.environ.setdefault("ROS_DOMAIN_ID", str(55 + os.getpid() % 45))
    rclpy.init()
    out = {}
    for mode in ("free", "lockstep"):
        plant = PlantNode(parameter_overrides=[Parameter("autostart", value=False), Parameter("timing_mode", value=mode),
                                               Parameter("real_time_factor", value=0.0),
                                               Parameter("end_time_s", value=end_time)])
        echo = rclpy.create_node("echo")
        pub = echo.create_publisher(JointState, topics.COMMAND, topics.COMMAND_QOS)
        echo.create_subscription(JointState, topics.STATE,
                                 lambda m: pub.publish(Command(State.from_msg(m).t, [-0.03, 0, 0, 0]).to_msg()),
                                 topics.STATE_QOS)
        ex = SingleThreadedExecutor()
        ex.add_node(plant)
        ex.add_node(echo)
        while plant.count_subscribers(topics.STATE) < 1 or plant.count_publishers(topics.COMMAND) < 1:
            ex.spin_once(timeout_sec=0.01)
        t0 = time.perf_counter()
        plant.start()
        while not plant.done:
            ex.spin_once(timeout_sec=0.1)
        wall = time.perf_counter() - t0
        out[f"{mode}_steps_per_s"] = round(plant.plant.k / wall, 1)
        ex.shutdown()
        plant.destroy_node()
        echo.destroy_node()
    rclpy.shutdown()
    return {"bench": "plant_node_vs_echo", "control_period_s": 0.1, **out}


if __name__ == "__main__":
    main()
