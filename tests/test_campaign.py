"""tsr-campaign: reproducibility (in-process, 1 and 2 Dask workers, external scheduler), resume after a kill,
statistics against hand-computed cases, the sensitivity ranking, and bad input (exit 2, nothing written)."""
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from campaign_helpers import SMALL, VENV_BIN, free_port, rows, same, start_cluster, write
from tsr_sil import campaign, campaign_report, sil

SHIPPED = Path(sys.prefix) / "share" / "tsr_sil" / "config" / "chapter_dispersions.yaml"


@pytest.fixture(scope="module")
def small_file(tmp_path_factory):
    return write(tmp_path_factory.mktemp("small"), SMALL)


@pytest.fixture(scope="module")
def reference_rows(small_file, tmp_path_factory):
    """The small campaign in this process, no Dask."""
    out = tmp_path_factory.mktemp("ref") / "out"
    assert campaign.main([str(small_file), "--workers", "0", "--out", str(out), "--json"]) == 0
    return rows(out)


def test_rows_have_every_dispersed_value_and_the_metrics(reference_rows):
    assert [r["run_id"] for r in reference_rows] == list(range(6))
    r = reference_rows[0]
    for name in SMALL["dispersions"]:
        assert f"d_{name}" in r
    for col in ("seed", "status", "reason", "final_error_C_m", "final_error_B_m", "fuel_F_Bx", "fuel_F_Bz", "fuel_F_M",
                "J", "sat_F_Bz", "max_error_theta", "min_tension_N", "slack_percent"):
        assert col in r
    assert all(r["status"] == "ok" for r in reference_rows)
    assert {r["d_sensor_latency"] for r in reference_rows} <= {0, 1, 2}
    assert len({r["seed"] for r in reference_rows}) == 6


def test_a_run_is_reproducible_alone_from_its_id(small_file, reference_rows):
    c = campaign.load_campaign(small_file)
    from tsr_sil import core_loop
    traj = core_loop.plan(campaign.plan_spec(c))
    payload = dict(c.to_payload(), code_version=campaign.code_version(), plan_hash=campaign.plan_hash(traj))
    again = campaign.run_one(payload, 4, traj)
    assert same([{k: v for k, v in again.items() if k not in campaign.NONIDENTITY_COLUMNS}], [reference_rows[4]])


@pytest.mark.parametrize("workers", [1, 2])
def test_local_cluster_gives_the_same_rows(small_file, reference_rows, tmp_path, workers):
    out = tmp_path / "out"
    assert campaign.main([str(small_file), "--workers", str(workers), "--out", str(out), "--json"]) == 0
    assert same(rows(out), reference_rows)


@pytest.fixture
def external_cluster(tmp_path):
    for addr, _ in start_cluster(tmp_path):
        yield addr


def test_external_scheduler_gives_the_same_rows(small_file, reference_rows, tmp_path, external_cluster):
    out = tmp_path / "out"
    assert campaign.main([str(small_file), "--scheduler", external_cluster, "--out", str(out), "--json"]) == 0
    assert same(rows(out), reference_rows)


def test_resume_after_a_kill_skips_finished_runs_and_completes_identically(tmp_path):
    data = dict(SMALL, runs=60, end_time_s=3.0)
    path = write(tmp_path, data)
    out = tmp_path / "killed"
    proc = subprocess.Popen([str(VENV_BIN / "tsr-campaign"), str(path), "--workers", "0", "--out", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while len(campaign.ResultStore(out, None).finished_ids()) < 5 and proc.poll() is None:
            assert time.monotonic() < deadline
            time.sleep(0.05)
    finally:
        proc.kill()
        proc.wait()
    done = campaign.ResultStore(out, None).finished_ids()  # every finished run survives SIGKILL (journal)
    assert 5 <= len(done) < 60
    assert campaign.main([str(path), "--workers", "0", "--out", str(out), "--resume", "--json"]) == 0
    resumed = rows(out)
    assert [r["run_id"] for r in resumed] == list(range(60))
    fresh = tmp_path / "fresh"
    assert campaign.main([str(path), "--workers", "0", "--out", str(fresh), "--json"]) == 0
    assert same(resumed, rows(fresh))


def test_sigint_stops_a_local_cluster_campaign_keeping_finished_runs(tmp_path):
    import psutil
    path = write(tmp_path, dict(SMALL, runs=1000, end_time_s=5.0))
    out = tmp_path / "out"
    # as from a terminal: SIGINT at its default disposition (a CI job started in the background inherits it
    # ignored, and an ignored signal stays ignored across exec: Python would then never raise KeyboardInterrupt)
    with_default_sigint = [sys.executable, "-c", "import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_DFL);"
                           " os.execv(sys.argv[1], sys.argv[1:])"]
    proc = subprocess.Popen([*with_default_sigint, str(VENV_BIN / "tsr-campaign"), str(path), "--workers", "1",
                             "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    kids = []
    try:
        deadline = time.monotonic() + 90
        while not campaign.ResultStore(out, None).finished_ids():
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.1)
        kids = psutil.Process(proc.pid).children(recursive=True)
        os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does: the whole process group
        _, err = proc.communicate(timeout=180)  # generous: the machine may be shared
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, err[-2000:]
    assert "KeyboardInterrupt" not in err and "Traceback" not in err, err[-2000:]
    kept = campaign.ResultStore(out, None).finished_ids()
    assert 0 < len(kept) < 1000
    time.sleep(0.5)
    assert not [k for k in kids if k.is_running() and k.status() != psutil.STATUS_ZOMBIE]


# ------------------------------------------------------------------ statistics
def test_wilson_interval_matches_hand_computed_values():
    lo, hi = campaign_report.wilson_interval(8, 10)
    assert lo == pytest.approx(0.4902, abs=5e-5) and hi == pytest.approx(0.9433, abs=5e-5)
    lo, hi = campaign_report.wilson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.2775, abs=5e-5)
    lo, hi = campaign_report.wilson_interval(10, 10)
    assert lo == pytest.approx(0.7225, abs=5e-5) and hi == 1.0
    # 95/100 by hand: z^2/n = 0.0384146, centre = (0.95 + 0.0192073) / 1.0384146 = 0.933353,
    # half = 1.959964 sqrt(0.000475 + 0.0000960365) / 1.0384146 = 0.0451033
    lo, hi = campaign_report.wilson_interval(95, 100)
    assert lo == pytest.approx(0.888250, abs=2e-6) and hi == pytest.approx(0.978456, abs=2e-6)


def test_the_g_test_separates_a_cause_from_noise():
    rng = np.random.default_rng(0)
    x = rng.uniform(0, 1, 400)
    failed = x < 0.2
    assert campaign_report.independence_p_value(x, failed) < 1e-30
    assert campaign_report.failure_information(x, failed) > 0.5
    assert campaign_report.independence_p_value(x, rng.permutation(failed)) > 1e-3
    assert campaign_report.failure_information(["a", "b"] * 200, [True, False] * 200) == pytest.approx(
        1 - 1 / (2 * 400) / math.log(2), abs=1e-9)  # fully explained, less the Miller-Madow term


def test_percentiles_interpolate_between_order_statistics():
    p = campaign_report.percentiles([10, 1, 2, 3, 4, 5, 6, 7, 8, 9, math.nan])
    assert p == {"P50": 5.5, "P95": pytest.approx(9.55), "P99": pytest.approx(9.91)}
    assert campaign_report.percentiles([3.0]) == {"P50": 3.0, "P95": 3.0, "P99": 3.0}


def test_a_dead_thruster_is_ranked_first_by_the_sensitivity_analysis(tmp_path):
    data = {"name": "synthetic", "deviation": True, "runs": 30, "seed": 3, "end_time_s": 60.0,
            "capture_tolerance_m": 0.5,
            "dispersions": {"thrust_scale_F_Bz": {"dist": "choice", "values": [0.0, 1.0], "weights": [0.3, 0.7]},
                            "m_B": {"dist": "normal", "mean": 2.0, "std": 0.04},
                            "l0": {"dist": "normal", "mean": 1.0, "std": 0.02},
                            "sensor_noise_phi": {"dist": "uniform", "low": 0.0, "high": 5e-4},
                            "misalignment_F_Bx": {"dist": "normal", "mean": 0.0, "std": 0.0087}}}
    out = tmp_path / "out"
    assert campaign.main([str(write(tmp_path, data)), "--workers", "0", "--out", str(out), "--json"]) == 0
    assert campaign_report.main([str(out / campaign.RESULTS_DIR), "--json"]) == 0
    rep = json.loads((out / "report" / "report.json").read_text())
    table = rows(out)
    dead = [r["d_thrust_scale_F_Bz"] == 0.0 for r in table]
    assert 0 < sum(dead) < 30
    assert rep["sensitivity_ranking_by"] == "failure_information"
    assert rep["sensitivity"][0]["name"] == "thrust_scale_F_Bz"
    assert rep["sensitivity"][0]["score"] > 2 * rep["sensitivity"][1]["score"]
    assert rep["sensitivity"][0]["significant"] and not any(e["significant"] for e in rep["sensitivity"][1:])
    assert rep["successes"] == 30 - sum(dead)  # every dead-thruster run misses, every other one succeeds
    lo, hi = campaign_report.wilson_interval(rep["successes"], 30)
    assert rep["success_rate_wilson95"] == [lo, hi]
    for name in ("final_error_cdf.png", "fuel_hist.png", "final_error_scatter.png", "sensitivity.png"):
        assert (out / "report" / name).stat().st_size > 1000
    assert rep["worst_runs"][0]["dispersed"]["thrust_scale_F_Bz"] == 0.0


# ------------------------------------------------------------------ bad input
BAD = [
    ({"dispersions": {"m_bogus": 1.0}}, "unknown dispersion 'm_bogus'"),
    ({"dispersions": {"m_B": {"dist": "normal", "mean": 2.0, "std": -0.1}}}, "negative std"),
    ({"dispersions": {"m_B": {"dist": "normal", "mean": 0.1, "std": 0.05}}}, "puts mass at or below 0"),
    ({"dispersions": {"m_B": {"dist": "uniform", "low": -1.0, "high": 2.0}}}, "puts mass at or below 0"),
    ({"dispersions": {"I_B": 0.0}}, "outside its domain"),
    ({"dispersions": {"m_B": {"dist": "gamma", "k": 2}}}, "dist='gamma'"),
    ({"runs": 0}, "runs=0 must be an integer N >= 1"),
    ({"plant": {"model": "nonsense"}}, "plant model 'nonsense'"),
    ({"plant": {"params": {"bogus_param": 1}}}, "unknown plant parameter"),
    ({"colour": "red"}, "unknown key(s) ['colour']"),
]


@pytest.mark.parametrize("change,message", BAD)
def test_bad_campaign_files_give_one_line_exit_2_and_write_nothing(tmp_path, capsys, change, message):
    data = dict(SMALL, **change)
    if "dispersions" in change:
        data["dispersions"] = change["dispersions"]
    out = tmp_path / "out"
    assert campaign.main([str(write(tmp_path, data)), "--workers", "0", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err
    assert not out.exists()


def test_bad_command_lines_exit_2_and_leave_previous_results_untouched(small_file, tmp_path, capsys):
    out = tmp_path / "out"
    assert campaign.main([str(small_file), "--workers", "0", "--out", str(out), "--runs", "2", "--json"]) == 0
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file() and p.name != ".lock"}
    capsys.readouterr()
    port = free_port()  # nothing listens there
    for argv, message in [
        (["--runs", "0"], "0 must be >= 1"),
        (["--scheduler", f"tcp://127.0.0.1:{port}"], "cannot reach the Dask scheduler"),
        ([], "already holds a campaign"),  # a second run into the same directory needs --resume
    ]:
        assert campaign.main([str(small_file), "--workers", "0", "--out", str(out), *argv]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and message in err, err
    other = write(tmp_path, dict(SMALL, seed=8), "other.yaml")
    assert campaign.main([str(other), "--workers", "0", "--out", str(out), "--resume"]) == 2
    assert "different campaign" in capsys.readouterr().err
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file() and p.name != ".lock"} == before
    fresh = tmp_path / "never"
    assert campaign.main([str(small_file), "--out", str(fresh), "--scheduler", f"tcp://127.0.0.1:{port}"]) == 2
    assert not fresh.exists()
    assert campaign.main([str(tmp_path / "missing.yaml"), "--out", str(fresh)]) == 2
    assert "cannot read campaign file" in capsys.readouterr().err


def test_report_refuses_a_missing_results_file(tmp_path, capsys):
    assert campaign_report.main([str(tmp_path / "none.parquet")]) == 2
    assert "no such results" in capsys.readouterr().err


# ------------------------------------------------------------------ shipped campaign and replay
def test_the_shipped_campaign_is_installed_and_valid():
    c = campaign.load_campaign(SHIPPED)
    assert c.runs >= 1000 and c.plant_model == "coupled" and c.deviation
    assert len(c.dispersions) >= 25


@pytest.mark.parametrize("value", [1e-05, 2.5e-06, 1.0221309265974798, -3e-12, 1e+20, 0.0, -0.0, 5.0, 1.5e300])
def test_plant_param_floats_read_back_exactly_as_yaml(value):
    text = campaign._format_param(value)
    back = yaml.safe_load(text)
    assert isinstance(back, float) and back == value and math.copysign(1, back) == math.copysign(1, value), text
    assert yaml.safe_load(campaign._format_param([value, 1.0])) == [value, 1.0]


def test_replay_argv_passes_every_dispersed_value_as_a_plant_parameter(small_file, tmp_path):
    c = campaign.load_campaign(small_file)
    argv = campaign.replay_argv(c, 3, tmp_path / "plan.npz", tmp_path / "run.mcap")
    seed, values = campaign.sample_run(c, 3)
    params = dict(a.split("=", 1) for a, flag in zip(argv[1:], argv) if flag == "--plant-param")
    assert float(params["m_B"]) == values["m_B"] and float(params["initial_length_m"]) == values["l0"]
    assert yaml.safe_load(params["actuator_thrust_scale"])[1] == values["thrust_scale_F_Bz"]
    for text in params.values():  # every value reads back as tsr-sil parses it (YAML), floats exactly
        yaml.safe_load(text)
    assert int(params["sensor_latency_periods"]) == values["sensor_latency"]
    assert params.get("fault_thruster", "none") == values["fault_thruster"]
    assert "--plan" in argv and "--deviation" in argv and argv[argv.index("--bag") + 1] == str(tmp_path / "run.mcap")
    known = {a for action in sil.build_parser()._actions for a in action.option_strings}
    assert {a for a in argv if a.startswith("--")} - {"--plant-param"} <= known


def test_replay_through_the_ros_sil_reproduces_the_campaign_row(tmp_path, capsys):
    """The integrated plant node applies the same actuator model: the replayed run is the campaign's run (no
    sensor noise here, so the SIL's summary, computed on /tsr/state, is computed on the true state)."""
    from tsr_msgs_py.bag import BagReader
    data = {"name": "replay", "deviation": True, "runs": 2, "seed": 5,
            "dispersions": {"m_B": {"dist": "normal", "mean": 2.0, "std": 0.04},
                            "l0": {"dist": "normal", "mean": 1.0, "std": 0.02},
                            "theta_dot0": {"dist": "uniform", "low": -0.001, "high": 0.001},
                            "thrust_scale_F_Bz": {"dist": "normal", "mean": 1.0, "std": 0.03},
                            "misalignment_F_Bx": {"dist": "normal", "mean": 0.0, "std": 0.01},
                            "deploy_accel_bias": {"dist": "normal", "mean": 0.0, "std": 0.001},
                            "command_drop": 0.02, "fault_thruster": "F_M", "fault_mode": "scale",
                            "fault_value": 0.5, "fault_start_s": 20.0, "fault_duration_s": 10.0}}
    out = tmp_path / "out"
    assert campaign.main([str(write(tmp_path, data)), "--workers", "0", "--out", str(out), "--json"]) == 0
    row = rows(out)[1]
    capsys.readouterr()
    bag = tmp_path / "run.mcap"
    assert campaign.main(["replay", "1", "--out", str(out), "--bag", str(bag), "--json"]) == 0
    printed = capsys.readouterr()
    summary = json.loads(printed.out.strip().splitlines()[-1])
    assert "replay of run 1: PASS" in printed.err, printed.err[-2000:]
    assert sum(1 for _ in BagReader(bag).messages(["/tsr/state"])) == row["steps"] + 1
    assert summary["final_error_C_m"] == row["final_error_C_m"]
    assert summary["fuel"]["total"] == row["fuel_total"] and summary["fuel"]["J"] == row["J"]


def test_a_replay_that_differs_from_its_row_fails():
    from tsr_sil.campaign_runs import replay_verdict

    row = {"status": "ok", "final_error_C_m": 1e-4, "fuel_total": 57.9, "J": 3.28}
    same = {"final_error_C_m": 1e-4, "fuel": {"total": 57.9, "J": 3.28}}
    assert replay_verdict(row, same)[0] is True
    ok, why = replay_verdict(row, {**same, "fuel": {"total": 57.9 + 1e-12, "J": 3.28}})
    assert ok is False and "fuel_total" in why
    assert replay_verdict(None, same)[0] is None and replay_verdict({**row, "status": "failed"}, same)[0] is None


def test_a_campaign_on_the_truth_plant_disperses_the_tether(tmp_path):
    data = {"name": "truth", "deviation": True, "runs": 2, "seed": 1, "end_time_s": 5.0,
            "plant": {"model": "beads"},
            "dispersions": {"EA": {"dist": "uniform", "low": 2.0e4, "high": 8.0e4},
                            "alpha": {"dist": "uniform", "low": 0.0, "high": 0.05}}}
    out = tmp_path / "out"
    assert campaign.main([str(write(tmp_path, data)), "--workers", "0", "--out", str(out), "--json"]) == 0
    table = rows(out)
    assert [r["status"] for r in table] == ["ok", "ok"], [r["reason"] for r in table]
    assert all(math.isfinite(r["min_tension_N"]) for r in table)
