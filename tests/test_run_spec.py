"""tsr_sil.RunSpec: one description of a run, validated on construction, JSON round trip; `tsr_sil.fly` (core
loop) and `tsr_sil.run` (ROS graph) fly it and return the same RunSummary keys and, on the same spec, the same
final state and fuel bit for bit."""
import json
import pickle
import subprocess
import sys

import pytest

import tsr_sil
from tsr_sil import Replanning, RunnerOptions, RunSpec, SpecError
from tsr_sil import approaches, sil, summary


def test_defaults_and_json_round_trip():
    spec = RunSpec(deviation=True, plant_params={"mu": 0.005}, sensors={"sensor_noise_std": [0.0, 0, 1e-5, 0, 0, 0]},
                   actuators={"fault_thruster": "F_M", "fault_mode": "scale", "fault_value": 0.5}, sensor_seed=3,
                   replanning=Replanning(period_s=10.0, latency_s=1.0))
    text = json.dumps(spec.to_dict(), allow_nan=False)
    back = RunSpec.from_dict(json.loads(text))
    assert back == spec and back.to_dict() == spec.to_dict()
    assert pickle.loads(pickle.dumps(spec)) == spec and hash(back) == hash(spec)
    with pytest.raises(TypeError):
        spec.plant_params["mu"] = 1.0  # frozen all the way down
    assert spec.plant_values()["mu"] == 0.005 and spec.plant_values()["sensor_seed"] == 3
    assert spec.controller_values()["replan_period_s"] == 10.0 and spec.planner_values()["replan_latency_s"] == 1.0


@pytest.mark.parametrize("kwargs, field", [
    ({"deviation_angle_deg": 60.0}, "deviation_angle_deg"),
    ({"deviation_length_m": -1.0}, "deviation_length_m"),
    ({"rate_hz": 0.0}, "rate_hz"),
    ({"params": {"mu": 1e9}}, "params"),
    ({"plant_params": {"mu_typo": 0.1}}, "plant_params"),
    ({"controller_params": {"n_beads": 3}}, "controller_params"),
    ({"planner_params": {"tf_s": -5.0}}, "planner_params"),
    ({"plant_params": {"deploy_accel_min": 0.5}}, "plant_params"),  # a cross check of the plant (min > max)
    ({"plant_params": {"sensor_seed": 1}}, "plant_params"),  # a field of its own
    ({"controller_params": {"control_period_s": 0.05}}, "controller_params"),  # one period: rate_hz
    ({"beads": 5}, "beads"),
    ({"sensors": {"sensor_typo": 1}}, "sensors"),
    ({"actuators": {"command_drop_probability": 2.0}}, "actuators"),
    ({"approach": "no-such-approach"}, "approach"),  # not registered
    ({"replanning": Replanning(period_s=10.0, latency_s=10.0)}, "replanning.latency_s"),
    ({"tf_s": 1e9}, "tf_s"),
    ({"controller": "pid"}, "controller"),
])
def test_bad_specs_are_refused_naming_the_field(kwargs, field):
    with pytest.raises(SpecError) as info:
        RunSpec(**kwargs)
    assert info.value.field == field and isinstance(info.value, ValueError)


def test_from_dict_refuses_unknown_fields_and_wrong_shapes():
    for data in ({"deviaton": True}, {"replanning": {"period": 1}}, {"plant_params": [1, 2]}, ["x"]):
        with pytest.raises(SpecError):
            RunSpec.from_dict(data)


def test_spec_from_args_is_the_cli():
    args = sil.build_parser().parse_args(["--deviation", "--plant-param", "sensor_seed=5", "--plant-param",
                                          "fault_thruster=F_Bz", "--plant-param", "fault_mode=stuck", "--plant-param", "mu=0.005", "--param", "m_B=2.1",
                                          "--rate", "20", "--controller", "open-loop"])
    spec = sil.spec_from_args(args)
    assert spec == RunSpec(deviation=True, sensor_seed=5, actuators={"fault_thruster": "F_Bz", "fault_mode": "stuck"},
                           plant_params={"mu": 0.005}, params={"m_B": 2.1}, rate_hz=20.0, controller="open-loop")
    assert spec.controller_values()["k_pl"] == 0.0 and spec.controller_values()["control_period_s"] == 0.05


def test_an_approach_is_picked_through_the_registry(reference_plan):
    """A registered factory gets (spec, trajectory) and is asked command(t_ns, y) for every state."""
    from tsr_sil import core_run

    calls = []

    class Coast:
        def __init__(self, spec, trajectory):
            self.spec = spec

        def command(self, t_ns, y):
            calls.append(t_ns)
            return (0.0, 0.0, 0.0, 0.0)

    approaches.register("coast-test", Coast)
    try:
        spec = RunSpec(approach="coast-test", plan_file=str(reference_plan), end_time_s=1.0)
        out = tsr_sil.fly(spec)
        assert calls == [k * 100_000_000 for k in range(11)]
        assert out["status"] == "ok" and out["fuel"]["total"] == 0.0 and out["approach"] == "coast-test"
        assert core_run is not None
    finally:
        del approaches.APPROACHES["coast-test"]
    with pytest.raises(SpecError):
        RunSpec(approach="coast-test")


def test_fly_does_not_import_rclpy(reference_plan):
    code = ("import sys, tsr_sil\n"
            f"s = tsr_sil.fly(tsr_sil.RunSpec(deviation=True, plan_file={str(reference_plan)!r}, end_time_s=5.0))\n"
            "assert s['steps'] == 50, s['steps']\n"
            "assert 'rclpy' not in sys.modules, sorted(m for m in sys.modules if m.startswith('rcl'))\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr


@pytest.fixture(scope="module")
def both(reference_plan):
    spec = RunSpec(deviation=True, plan_file=str(reference_plan))
    return spec, tsr_sil.fly(spec), tsr_sil.run(spec, RunnerOptions(quiet=True))


def test_fly_and_run_give_the_same_keys_and_bit_identical_final_state_and_fuel(both):
    spec, core, ros = both
    assert isinstance(core, summary.RunSummary) and isinstance(ros, summary.RunSummary)
    assert set(core) == set(ros) == set(summary.KEYS)
    assert core["runner"] == "core" and ros["runner"] == "ros" and ros["lockstep_timeouts"] == 0
    assert core["final_state"] == ros["final_state"]
    assert core["fuel"] == ros["fuel"]
    for key in ("final_error_C_m", "final_error_B_m", "saturation_percent", "max_error_theta", "rms_error_l",
                "max_position_error_C_m", "settling_time_s", "min_tether_tension_N", "slack_percent", "steps",
                "sim_time_s", "plan_fuel", "dropped_commands", "spec", "plant_param", "tf_s"):
        assert core[key] == ros[key], key
    assert core["spec"] == spec.to_dict()


def test_help_is_grouped_and_states_each_default_once():
    text = sil.build_parser().format_help()
    for group in ("scenario:", "control:", "plan:", "replanning", "runner:", "output:"):
        assert group in text
    assert "(default: None)" not in text and "(default: False)" not in text
    blocks = text.split("\n  --")
    assert all(b.count("default") <= 1 for b in blocks), [b for b in blocks if b.count("default") > 1]


def test_a_run_that_fails_while_starting_leaves_no_ros_context_behind(monkeypatch, reference_plan):
    """Before: an executor that failed to start (faulthandler under a captured stderr) left rclpy initialized
    and every later run in the process failed with 'Context.init() must only be called once'."""
    import rclpy
    import rclpy.experimental

    def broken(*_args, **_kwargs):
        raise RuntimeError("executor broken")

    monkeypatch.setattr(rclpy.experimental, "EventsExecutor", broken)
    with pytest.raises(RuntimeError, match="executor broken"):
        tsr_sil.run(RunSpec(plan_file=str(reference_plan)), RunnerOptions(quiet=True, graph_check_s=0.0))
    assert not rclpy.ok()


def test_no_import_circles_in_the_runner_package():
    """Every `from . import x` / `from .x import y` (also inside functions) of tsr_sil, as a graph: acyclic.
    (campaign and campaign_report are being split by another change and are left out here.)"""
    import ast
    from pathlib import Path

    pkg = Path(tsr_sil.__file__).parent
    modules = {p.stem for p in pkg.glob("*.py")} - {"__init__", "campaign", "campaign_report"}
    graph = {}
    for mod in modules:
        deps = set()
        for node in ast.walk(ast.parse((pkg / f"{mod}.py").read_text())):
            if isinstance(node, ast.ImportFrom) and node.level == 1:
                deps |= {node.module.split(".")[0]} if node.module else {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("tsr_sil."):
                deps.add(node.module.split(".")[1])
        graph[mod] = deps & modules
    state = {}

    def visit(m, path):
        state[m] = "open"
        for d in graph[m]:
            assert state.get(d) != "open", f"import circle: {' -> '.join(path + [m, d])}"
            if d not in state:
                visit(d, path + [m])
        state[m] = "done"

    for m in sorted(graph):
        if m not in state:
            visit(m, [])
