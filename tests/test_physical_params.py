"""One source for the physical parameters: every node declares them, one YAML feeds all, overrides per node."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from rclpy.parameter import Parameter

from tsr_plant import model
from tsr_plant.physical_params import PHYSICAL_NAMES, model_params

TSR_PLAN = str(Path(sys.executable).with_name("tsr-plan"))


def test_model_params_convert_the_altitude_once():
    p = model_params({"orbit_altitude_m": 800e3, "mu": 0.005})
    assert p.omega == model.circular_orbit_rate(800e3) and p.mu == 0.005 and p.m_B == model.Params().m_B
    with pytest.raises(model.ModelError, match="m_B"):
        model_params({"m_B": -1.0})


def test_every_node_declares_the_physical_table_and_uses_it(ros_context):
    from tsr_controller.controller_node import ControllerNode
    from tsr_planner.planner_node import PlannerNode
    from tsr_plant.plant_node import PlantNode

    override = [Parameter("mu", value=0.0054), Parameter("m_B", value=2.5)]
    plant = PlantNode(context=ros_context, parameter_overrides=[Parameter("autostart", value=False), *override])
    ctrl = ControllerNode(context=ros_context, parameter_overrides=override)
    planner = PlannerNode(context=ros_context, parameter_overrides=override)
    try:
        for node in (plant, ctrl, planner):
            assert all(node.has_parameter(n) for n in PHYSICAL_NAMES), node.get_name()
        assert plant.config.params.mu == 0.0054 and plant.config.params.m_B == 2.5
        assert ctrl.law.params.mu == 0.0054 and ctrl.law.params.m_B == 2.5
        from tsr_planner.planner_node import config_from_values
        cfg = config_from_values({n: planner.get_parameter(n).value for n in PHYSICAL_NAMES})
        assert cfg.params.mu == 0.0054 and cfg.params.m_B == 2.5
    finally:
        for node in (plant, ctrl, planner):
            node.destroy_node()


def test_tsr_plan_with_a_different_tether_density_plans_differently(tmp_path):
    env = dict(os.environ)
    out = {}
    for mu in ("0.0045", "0.0054"):
        res = subprocess.run([TSR_PLAN, "--json", "--quiet", "--param", f"mu={mu}"], capture_output=True, text=True,
                             env=env, timeout=300)
        assert res.returncode == 0, res.stderr
        out[mu] = json.loads(res.stdout)
    assert out["0.0054"]["status"] == "success"
    assert out["0.0054"]["cost"] > out["0.0045"]["cost"] * 1.01  # a heavier line needs more thrust


def test_tsr_plan_refuses_a_bad_physical_parameter():
    res = subprocess.run([TSR_PLAN, "--param", "mu=-1"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and "mu" in res.stderr and len(res.stderr.strip().splitlines()) == 1
