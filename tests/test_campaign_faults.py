"""tsr-campaign under faults: a killed Dask scheduler, a second campaign on the same --out, damaged result files,
workers running other code, and the bad inputs that used to give tracebacks (one line, exit 2 now)."""
import json
import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from campaign_helpers import SMALL, VENV_BIN, free_port, rows, same, start_cluster, write
from tsr_sil import campaign, campaign_report
from tsr_sil.campaign_store import ResultStore, arrow_schema

TINY = dict(SMALL, name="tiny", runs=24, end_time_s=3.0)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """(campaign file, rows of the undisturbed campaign, flown in this process)."""
    d = tmp_path_factory.mktemp("tiny")
    path = write(d, TINY)
    assert campaign.main([str(path), "--workers", "0", "--out", str(d / "ref"), "--json", "--quiet"]) == 0
    return path, rows(d / "ref")


def _wait_for_rows(out: Path, n: int, proc, limit_s: float = 180.0) -> None:
    deadline = time.monotonic() + limit_s
    while len(ResultStore(out, None).finished_ids()) < n:
        assert proc.poll() is None, "the campaign ended before the fault"
        assert time.monotonic() < deadline, "no rows came"
        time.sleep(0.05)


# ------------------------------------------------------------------ infrastructure failures
def test_a_killed_scheduler_leaves_runs_outstanding_never_failed_and_resume_completes_them(tmp_path):
    path = write(tmp_path, dict(TINY, runs=150))
    out = tmp_path / "out"
    cluster = start_cluster(tmp_path, workers=1)
    addr, procs = next(cluster)
    try:
        proc = subprocess.Popen([str(VENV_BIN / "tsr-campaign"), "run", str(path), "--scheduler", addr, "--out",
                                 str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            _wait_for_rows(out, 3, proc)
            procs["scheduler"].kill()  # kill -9 of the scheduler mid-campaign
            _, err = proc.communicate(timeout=300)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    finally:
        cluster.close()
    assert proc.returncode == 1, err[-2000:]
    assert "outstanding" in err and "--resume" in err and "Traceback" not in err, err[-2000:]
    kept = rows(out)
    assert 3 <= len(kept) < 150 and all(r["status"] != "failed" for r in kept), [r["reason"] for r in kept][:3]
    n_out = int(err.split(" run(s) outstanding")[0].rsplit(" ", 1)[-1])
    assert n_out == 150 - len(kept)
    assert campaign.main([str(path), "--workers", "0", "--out", str(out), "--resume", "--json", "--quiet"]) == 0
    fresh = tmp_path / "fresh"
    assert campaign.main([str(path), "--workers", "0", "--out", str(fresh), "--json", "--quiet"]) == 0
    assert same(rows(out), rows(fresh))


def test_a_killed_worker_loses_no_run_and_changes_no_row(tmp_path):
    """kill -9 of one of two workers: Dask gives its tasks to the other; every run has its row, as undisturbed."""
    path = write(tmp_path, dict(TINY, runs=80))
    out = tmp_path / "out"
    cluster = start_cluster(tmp_path, workers=2)
    addr, procs = next(cluster)
    try:
        proc = subprocess.Popen([str(VENV_BIN / "tsr-campaign"), "run", str(path), "--scheduler", addr, "--out",
                                 str(out), "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            _wait_for_rows(out, 3, proc)
            procs["workers"][0].kill()
            _, err = proc.communicate(timeout=300)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    finally:
        cluster.close()
    assert proc.returncode == 0 and "Traceback" not in err, err[-2000:]
    fresh = tmp_path / "fresh"
    assert campaign.main([str(path), "--workers", "0", "--out", str(fresh), "--json", "--quiet"]) == 0
    assert same(rows(out), rows(fresh))


def test_a_worker_running_other_code_is_refused(tiny, tmp_path, capsys):
    """A worker importing a tsr_sil whose source differs (one comment) has another code version."""
    import tsr_sil
    alt = tmp_path / "alt"
    shutil.copytree(Path(tsr_sil.__file__).parent, alt / "tsr_sil")
    with open(alt / "tsr_sil" / "campaign_runs.py", "a") as fh:
        fh.write("\n# another build\n")
    cluster = start_cluster(tmp_path, workers=1, worker_env={"PYTHONPATH": str(alt)})
    addr, _ = next(cluster)
    try:
        out = tmp_path / "out"
        assert campaign.main([str(tiny[0]), "--scheduler", addr, "--out", str(out), "--quiet"]) == 2
        err = capsys.readouterr().err
        assert "run other code" in err and err.count("\n") == 1, err
        assert not (out / "results.parquet").exists()
    finally:
        cluster.close()


def test_a_worker_whose_code_differs_is_refused_by_the_task_too(tiny):
    """The check inside each task (a worker that joins after the start): the runs are not flown."""
    from tsr_sil import campaign_runs, core_loop
    c = campaign.load_campaign(tiny[0])
    traj = core_loop.plan(campaign.plan_spec(c))
    payload = dict(c.to_payload(), code_version="tsr-sil-0000000000000000", plan_hash=campaign.plan_hash(traj))
    with pytest.raises(RuntimeError, match="runs code"):
        campaign_runs.run_chunk(payload, [0], traj)
    payload = dict(c.to_payload(), code_version=campaign.code_version(), plan_hash="0" * 16)
    with pytest.raises(RuntimeError, match="another plan"):
        campaign_runs.run_chunk(payload, [0], traj)


def test_a_second_campaign_on_the_same_out_is_refused(tiny, tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time; from tsr_sil.campaign_store import OutLock\n"
                               f"with OutLock({str(out)!r}):\n print('held', flush=True); time.sleep(120)"],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        assert campaign.main([str(tiny[0]), "--workers", "0", "--out", str(out), "--quiet"]) == 2
        err = capsys.readouterr().err
        assert "in use by another tsr-campaign" in err and f"pid {holder.pid}" in err and err.count("\n") == 1, err
        assert not (out / "results.parquet").exists() and not (out / "journal.jsonl").exists()
    finally:
        holder.kill()
        holder.wait()
    assert campaign.main([str(tiny[0]), "--workers", "0", "--out", str(out), "--quiet", "--runs", "2"]) == 0


# ------------------------------------------------------------------ damaged results
def _damaged_store(tiny, tmp_path) -> Path:
    """A store of the tiny campaign holding: a valid part (runs 0-7), a truncated part (8-11), an empty file,
    a foreign Parquet file, a part with run_id as text, and a journal with one valid row (12), bad lines and a
    cut last line."""
    c = campaign.load_campaign(tiny[0])
    out = tmp_path / "out"
    ref_rows = {r["run_id"]: r for r in tiny[1]}
    store = ResultStore(out, arrow_schema(c), c.runs)
    full = [dict(ref_rows[i], wall_s=0.0, cpu_s=0.0, worker="w") for i in range(c.runs)]
    assert campaign.main([str(tiny[0]), "--workers", "0", "--out", str(out), "--quiet", "--runs", str(c.runs),
                          "--ids", "0"]) == 0  # campaign.json, plan, campaign.yaml as a real campaign leaves them
    for p in store.parts():
        p.unlink()
    store.append(full[0:8])
    store.append(full[8:12])
    parts = store.parts()
    data = parts[1].read_bytes()
    parts[1].write_bytes(data[: len(data) // 2])
    (store.dir / "part-99999999999999999997-empty.parquet").write_bytes(b"")
    pq.write_table(pa.table({"x": [1, 2]}), store.dir / "part-99999999999999999998-foreign.parquet")
    bad_types = pa.table({"run_id": ["13"], "status": ["ok"]})
    pq.write_table(bad_types, store.dir / "part-99999999999999999999-textids.parquet")
    good = json.dumps({k: full[12].get(k) for k in arrow_schema(c).names})
    store.journal.write_text("\n".join([
        good, json.dumps(dict(json.loads(good), run_id="abc")), json.dumps(dict(json.loads(good), run_id=999)),
        json.dumps(dict(json.loads(good), status=5)), "{not json", good[:40]]))
    return out


def test_damaged_parts_and_journal_lines_are_named_in_one_line_and_their_runs_fly_again(tiny, tmp_path, capsys):
    out = _damaged_store(tiny, tmp_path)
    capsys.readouterr()
    assert campaign.main([str(tiny[0]), "--workers", "0", "--out", str(out), "--resume", "--json", "--quiet"]) == 0
    cap = capsys.readouterr()
    summary = json.loads(cap.out)
    lines = [ln for ln in cap.err.splitlines() if ln.startswith("tsr-campaign:")]
    assert len(lines) == 2, cap.err  # one line for the parts moved aside, one for the ignored journal lines
    for needle in ("empty", "foreign", "textids", "run_id 'abc'", "run_id 999 outside 0..23", "not JSON"):
        assert needle in cap.err, (needle, cap.err)
    assert summary["skipped_finished"] == 9  # runs 0-7 (valid part) and 12 (valid journal line): kept
    assert summary["ran"] == 24 - 9
    assert same(rows(out), tiny[1])
    assert len(list((out / "quarantine").iterdir())) == 4


def test_the_report_names_parts_it_cannot_read_and_reports_the_rest(tiny, tmp_path, capsys):
    out = _damaged_store(tiny, tmp_path)
    capsys.readouterr()
    assert campaign.main(["report", str(out / "results.parquet"), "--json"]) == 0
    cap = capsys.readouterr()
    assert json.loads(cap.out)["runs"] == 8 and "ignored" in cap.err and cap.err.count("\n") == 1, cap.err


def test_retry_failed_flies_failed_rows_again(tiny, tmp_path, capsys):
    c = campaign.load_campaign(tiny[0])
    out = tmp_path / "out"
    assert campaign.main([str(tiny[0]), "--workers", "0", "--out", str(out), "--quiet"]) == 0
    store = ResultStore(out, arrow_schema(c), c.runs)
    bad = dict(tiny[1][3], status="failed", reason="RuntimeError: injected", final_error_C_m=float("nan"))
    store.record(bad)
    store.flush()
    assert rows(out)[3]["status"] == "failed"  # the latest row of a run id is the run's row
    capsys.readouterr()
    assert campaign.main([str(tiny[0]), "--workers", "0", "--out", str(out), "--resume", "--json", "--quiet"]) == 0
    assert json.loads(capsys.readouterr().out)["ran"] == 0  # a failed row is a result: --resume keeps it
    assert campaign.main([str(tiny[0]), "--workers", "0", "--out", str(out), "--retry-failed", "--json",
                          "--quiet"]) == 0
    assert json.loads(capsys.readouterr().out)["ran"] == 1
    assert same(rows(out), tiny[1])


def test_run_ids_fly_only_those_runs_with_the_campaigns_numbers(tiny, tmp_path, capsys):
    out = tmp_path / "out"
    assert campaign.main([str(tiny[0]), "--workers", "0", "--out", str(out), "--ids", "3,17,5-6", "--json",
                          "--quiet"]) == 0
    got = rows(out)
    assert [r["run_id"] for r in got] == [3, 5, 6, 17]
    assert same(got, [tiny[1][i] for i in (3, 5, 6, 17)])
    assert campaign.main([str(tiny[0]), "--workers", "0", "--out", str(out), "--ids", "24"]) == 2
    assert "outside 0..23" in capsys.readouterr().err


# ------------------------------------------------------------------ bad input: one line, exit 2, nothing written
LAUGHS = "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"{chr(98 + i)}: &{chr(98 + i)} [{', '.join(['*' + chr(97 + i)] * 9)}]\n" for i in range(8)) + "name: *i\n"

BAD_TEXT = [
    (LAUGHS, "YAML aliases"),
    ("runs: 5\nruns: 6\n", "duplicate key 'runs'"),
    ("capture_tolerance_m: .inf\n", "numbers must be finite"),
    ("end_time_s: .inf\n", "numbers must be finite"),
    ("deviation: 'no'\n", "deviation='no' must be true or false"),
    ("name: ../evil\n", "plain file name"),
    ("name: /tmp/evil\n", "plain file name"),
    ("name: a..b\n", "plain file name"),
    ("runs: 1e23\n", "runs=1e+23 must be an integer"),
    ("runs: 20000000\n", "at most 10000000"),
    ("plant: {params: [1, 2]}\n", "plant.params must be a mapping"),
    ("plant: {params: text}\n", "plant.params must be a mapping"),
    ("controller: {params: [1]}\n", "controller.params must be a mapping"),
    ("planner: {tf_s: -5}\n", "planner.tf_s=-5 must be > 0"),
    ("seed: '7'\n", "seed='7' must be an integer"),
    ("plant: {rate_hz: '10'}\n", "plant.rate_hz='10' must be a finite number"),
    ("{dispersions: {m_B: {dist: normal, mean: .nan, std: 0.1}}}\n", "numbers must be finite"),
]


@pytest.mark.parametrize("text,message", BAD_TEXT, ids=[m for _, m in BAD_TEXT])
def test_bad_campaign_text_is_one_line_exit_2(tmp_path, capsys, text, message):
    path = tmp_path / "c.yaml"
    path.write_text(text)
    out = tmp_path / "out"
    assert campaign.main([str(path), "--workers", "0", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err and len(err) < 600, err
    assert not out.exists()


def test_a_binary_campaign_file_is_one_line_exit_2(tmp_path, capsys):
    path = tmp_path / "c.yaml"
    path.write_bytes(bytes(range(256)) * 4)
    assert campaign.main([str(path), "--workers", "0", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "not a text (UTF-8) file" in err and err.count("\n") == 1


def test_yaml_1_1_and_1_2_number_forms_are_both_numbers():
    from tsr_sil import campaign_file
    for text, value in [("5.0e4", 5.0e4), ("1e-3", 1e-3), ("1.0e+1", 10.0), ("2.5E2", 250.0), ("7", 7), ("+.5e1", 5.0)]:
        c = campaign_file.parse_campaign(campaign_file.yaml_load(f"end_time_s: {text}\nruns: 1\n"))
        assert c.end_time_s == value, text
    assert campaign_file.yaml_load("x: 5.0e4")["x"] == 5.0e4
    assert campaign_file.yaml_load("x: -.5e1")["x"] == -5.0
    assert campaign_file.yaml_load("x: '5.0e4'")["x"] == "5.0e4"  # quoted: a string
    assert campaign_file.yaml_load("x: no")["x"] is False  # YAML 1.1 bools, unquoted


def test_runs_bounded_on_the_command_line(tiny, tmp_path, capsys):
    assert campaign.main([str(tiny[0]), "--workers", "0", "--out", str(tmp_path / "o"), "--runs", "1000000000"]) == 2
    err = capsys.readouterr().err
    assert "must be <= 1e+07" in err and err.count("\n") == 1 and not (tmp_path / "o").exists()


def test_a_campaign_of_ten_million_runs_does_not_build_its_id_list(tiny, tmp_path, capsys):
    """--runs 10^7 with --ids: the pending runs are generated, never listed (ids 0..10^7-1 would be 80 MB+)."""
    out = tmp_path / "o"
    assert campaign.main([str(tiny[0]), "--workers", "0", "--out", str(out), "--runs", "10000000", "--ids", "9999999",
                          "--json", "--quiet"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["ran"] == 1 and s["runs"] == 10_000_000 and [r["run_id"] for r in rows(out)] == [9999999]


@pytest.mark.parametrize("kind", ["file", "under_file", "proc"])
def test_bad_out_is_one_line_exit_2(tiny, tmp_path, capsys, kind):
    target = tmp_path / "f"
    target.write_text("x")
    out = {"file": target, "under_file": target / "sub", "proc": Path("/proc/x/y")}[kind]
    assert campaign.main([str(tiny[0]), "--workers", "0", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--out" in err, err
    assert target.read_text() == "x"


def test_report_out_under_proc_is_one_line_exit_2(tiny, tmp_path, capsys):
    out = tmp_path / "o"
    assert campaign.main([str(tiny[0]), "--workers", "0", "--out", str(out), "--quiet", "--runs", "2"]) == 0
    capsys.readouterr()
    assert campaign.main(["report", str(out / "results.parquet"), "--out", "/proc/x/y"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "/proc" in err, err


def test_replay_with_a_missing_or_corrupt_record_or_a_bad_id_is_one_line_exit_2(tiny, tmp_path, capsys):
    out = tmp_path / "o"
    assert campaign.main([str(tiny[0]), "--workers", "0", "--out", str(out), "--quiet", "--runs", "2"]) == 0
    capsys.readouterr()
    for argv, message in [(["replay", "-1", "--out", str(out), "--print-argv"], "run id -1 outside 0..1"),
                          (["replay", "2", "--out", str(out), "--print-argv"], "run id 2 outside 0..1"),
                          (["replay", "0", "--out", str(out), "--bag", "/proc/x/y.mcap"], "--bag")]:
        assert campaign.main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and message in err, err
    (out / "campaign.json").write_text("{corrupt")
    assert campaign.main(["replay", "0", "--out", str(out), "--print-argv"]) == 2
    assert "corrupt" in capsys.readouterr().err
    (out / "campaign.json").unlink()
    assert campaign.main(["replay", "0", "--out", str(out), "--print-argv"]) == 2
    err = capsys.readouterr().err
    assert "campaign.json: cannot read" in err and err.count("\n") == 1


@pytest.fixture
def tcp_service():
    """A TCP service that is not Dask: mode 'silent' accepts and never answers, 'banner' sends an SSH banner."""
    servers = []

    def start(mode):
        srv = socket.socket()
        srv.bind(("127.0.0.1", 0))
        srv.listen(8)
        servers.append(srv)
        conns = []

        def serve():
            while True:
                try:
                    conn, _ = srv.accept()
                except OSError:
                    return
                conns.append(conn)
                if mode == "banner":
                    conn.sendall(b"SSH-2.0-OpenSSH_9.6\r\n" * 8)

        threading.Thread(target=serve, daemon=True).start()
        return f"tcp://127.0.0.1:{srv.getsockname()[1]}"

    yield start
    for s in servers:
        s.close()


@pytest.mark.parametrize("mode,message", [("silent", "no answer within"), ("banner", "is not a Dask scheduler")])
def test_a_scheduler_address_that_is_not_dask_is_one_line_exit_2(tiny, tmp_path, capsys, tcp_service, mode, message):
    addr = tcp_service(mode)
    out = tmp_path / "o"
    assert campaign.main([str(tiny[0]), "--scheduler", addr, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err
    assert not out.exists()


def test_nothing_listening_at_the_scheduler_address_is_one_line_exit_2(tiny, tmp_path, capsys):
    assert campaign.main([str(tiny[0]), "--scheduler", f"tcp://127.0.0.1:{free_port()}",
                          "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot reach the Dask scheduler" in err, err


def test_campaign_report_module_has_no_import_of_the_cli():
    assert "from .campaign import" not in Path(campaign_report.__file__).read_text()
