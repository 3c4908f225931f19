"""One rule per node parameter: the tables of tsr_plant.plant_params, tsr_controller.controller_params and
tsr_planner.planner_params are what the nodes declare, what `tsr-sil` checks its options with and what the
campaign (through the core loop) builds its runs from. A value one entry point refuses, all refuse."""
import contextlib
import io
import math
import subprocess
import sys

import pytest

from tsr_controller import controller_params
from tsr_planner import planner_params
from tsr_plant import plant_params, scenario
from tsr_sil import sil

TABLES = {"plant": plant_params.PARAMS, "controller": controller_params.PARAMS, "planner": planner_params.PARAMS}
OPTION = {"plant": "--plant-param", "controller": "--controller-param", "planner": "--planner-param"}


def _outside(spec):
    """A value just outside the spec's range (above it), of the spec's type."""
    lo, hi = spec.range
    if isinstance(spec.default, int):
        return int(hi) + 1
    return float(hi) + max(1.0, abs(float(hi)))


def _ranged(node):
    return [s for s in TABLES[node] if s.range is not None and not isinstance(s.default, bool)]


CASES = [(node, s) for node in TABLES for s in _ranged(node)]
IDS = [f"{node}.{s.name}" for node, s in CASES]


def _sil_refuses(option: str, name: str, value) -> str:
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        rc = sil.main([option, f"{name}={value!r}"])
    lines = err.getvalue().strip().splitlines()
    assert rc == 2 and len(lines) == 1 and "Traceback" not in err.getvalue(), (option, name, value, lines)
    return lines[0]


@pytest.mark.parametrize("node, spec", CASES, ids=IDS)
def test_a_value_outside_the_table_is_refused_by_the_table_and_by_tsr_sil(node, spec):
    from tsr_msgs_py.params import ParameterRefused, check_value

    value = _outside(spec)
    with pytest.raises(ParameterRefused, match=spec.name):
        check_value(spec, value)
    line = _sil_refuses(OPTION[node], spec.name, value)
    assert spec.name in line and "out of range" in line, line
    assert check_value(spec, spec.default) == spec.default  # the default itself passes


# the campaign sets the seeds per run from its own seed (campaign.loop_config), over plant.params
CAMPAIGN_SET = {"sensor_seed", "actuator_seed"}
CAMPAIGN_CASES = [(i, c) for i, c in zip(IDS, CASES) if c[0] in ("plant", "controller") and c[1].name not in CAMPAIGN_SET]


@pytest.mark.parametrize("node, spec", [c for _, c in CAMPAIGN_CASES], ids=[i for i, _ in CAMPAIGN_CASES])
def test_the_campaign_refuses_the_same_values(node, spec):
    from tsr_sil import campaign

    section = {"plant": "plant", "controller": "controller"}[node]
    with pytest.raises(campaign.CampaignError, match=spec.name):
        campaign.parse_campaign({"runs": 1, section: {"params": {spec.name: _outside(spec)}}})


@pytest.mark.parametrize("node", list(TABLES))
def test_the_nodes_refuse_the_same_values(ros_context, node):
    """Every ranged parameter of the node's table, out of range at start-up: the node refuses it by name."""
    from rclpy.parameter import Parameter
    from tsr_msgs_py.params import ParameterRefused

    if node == "plant":
        from tsr_plant.plant_node import PlantNode as Node
    elif node == "controller":
        from tsr_controller.controller_node import ControllerNode as Node
    else:
        from tsr_planner.planner_node import PlannerNode as Node
    assert Node.__module__.rsplit(".", 1)[0] + "." + f"{node}_params" in sys.modules  # declares the ROS-free table
    for spec in _ranged(node):
        with pytest.raises(ParameterRefused, match=spec.name):
            Node(context=ros_context, parameter_overrides=[Parameter(spec.name, value=_outside(spec))])


def test_known_inconsistencies_are_gone():
    from tsr_msgs_py.params import ParameterRefused, check_value
    from tsr_sil import campaign

    angle = next(s for s in plant_params.PARAMS if s.name == "deviation_angle_deg")
    assert angle.range == scenario.DEVIATION_ANGLE_RANGE_DEG
    assert "--deviation-angle" in _sil_refuses_argv(["--deviation-angle", "60"])
    with pytest.raises(ParameterRefused):
        check_value(angle, 60.0)
    # mu = 1e9: refused by the campaign as by tsr-sil
    assert "mu" in _sil_refuses("--plant-param", "mu", 1e9)
    with pytest.raises(campaign.CampaignError, match="mu"):
        campaign.parse_campaign({"runs": 1, "plant": {"params": {"mu": 1.0e9}}})
    # one control period: the nodes' defaults and tsr-sil's default rate are derived from it
    assert plant_params.defaults()["control_period_s"] == scenario.CONTROL_PERIOD_S
    assert controller_params.defaults()["control_period_s"] == scenario.CONTROL_PERIOD_S
    assert sil.build_parser().parse_args([]).rate == 1.0 / scenario.CONTROL_PERIOD_S
    from tsr_planner import accuracy
    assert accuracy.CONTROL_PERIOD_S is scenario.CONTROL_PERIOD_S


def _sil_refuses_argv(argv) -> str:
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        rc = sil.main(argv)
    lines = err.getvalue().strip().splitlines()
    assert rc == 2 and len(lines) == 1, lines
    return lines[0]


@pytest.mark.parametrize("argv, words", [
    (["--param", "mu_typo=0.005"], ["--param", "mu_typo"]),
    (["--plant-param", "k_pl=0.5"], ["--plant-param", "k_pl"]),
    (["--controller-param", "n_beads=3"], ["--controller-param", "n_beads"]),
    (["--planner-param", "kpl=1"], ["--planner-param", "kpl"]),
    (["--beads", "5"], ["--beads", "plant_model 'beads'"]),
    (["--bag-topics", "/nonexistent"], ["--bag-topics", "/nonexistent"]),
    (["--deviation-length", "-1.0"], ["--deviation-length"]),
])
def test_undeclared_names_and_meaningless_options_are_refused(argv, words):
    line = _sil_refuses_argv(argv)
    assert all(w in line for w in words), line


def test_a_shared_param_goes_to_every_node_that_declares_it_and_is_checked_by_each():
    args = sil.build_parser().parse_args(["--param", "mu=0.0054", "--param", "k_pl=0.3"])
    spec, _ = sil.validate(args)
    assert spec.plant_values()["mu"] == 0.0054 and spec.planner_values()["mu"] == 0.0054
    assert "k_pl" not in spec.plant_values() and spec.controller_values()["k_pl"] == 0.3
    assert spec.controller_values()["mu"] == 0.0054


def test_the_tables_and_the_core_loop_do_not_import_rclpy():
    code = ("import sys\n"
            "from tsr_sil import core_loop\n"
            "from tsr_plant import plant_params\nfrom tsr_controller import controller_params\n"
            "from tsr_planner import planner_params\n"
            "core_loop.build_plant({'mu': 0.005}, 10.0)\ncore_loop.build_tracker({'k_pl': 0.3}, None)\n"
            "planner_params.config_from_values({'tf_s': 200.0})\n"
            "assert 'rclpy' not in sys.modules, sorted(m for m in sys.modules if m.startswith('rcl'))\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr


def test_non_finite_and_wrong_types_are_refused_by_the_table():
    from tsr_msgs_py.params import ParameterRefused, check_values

    for bad in ({"mu": math.nan}, {"mu": "x"}, {"n_beads": 2.5}, {"sensor_bias": [0, "a"]}, {"apply_deviation": 1}):
        with pytest.raises(ParameterRefused):
            check_values(plant_params.PARAMS, bad)
    assert check_values(plant_params.PARAMS, {"mu": 0, "sensor_bias": [0, 0, 0, 0, 0, 1]}) == {
        "mu": 0.0, "sensor_bias": [0.0, 0.0, 0.0, 0.0, 0.0, 1.0]}
