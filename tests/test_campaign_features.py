"""tsr-campaign for daily use: live progress and the stopping rule, the Dask dashboard, a pinned plan with its
hash and the code version in every row, per-run traces."""
import json
import re

import numpy as np
import pytest

from campaign_helpers import SMALL, rows, same, write
from tsr_sil import campaign, core_loop
from tsr_sil.campaign_progress import MIN_RUNS_TO_STOP, Tally
from tsr_sil.campaign_report import wilson_interval

TINY = dict(SMALL, name="tiny", runs=24, end_time_s=3.0)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    d = tmp_path_factory.mktemp("tiny")
    path = write(d, TINY)
    assert campaign.main([str(path), "--workers", "0", "--out", str(d / "ref"), "--json", "--quiet"]) == 0
    return path, rows(d / "ref")


def test_progress_shows_captured_missed_failed_the_wilson_interval_and_runs_per_s_on_stderr(tiny, tmp_path, capsys):
    out = tmp_path / "out"
    assert campaign.main([str(tiny[0]), "--workers", "0", "--out", str(out), "--json"]) == 0
    cap = capsys.readouterr()
    summary = json.loads(cap.out)  # stdout: only the summary
    last = [ln for ln in cap.err.splitlines() if ln.startswith("[tsr-campaign] 24/24")][-1]
    e = summary["estimate"]
    lo, hi = wilson_interval(e["captured"], 24)
    assert f"{e['captured']} captured, {e['missed']} missed, {e['failed']} failed" in last, last
    assert f"Wilson 95 % {lo * 100:.1f}-{hi * 100:.1f} %" in last and re.search(r"\d+\.\d\d runs/s", last), last
    assert e["captured"] + e["missed"] + e["failed"] == 24 and e["wilson95"] == [lo, hi]


def test_the_tally_stops_on_the_prefix_of_run_ids_not_on_the_order_runs_finish():
    t = Tally(0.5, truncated=False, runs=100)
    for i in range(1, 60):  # run 0 not finished yet: no prefix
        t.add({"run_id": i, "status": "ok", "final_error_C_m": 0.1})
    assert t.prefix == 0 and t.prefix_ci_width() == float("inf") and t.n == 59
    t.add({"run_id": 0, "status": "ok", "final_error_C_m": 0.9})  # a miss
    assert t.prefix == 60 and t.prefix_counts == {1: 59, 2: 1, 3: 0}
    lo, hi = wilson_interval(59, 60)
    assert t.prefix_ci_width() == hi - lo
    t.add({"run_id": 0, "status": "ok", "final_error_C_m": 0.1})  # a re-run row replaces the earlier one
    assert t.counts == {1: 60, 2: 0, 3: 0} and t.prefix_counts == {1: 60, 2: 0, 3: 0}


def test_stop_when_ci_ends_the_campaign_resumably(tiny, tmp_path, capsys):
    path = write(tmp_path, dict(TINY, runs=80))
    out = tmp_path / "out"
    assert campaign.main([str(path), "--workers", "0", "--out", str(out), "--json", "--quiet",
                          "--stop-when-ci", "0.99"]) == 0
    cap = capsys.readouterr()
    s = json.loads(cap.out)
    assert s["stopped_by_ci"] and s["ran"] == MIN_RUNS_TO_STOP and s["outstanding"] == 80 - MIN_RUNS_TO_STOP
    assert "stopped: the capture rate's Wilson 95 % interval over runs 0..29" in cap.err
    assert campaign.main([str(path), "--workers", "0", "--out", str(out), "--resume", "--json", "--quiet"]) == 0
    fresh = tmp_path / "fresh"
    assert campaign.main([str(path), "--workers", "0", "--out", str(fresh), "--json", "--quiet"]) == 0
    assert same(rows(out), rows(fresh))


def test_the_embedded_cluster_serves_the_dashboard_and_prints_its_address(tiny, tmp_path, capsys):
    out = tmp_path / "out"
    assert campaign.main([str(tiny[0]), "--workers", "1", "--out", str(out), "--runs", "2"]) == 0
    err = capsys.readouterr().err
    assert re.search(r"Dask dashboard: http://127\.0\.0\.1:\d+/status", err), err  # printed only once it answered
    assert campaign.main([str(tiny[0]), "--workers", "1", "--out", str(tmp_path / "o2"), "--runs", "2",
                          "--no-dashboard"]) == 0
    assert "dashboard" not in capsys.readouterr().err


def test_rows_carry_the_plan_hash_and_the_code_version(tiny):
    c = campaign.load_campaign(tiny[0])
    traj = core_loop.plan(campaign.plan_spec(c))
    assert {r["plan_hash"] for r in tiny[1]} == {campaign.plan_hash(traj)}
    assert {r["code_version"] for r in tiny[1]} == {campaign.code_version()}
    assert re.fullmatch(r"tsr-sil-[0-9a-f]{16}", campaign.code_version())


def test_a_pinned_plan_gives_the_same_rows_is_hashed_and_replays_from_the_copy(tiny, tmp_path, capsys):
    from tsr_sil.campaign_file import file_sha256
    c = campaign.load_campaign(tiny[0])
    plan = tmp_path / "nominal.npz"
    core_loop.plan(campaign.plan_spec(c)).save(plan)
    digest = file_sha256(plan)
    path = write(tmp_path, dict(TINY, plan="nominal.npz", plan_sha256=digest))  # relative to the campaign file
    out = tmp_path / "out"
    assert campaign.main([str(path), "--workers", "0", "--out", str(out), "--json", "--quiet"]) == 0
    assert same(rows(out), tiny[1])  # the same plan content: the same numbers
    copy = out / "plans" / f"plan-pinned-{digest[:16]}.npz"
    assert file_sha256(copy) == digest
    capsys.readouterr()
    assert campaign.main(["replay", "3", "--out", str(out), "--print-argv"]) == 0
    argv = json.loads(capsys.readouterr().out)
    assert argv[argv.index("--plan") + 1] == str(copy)
    bad = write(tmp_path, dict(TINY, plan="nominal.npz", plan_sha256="0" * 64), "bad.yaml")
    assert campaign.main([str(bad), "--workers", "0", "--out", str(tmp_path / "o2")]) == 2
    assert "differs from plan_sha256" in capsys.readouterr().err
    other = tmp_path / "other.npz"
    t = core_loop.plan(campaign.plan_spec(c))
    type(t)(t.t, t.x * (1 + 1e-12), t.u, t.xdot, t.info, t.start_time).save(other)
    moved = write(tmp_path, dict(TINY, plan="other.npz"), "moved.yaml")
    assert campaign.main([str(moved), "--workers", "0", "--out", str(out), "--resume"]) == 2  # another plan
    assert "different campaign" in capsys.readouterr().err


def test_saved_traces_are_the_flown_series(tiny, tmp_path):
    out = tmp_path / "out"
    assert campaign.main([str(tiny[0]), "--workers", "0", "--out", str(out), "--save-traces", "1", "--quiet",
                          "--ids", "2,3"]) == 0
    c = campaign.load_campaign(tiny[0])
    traj = core_loop.plan(campaign.plan_spec(c))
    seed, values = campaign.sample_run(c, 3)
    res = core_loop.fly(campaign.loop_config(c, values, seed), traj, record_y=False)
    tr = campaign.read_trace(out, 3)
    row = [r for r in rows(out) if r["run_id"] == 3][0]
    assert tr["t"].size == row["steps"] + 1 and tr["t"].dtype == np.float32
    assert np.array_equal(tr["l"], res.x[:, 0].astype(np.float32))
    assert np.array_equal(tr["cmd_F_Bz"], res.commanded[:, 2].astype(np.float32))
    assert np.isfinite(tr["tension_C_N"]).all() and (tr["tension_C_N"] > 0).mean() > 0.5
    every = tmp_path / "every"
    assert campaign.main([str(tiny[0]), "--workers", "0", "--out", str(every), "--save-traces", "--quiet",
                          "--ids", "3"]) == 0
    assert np.array_equal(campaign.read_trace(every, 3)["l"], tr["l"][::10])
    with pytest.raises(campaign.CampaignError, match="no saved trace of run 4"):
        campaign.read_trace(out, 4)
