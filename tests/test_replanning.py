"""Receding-horizon replanning (docs/replanning.md): the shared trigger rule, the controller's version selection and
lockstep wait (pure), the published tail, and closed-loop SIL runs with replanning."""
import math

import numpy as np
import pytest

from tsr_controller.tracking import TrajectoryVersions
from tsr_planner.receding import ReplanConfig, ReplanSchedule, tail_trajectory, to_ns

MS = 1_000_000
CAPTURE = to_ns(230.0)


def grid(t0_s, t1_s, period_s=0.1):
    return [k * to_ns(period_s) for k in range(round(t0_s / period_s), round(t1_s / period_s) + 1)]


# ------------------------------------------------------------------------------------------- the trigger rule
def test_schedule_triggers_at_the_first_state_of_each_period_and_stops_when_the_horizon_is_short():
    sched = ReplanSchedule(ReplanConfig(10.0, 0.5, 20.0))
    trig = [tr for t in grid(0, 230) if (tr := sched.on_state(t, CAPTURE)) is not None]
    assert [tr.trigger_ns for tr in trig] == [to_ns(10.0 * k) for k in range(1, 22)]
    assert all(tr.target_ns == tr.trigger_ns + to_ns(0.5) for tr in trig)
    assert [tr.index for tr in trig] == list(range(1, 22))
    # t_f - (200 + 0.5) = 29.5 s >= 20 s: due; t_f - 210.5 = 19.5 s < 20 s: not due, and nothing after it
    assert all(tr.due for tr in trig[:-1]) and not trig[-1].due and trig[-1].trigger_ns == to_ns(210.0)
    assert sched.stopped and sched.on_state(to_ns(220.0), CAPTURE) is None


def test_schedule_horizon_boundary_is_exact_in_nanoseconds():
    sched = ReplanSchedule(ReplanConfig(10.0, 0.0, 20.0))
    due = [tr.due for t in grid(0, 230) if (tr := sched.on_state(t, CAPTURE)) is not None]
    assert due == [True] * 21 + [False]  # 210 s: horizon exactly 20 s is due; 220 s is not


def test_schedule_off_grid_periods_gaps_and_no_plan():
    sched = ReplanSchedule(ReplanConfig(2.55, 0.0, 1.0))
    assert sched.on_state(to_ns(2.5), CAPTURE) is None
    assert sched.on_state(to_ns(2.6), CAPTURE).trigger_ns == to_ns(2.6)  # first state at or after 2.55 s
    assert sched.on_state(to_ns(20.0), CAPTURE).index == 2  # a gap: one replan, the missed ones are skipped
    assert sched.on_state(to_ns(20.1), CAPTURE) is None and sched.next_index == 8
    assert ReplanSchedule(ReplanConfig(10.0)).on_state(to_ns(10.0), None) is None  # no plan yet: nothing
    assert ReplanSchedule(ReplanConfig(0.0)).on_state(to_ns(10.0), CAPTURE) is None  # off


@pytest.mark.parametrize("kwargs, match", [({"period_s": -1.0}, "replan_period_s"),
                                           ({"period_s": 10.0, "latency_s": 10.0}, "below replan_period_s"),
                                           ({"period_s": 10.0, "latency_s": -0.1}, "replan_latency_s"),
                                           ({"period_s": 10.0, "min_horizon_s": 0.0}, "replan_min_horizon_s"),
                                           ({"period_s": math.nan}, "replan_period_s")])
def test_bad_replan_configs_are_refused_with_the_reason(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ReplanConfig(**kwargs)


# ------------------------------------------------------------------------------- version selection and waiting
class V:  # a stand-in trajectory
    def __init__(self, name):
        self.name = name


def versions(period=10.0, latency=0.0, horizon=20.0):
    tv = TrajectoryVersions(ReplanSchedule(ReplanConfig(period, latency, horizon)))
    tv.add(V("plan"), 0, CAPTURE)
    return tv


def test_newest_version_with_start_not_after_the_state_applies():
    tv = TrajectoryVersions()  # no schedule: selection only
    assert tv.on_state(0).action == "answer" and tv.on_state(0).trajectory is None
    tv.add(V("a"), 0, CAPTURE)
    tv.add(V("c"), to_ns(20.0), CAPTURE)
    tv.add(V("b"), to_ns(10.0), CAPTURE)
    assert tv.on_state(to_ns(9.9)).trajectory.name == "a"
    sel = tv.on_state(to_ns(10.0))
    assert sel.trajectory.name == "b" and sel.switched and sel.start_ns == to_ns(10.0)
    assert tv.on_state(to_ns(25.0)).trajectory.name == "c"
    assert [v[0] for v in tv.versions] == [to_ns(20.0)]  # older versions dropped once superseded
    tv.add(V("c2"), to_ns(20.0), CAPTURE)  # same start: the last received wins
    assert tv.on_state(to_ns(25.1)).trajectory.name == "c2"


def test_state_at_a_versions_start_waits_until_it_arrives():
    tv = versions(latency=0.5)
    for t in grid(0, 10.4):
        assert tv.on_state(t).action == "answer"  # the trigger at 10 s does not wait: its version starts at 10.5
    assert tv.on_state(to_ns(10.4)).trajectory.name == "plan"
    sel = tv.on_state(to_ns(10.5))
    assert sel.action == "wait" and sel.target_ns == to_ns(10.5)
    assert tv.on_state(to_ns(10.5)).action == "wait"  # asked again: still waiting
    assert tv.add(V("r1"), to_ns(10.5), CAPTURE) == "accepted"
    sel = tv.on_state(to_ns(10.5))
    assert sel.action == "answer" and sel.trajectory.name == "r1" and sel.switched
    assert tv.counts["expected"] == 1 and tv.counts["applied"] == 1


def test_a_version_that_arrives_before_its_start_is_not_waited_for():
    tv = versions(latency=0.5)
    for t in grid(0, 10.0):
        tv.on_state(t)
    tv.add(V("r1"), to_ns(10.5), CAPTURE)
    for t in grid(10.1, 10.4):
        assert tv.on_state(t).trajectory.name == "plan"  # not before its start
    assert tv.on_state(to_ns(10.5)).trajectory.name == "r1"


def test_with_zero_latency_the_trigger_state_itself_waits():
    tv = versions()
    for t in grid(0, 9.9):
        tv.on_state(t)
    assert tv.on_state(to_ns(10.0)).action == "wait"
    tv.add(V("r1"), to_ns(10.0), CAPTURE)
    assert tv.on_state(to_ns(10.0)).trajectory.name == "r1"


def test_a_failed_replan_keeps_the_current_version():
    tv = versions()
    for t in grid(0, 9.9):
        tv.on_state(t)
    assert tv.on_state(to_ns(10.0)).action == "wait"
    assert tv.fail(to_ns(10.0), "infeasible") is True
    sel = tv.on_state(to_ns(10.0))
    assert sel.action == "answer" and sel.trajectory.name == "plan" and not sel.switched
    assert tv.counts["failed"] == 1 and tv.counts["applied"] == 0
    for t in grid(10.1, 19.9):
        assert tv.on_state(t).trajectory.name == "plan"
    assert tv.on_state(to_ns(20.0)).action == "wait"  # the next replan is awaited again


def test_a_failure_announced_before_the_trigger_state_is_not_waited_for():
    tv = versions()
    for t in grid(0, 9.9):
        tv.on_state(t)
    tv.fail(to_ns(10.0), "busy")
    assert tv.on_state(to_ns(10.0)).trajectory.name == "plan" and tv.counts["failed"] == 1


def test_a_late_version_is_given_up_on_and_discarded_when_it_comes():
    tv = versions()
    for t in grid(0, 9.9):
        tv.on_state(t)
    assert tv.on_state(to_ns(10.0)).action == "wait"
    tv.give_up(to_ns(10.0))
    assert tv.on_state(to_ns(10.0)).trajectory.name == "plan"
    assert tv.add(V("late"), to_ns(10.0), CAPTURE) == "discarded"
    assert tv.on_state(to_ns(10.1)).trajectory.name == "plan"
    assert tv.counts["late"] == 1 and tv.counts["discarded"] == 1


def test_no_wait_once_the_horizon_is_too_short():
    tv = versions()
    waits = []
    for t in grid(0, 230):
        sel = tv.on_state(t)
        if sel.action == "wait":
            waits.append(t)
            tv.add(V(f"r{len(waits)}"), t, CAPTURE)
            assert tv.on_state(t).action == "answer"
    assert waits == [to_ns(10.0 * k) for k in range(1, 22)]  # 10 ... 210 s (20 s left), none at 220 s


def test_without_a_schedule_nothing_is_ever_awaited():
    tv = TrajectoryVersions()
    tv.add(V("plan"), 0, CAPTURE)
    assert all(tv.on_state(t).action == "answer" for t in grid(0, 230))


# ------------------------------------------------------------------------------------------------- the tail
@pytest.fixture(scope="module")
def base_plan():
    from tsr_planner import planner_params
    from tsr_planner.ocp import Planner
    cfg = planner_params.config_from_values(planner_params.defaults())
    return cfg, Planner(cfg).plan()


def test_the_tail_starts_at_the_target_ends_at_the_capture_time_and_continues_the_solution(base_plan):
    from tsr_msgs_py.views import Trajectory
    from tsr_planner.ocp import Planner
    from tsr_planner.receding import initial_state, trajectory_end_ns, trajectory_start_ns
    cfg, base = base_plan
    plan = base.dense(1.0)
    x10 = plan.sample(10.0)[0]
    x0, moved = initial_state(cfg, x10)
    assert moved < 1e-9  # the plan's own state is (to rounding) within the bounds
    res = Planner(cfg).replan(x0, 10.0, base)
    assert res.ok, res.reason
    tail = tail_trajectory(res, to_ns(10.0), to_ns(10.5), CAPTURE, 1.0)
    msg = tail.to_msg()
    assert trajectory_start_ns(msg) == to_ns(10.5) and trajectory_end_ns(msg) == CAPTURE
    wire = Trajectory.from_msg(msg)
    assert wire.t[0] == 0.0 and np.all(np.diff(wire.t) > 0)
    np.testing.assert_allclose(wire.x[0], res.solution.evaluate([0.5])[0][0], rtol=0, atol=1e-12)
    # without a disturbance the replanned tail is the original plan (principle of optimality), to a few mm
    for t in (10.5, 50.0, 120.0, 200.0, 229.0):
        a, b = plan.sample(t)[0], wire.sample(t - 10.5)[0]
        assert abs(a[0] - b[0]) < 0.01 and abs(a[2] - b[2]) < 1e-5 and abs(a[4] - b[4]) < 1e-4, t


def test_a_measured_state_beyond_the_attitude_bound_is_projected_onto_it(base_plan):
    from tsr_planner.receding import initial_state
    cfg, _ = base_plan
    x = np.array([100.0, 5.0, 0.1, 0.0, cfg.state_upper[4] + 3e-6, 0.0])
    xp, moved = initial_state(cfg, x)
    assert xp[4] == cfg.state_upper[4] and moved == pytest.approx(3e-6) and np.all(xp[[0, 1, 2, 3, 5]] ==
                                                                                    x[[0, 1, 2, 3, 5]])


# --------------------------------------------------------------------------------------- closed loop (in-process)
def fresh_planner_caches():
    """Forget the process-wide planner caches: a cold plan after another of the same problem goes straight to the
    remembered mesh (reuse_mesh), which can change the plan in its last bits. Comparing runs bit for bit inside
    one process needs the same cache state; separate tsr-sil processes always start fresh."""
    from tsr_planner.ocp import MESH_MEMORY, SOLVER_CACHE
    MESH_MEMORY.clear()
    SOLVER_CACHE.clear()


def run(*argv):
    from tsr_sil import sil
    return sil.run(sil.build_parser().parse_args(["--json", "--quiet", "--rate", "10", *argv]))


@pytest.fixture(scope="module")
def pd_only():
    return run()


@pytest.fixture(scope="module")
def replan_10s():
    return run("--replan-period", "10")


def test_replanning_without_disturbance_reproduces_the_original_plan(pd_only, replan_10s):
    r, p = replan_10s, pd_only
    rp = r["replanning"]
    assert rp["replan_count"] == 21 and rp["replan_failures"] == 0 and rp["late_replans"] == 0
    assert rp["versions_applied"] == 21 and rp["stopped_at_s"] == 220.0
    assert r["steps"] == p["steps"] == 2300 and r["lockstep_timeouts"] == 0
    # no drift from replanning itself: final error and fuel as without replanning
    assert r["final_error_C_m"] < 1e-3 and abs(r["final_error_C_m"] - p["final_error_C_m"]) < 1e-4
    assert r["fuel"]["total"] == pytest.approx(p["fuel"]["total"], rel=1e-4)
    assert r["fuel"]["J"] == pytest.approx(p["fuel"]["J"], rel=1e-4)
    assert r["saturation_percent"] == p["saturation_percent"]
    # the replanned references stay on the original plan: C within 1 cm, theta within 1e-5 rad
    dev = rp["max_deviation_from_plan"]
    assert dev["C_m"] < 0.01 and dev["theta_rad"] < 1e-5 and dev["phi_rad"] < 1e-4
    assert 0 < rp["replan_solve_time_s"]["p95"] <= rp["replan_solve_time_s"]["max"]


def test_lockstep_runs_with_replanning_are_bit_identical():
    fresh_planner_caches()
    first = run("--replan-period", "10", "--replan-latency", "0.5")
    fresh_planner_caches()
    again = run("--replan-period", "10", "--replan-latency", "0.5")
    assert first["replanning"]["replan_count"] == 20 and first["replanning"]["late_replans"] == 0
    for key in ("final_error_C_m", "final_error_B_m", "fuel", "saturation_percent", "max_error_theta",
                "rms_error_phi", "final_state", "slack_percent", "min_tether_tension_N", "steps"):
        assert again[key] == first[key], key
    assert again["replanning"]["max_deviation_from_plan"] == first["replanning"]["max_deviation_from_plan"]


def test_a_failed_replan_keeps_the_current_trajectory_is_reported_and_the_loop_finishes(pd_only):
    s = run("--replan-period", "30", "--replan-latency", "0.5", "--planner-param", "replan_fail_index=2")
    rp = s["replanning"]
    # 30, 60, ..., 180 s are due; at 210 s only 19.5 s would be left: replanning ends
    assert rp["replan_attempts"] == 6 and rp["replan_failures"] == 1 and rp["replan_count"] == 5
    assert rp["stopped_at_s"] == 210.0
    assert rp["controller_replan_failures"] == 1 and rp["late_replans"] == 0
    assert rp["failure_reasons"] == ["t=60.5 s: injected failure (replan_fail_index)"]
    assert s["steps"] == 2300 and s["lockstep_timeouts"] == 0 and not s["diverged"]
    assert s["final_error_C_m"] < 1e-3
    assert s["fuel"]["total"] == pytest.approx(pd_only["fuel"]["total"], rel=1e-3)


def test_core_loop_with_replanning_gives_the_ros_sil_state_stream_bit_for_bit(tmp_path):
    from tsr_sil import core_loop, sil
    from tsr_msgs_py import topics
    from tsr_msgs_py.bag import BagReader, decode
    from tsr_msgs_py.views import State

    bag = tmp_path / "sil.mcap"
    argv = ["--deviation", "--json", "--quiet", "--replan-period", "30", "--replan-latency", "0.5",
            "--bag", str(bag), "--bag-topics", topics.STATE]
    args = sil.build_parser().parse_args(argv)
    fresh_planner_caches()  # both plan the base cold from scratch
    summary = sil.run(args)
    states = np.array(sorted((s.t, *s.x) for s in (State.from_msg(decode(m)) for m in BagReader(bag).messages(
        [topics.STATE]))))
    cfg, spec = core_loop.config_from_sil_args(args)
    fresh_planner_caches()
    replanner = core_loop.Replanner(spec, ReplanConfig(30.0, 0.5, 20.0))
    res = core_loop.fly(cfg, replanner.trajectory, replanner=replanner)
    assert res.status == "ok" and summary["lockstep_timeouts"] == 0 and summary["late_replans"] == 0
    assert [e["ok"] for e in replanner.log] == [True] * 6 and summary["replan_count"] == 6
    assert states.shape == (res.t.size, 7) and np.array_equal(states[:, 0], res.t)
    assert np.array_equal(states[:, 1:], res.x), f"max |diff| {np.max(np.abs(states[:, 1:] - res.x))}"


def test_late_replans_keep_the_current_trajectory_and_the_run_matches_pd_only(pd_only):
    # every version is published 5 s (wall) after its trigger; the controller waits 0.1 s, then goes on
    s = run("--replan-period", "60", "--replan-wait", "0.1", "--planner-param", "replan_delay_s=5.0")
    rp = s["replanning"]
    assert rp["versions_applied"] == 0 and rp["late_replans"] >= 1  # 60, 120, 180 s: late, or the planner busy
    assert rp["late_replans"] + rp["controller_replan_failures"] == 3
    assert s["steps"] == 2300 and s["lockstep_timeouts"] == 0
    # the plan was flown throughout, as without replanning
    assert s["final_error_C_m"] == pytest.approx(pd_only["final_error_C_m"], rel=1e-6)
    assert s["fuel"]["total"] == pytest.approx(pd_only["fuel"]["total"], rel=1e-9)


@pytest.mark.parametrize("argv, match", [
    (["--replan-period", "-1"], "--replan-period: replan_period_s=-1.0: out of range"),
    (["--replan-period", "0.05"], "below the control period"),
    (["--replan-period", "10", "--replan-latency", "10"], "--replan-latency: 10 must be below period_s 10"),
    (["--replan-latency", "1"], "--replan-latency: needs replanning.period_s > 0"),
    (["--replan-period", "10", "--replan-latency", "nan"], "--replan-latency: replan_latency_s=nan: must be finite"),
    (["--replan-period", "10", "--replan-min-horizon", "0"], "--replan-min-horizon: replan_min_horizon_s=0.0: out of"),
    (["--replan-period", "10", "--replan-wait", "-1"], "--replan-wait: replan_wait_s=-1.0: out of range"),
])
def test_bad_replanning_options_are_refused_in_one_line_with_exit_2(argv, match, capsys):
    from tsr_sil import sil
    assert sil.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("tsr-sil: ") and match in err, err


def test_replanning_needs_the_planner(tmp_path, capsys, base_plan):
    from tsr_sil import sil
    path = tmp_path / "plan.npz"
    base_plan[1].dense(1.0).save(path)
    assert sil.main(["--plan", str(path), "--replan-period", "10"]) == 2
    assert "not with a saved plan" in capsys.readouterr().err
