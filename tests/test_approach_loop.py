"""The approaches in the core loop: tether-aware with the line-force estimator in the loop captures on the truth
plant; the controller receives only the sensors' outputs; --approach refusals are one line, exit 2."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tsr_plant.navigation import (TYPICAL_DEPLOYER_NOISE_STD, TYPICAL_NAV_NOISE_STD, DeployerReading, NavReading,
                                  NavSensor, NavSensorConfig, truth_from_plant)

import tsr_sil
from tsr_sil import approaches, core_loop
from tsr_sil.spec import Replanning, RunSpec, SpecError

TSR_SIL = str(Path(sys.executable).with_name("tsr-sil"))
NOISE = {"nav_noise_std": list(TYPICAL_NAV_NOISE_STD), "deployer_noise_std": list(TYPICAL_DEPLOYER_NOISE_STD)}


@pytest.fixture(scope="module")
def tether_aware_n20():
    """The full 230 s approach + 20 s hold on beads N = 20, from the chapter's deviations, typical sensor noise
    (N = 10 misses at t_f: 1.9 m, docs/approach.md section 8; this is the smallest string it captures on)."""
    return tsr_sil.fly(RunSpec(plant_model="beads", beads=20, approach="tether-aware", deviation=True,
                               sensors=NOISE, sensor_seed=0))


def test_tether_aware_with_the_estimator_captures_on_beads(tether_aware_n20):
    s = tether_aware_n20
    cap = s["capture"]
    assert s["status"] == "ok" and s["completed"]
    assert cap["tf_s"] == 230.0 and s["tf_s"] == 230.0
    assert cap["error_C_at_tf_m"] < 0.25, cap  # measured 0.011 m (docs/approach.md section 8)
    assert cap["max_error_C_hold_m"] < 0.25 and cap["error_C_end_m"] < 0.25, cap
    assert s["captured"] is True
    assert s["sim_time_s"] == pytest.approx(250.0)
    assert 40.0 < cap["fuel_to_tf_Ns"] < s["fuel"]["total"] < 80.0
    assert s["plan"] == {} and s["max_error_l"] is None  # no chapter plan was made or tracked


def test_capture_needs_the_error_at_tf_too(tether_aware_n20):
    from tsr_sil import summary
    s = tether_aware_n20
    spec = RunSpec.from_dict(s["spec"]).replace(capture_tolerance_m=max(1e-4, 0.5 * s["capture"]["error_C_at_tf_m"]))
    t = np.array([0.0, 230.0, 250.0])
    x = np.tile(np.array(s["final_state"]), (3, 1))
    cap = summary.capture_check(spec, t, x, 230.0)
    assert cap["error_C_at_tf_m"] == pytest.approx(cap["error_C_end_m"])
    assert summary.capture_check(spec, t, x, 231.0)["error_C_at_tf_m"] is None  # t_f not on the grid: no verdict


class _Spy:
    """An approach that records what the core loop hands it and answers the safe command."""

    needs_navigation = True
    seen: list = []

    def __init__(self, spec, trajectory, **_kw):
        self.mode = "tracking"

    def command(self, t_ns, inputs):
        _Spy.seen.append(inputs)
        return (0.0, 0.0, 0.0, 0.0)


def _spy_factory(spec, trajectory, **kw):
    return _Spy(spec, trajectory, **kw)


_spy_factory.uses_plan = False


def test_the_controller_receives_only_sensor_outputs():
    approaches.register("spy-test", _spy_factory)
    try:
        _Spy.seen.clear()
        s = tsr_sil.fly(RunSpec(plant_model="beads", beads=5, approach="spy-test", deviation=True, end_time_s=2.0,
                                sensors={"nav_noise_std": [0.01] * 6, "nav_latency_periods": 2}, sensor_seed=3))
    finally:
        approaches.APPROACHES.pop("spy-test")
    assert s["status"] == "ok" and len(_Spy.seen) == 21
    allowed = (int, tuple, NavReading, DeployerReading, type(None))
    for inp in _Spy.seen:
        assert isinstance(inp, core_loop.PeriodInputs)
        for name in ("t_ns", "y", "nav", "deployer", "previous_command", "line_force_C"):
            assert isinstance(getattr(inp, name), allowed), (name, type(getattr(inp, name)))
        assert inp.line_force_C is None  # no load cell unless the controller declares needs_load_cell
    late = _Spy.seen[10]
    assert late.nav.t_s == pytest.approx(late.t_ns * 1e-9 - 0.2)  # the latency reaches the controller, stamped
    assert late.deployer.t_s == pytest.approx(late.t_ns * 1e-9)


def test_the_navigation_readings_are_the_sensors_for_the_same_seed():
    """The core loop's readings equal a NavSensor configured from the same plant values, sampled on the truth."""
    from tsr_plant import plant_params
    values = {**plant_params.defaults(), "nav_noise_std": [0.03] * 6, "sensor_seed": 7}
    a = NavSensor(plant_params.nav_sensor_config_from_values(values))
    b = NavSensor(NavSensorConfig(nav_noise_std=(0.03,) * 6, seed=7))
    plant, _s, _a = core_loop.build_plant({"model_variant": "beads", "n_beads": 5}, 1.0)
    ra, rb = a.measure_plant(plant), b.measure_plant(plant)
    assert np.array_equal(ra[0].vector(), rb[0].vector()) and np.array_equal(ra[1].vector(), rb[1].vector())
    assert not np.array_equal(ra[0].vector(), truth_from_plant(plant)[0].vector())


def test_the_adapter_runs_on_readings_alone():
    from tsr_controller.approach import estimated
    ctrl = estimated.build("free-flyer", 100.0)
    nav = NavReading(0.0, [20.0, 0.0], [10.0, 0.0], 0.0, 0.0)
    dep = DeployerReading(0.0, 20.3, 10.0, 0.05)
    u = ctrl.command(0, nav, dep)
    assert u.shape == (4,) and np.all(np.isfinite(u)) and np.all(np.abs(u[1:]) <= 0.2 + 1e-12)
    u2 = ctrl.command(100_000_000, NavReading(0.1, [21.0, 0.0], [10.0, 0.0], 0.0, 0.0),
                      DeployerReading(0.1, 21.3, 10.0, 0.05))
    assert np.all(np.isfinite(u2)) and ctrl.estimator.nav_updates == 2


def test_approach_specs_refuse_what_they_do_not_use():
    with pytest.raises(SpecError, match="approach"):
        RunSpec(approach="tether-aware", replanning=Replanning(period_s=10.0))
    with pytest.raises(SpecError, match="approach"):
        RunSpec(approach="no-such-approach")
    assert not approaches.uses_plan("tether-aware") and approaches.uses_plan("chapter")
    assert approaches.end_time_s(RunSpec(approach="free-flyer", tf_s=300.0)) == 320.0


@pytest.mark.parametrize("args,named", [
    (["--approach", "nope"], "--approach"),
    (["--approach", "tether-aware-loadcell", "--processes"], "--approach tether-aware-loadcell"),
    (["--approach", "tether-aware", "--replan-period", "10"], "--approach"),
])
def test_tsr_sil_approach_refusals_are_one_line_exit_2(args, named):
    r = subprocess.run([TSR_SIL, *args], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and named in lines[0] and "Traceback" not in r.stderr, r.stderr


def test_the_truth_campaign_file_parses_and_its_runs_are_approach_specs(tmp_path):
    from tsr_sil.campaign_dispersions import sample_run
    from tsr_sil.campaign_runs import load_campaign, run_spec
    path = Path(tsr_sil.__file__).parent.parent / "src" / "tsr_sil" / "config" / "truth_dispersions.yaml"
    if not path.exists():  # installed package: the share directory's copy is not on this path
        path = Path(__file__).parent.parent / "src" / "tsr_sil" / "config" / "truth_dispersions.yaml"
    c = load_campaign(path)
    assert c.approach == "tether-aware" and c.plant_model == "beads" and c.runs >= 200
    seed, values = sample_run(c, 5)
    spec = run_spec(c, values, seed)
    assert spec.approach == "tether-aware" and spec.beads == 20 and spec.tf_s == 230.0
    assert len(spec.sensors["nav_noise_std"]) == 6 and spec.sensors["nav_noise_std"][0] > 0
    r = subprocess.run([str(Path(sys.executable).with_name("tsr-campaign")), str(path), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "approach_campaign" in r.stderr, r.stderr


def test_the_ros_runner_refuses_the_load_cell_idealization():
    """tether-aware and free-flyer fly the ROS graph (tests/test_ros_approach.py); the perfect load cell at C reads
    the truth plant, which no node shares: the core loop only."""
    from tsr_sil import sil
    with pytest.raises(sil.UsageError, match="load cell"):
        sil.run(RunSpec(approach="tether-aware-loadcell"))
