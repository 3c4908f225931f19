"""What runs the TSR nodes: the `tsr-sil` runner (ROS graph), the ROS-free core loop, campaigns, reproduction
and run reports. Importing this package does not import rclpy.

    from tsr_sil import RunSpec, fly, run
    spec = RunSpec(deviation=True)           # the chapter scenario with its initial deviations
    core = fly(spec)                         # the core loop (no ROS)
    ros = run(spec)                          # the ROS graph (planner, plant, controller nodes)
    core["final_error_C_m"], ros["fuel"]     # the same RunSummary keys
"""
from .spec import Replanning, RunnerOptions, RunSpec, SpecError
from .summary import RunSummary


def fly(spec, trajectory=None, **kwargs):
    """`spec` flown by the core loop (tsr_sil.core_run.fly): a RunSummary."""
    from .core_run import fly as _fly
    return _fly(spec, trajectory, **kwargs)


def run(spec, options=None):
    """`spec` flown through the ROS graph (tsr_sil.sil.run; options: RunnerOptions): a RunSummary."""
    from .sil import run as _run
    return _run(spec, options)


__all__ = ["Replanning", "RunSpec", "RunSummary", "RunnerOptions", "SpecError", "fly", "run"]
