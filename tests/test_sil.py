"""The closed loop, launch-free: planner, plant and controller in one process."""
import json
import math

import pytest

from tsr_sil import sil



def run(*argv):
    return sil.run(sil.build_parser().parse_args(["--json", *argv]))


@pytest.fixture(scope="module")
def closed_loop():
    return run("--deviation")


def test_closed_loop_from_the_chapter_deviations_converges(closed_loop):
    s = closed_loop
    assert s["final_error_C_m"] < 0.5
    assert s["final_error_B_m"] < 0.5 + 0.3
    assert s["max_error_l"] == pytest.approx(0.1, rel=0.05)  # the initial deviation
    assert s["max_error_theta"] >= math.radians(5) * 0.95
    assert abs(s["final_error_l"]) < 0.01 * 0.1 and abs(s["final_error_theta"]) < 0.01 * math.radians(5)
    assert s["settling_time_s"] < 0.5 * s["tf_s"]
    assert s["plan"]["status"] == "success"
    assert s["steps"] == round(s["tf_s"] * 10)
    assert s["lockstep_timeouts"] == 0 and s["rejected_commands"] == 0  # a clean lockstep run
    json.dumps(s)  # the summary is plain JSON


def test_two_in_process_runs_give_identical_summaries(closed_loop):
    again = run("--deviation")
    for key in ("final_error_C_m", "final_error_B_m", "fuel", "saturation_percent", "max_error_theta",
                "rms_error_phi", "final_state"):
        assert again[key] == closed_loop[key], key


def test_plan_flown_open_loop_on_its_own_model_ends_near_the_capture_point():
    s = run("--controller", "open-loop")
    assert s["final_error_C_m"] < 5.0  # 10 Hz zero-order hold of u*, no feedback at all
    assert s["final_error_C_to_plan_end_m"] == pytest.approx(s["final_error_C_m"], abs=1e-3)


def test_saturation_from_a_large_deviation_is_handled():
    s = run("--deviation", "--deviation-length", "5.0")
    assert s["saturation_percent"]["l_ddot0"] > 0.0
    assert s["controller_clipped_percent"]["l_ddot0"] > 0.0
    assert s["final_error_C_m"] < 0.5


def test_a_plan_with_a_tension_floor_keeps_the_tether_taut_in_closed_loop(closed_loop):
    assert closed_loop["slack_percent"] > 10.0  # the chapter's unconstrained plan slackens the tether
    s = run("--deviation", "--min-tension", "0.01")
    assert s["slack_percent"] == 0.0 and s["min_tether_tension_N"] > 0.0
    assert s["final_error_C_m"] < 0.5
