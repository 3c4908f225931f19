"""The launch-free pytest example of the README, kept here so it cannot rot."""

from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from tsr_plant.plant_node import PlantNode
from tsr_controller.controller_node import ControllerNode

def test_my_loop(ros_context):            # fixture in tests/conftest.py: a private rclpy context
    plant = PlantNode(context=ros_context, parameter_overrides=[Parameter("autostart", value=False),
                                                                Parameter("end_time_s", value=20.0)])
    ctrl = ControllerNode(context=ros_context)   # publishes the safe command until a trajectory arrives
    ex = SingleThreadedExecutor(context=ros_context)
    for n in (plant, ctrl):
        ex.add_node(n)
    while plant.count_subscribers("/tsr/state") < 1 or plant.count_publishers("/tsr/command") < 1:
        ex.spin_once(timeout_sec=0.01)
    plant.start()
    while not plant.done:
        ex.spin_once(timeout_sec=0.1)
    assert plant.timeouts == 0


def test_readme_run_spec_example(reference_plan):
    """The README's RunSpec example (on the saved plan of the reference bag, so that nothing plans twice)."""
    import tsr_sil
    from tsr_sil import RunnerOptions, RunSpec

    spec = RunSpec(deviation=True, plant_params={"mu": 0.0054}, plan_file=str(reference_plan))
    core = tsr_sil.fly(spec)
    ros = tsr_sil.run(spec, RunnerOptions(quiet=True))
    assert core["final_state"] == ros["final_state"] and core["fuel"] == ros["fuel"]
