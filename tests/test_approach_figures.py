"""`tsr-approach-figures`: the recorder reads the plant's truth per period, the figures are written, the campaign
numbers are counted right, bad input is one line and exit 2."""
import json

import numpy as np
import pytest

from tsr_sil import approach_figures as af


def _campaign_row(run_id, fault, err_tf, err_end, peak_c, peak_p, status="ok"):
    captured = status == "ok" and err_tf <= 0.5 and err_end <= 0.5
    return json.dumps({"run_id": run_id, "fault": fault, "status": status, "captured": captured,
                       "error_tf_m": err_tf, "error_end_m": err_end, "peak_T_C_N": peak_c, "peak_T_P_N": peak_p})


@pytest.fixture()
def campaign_file(tmp_path):
    rows = [_campaign_row(0, False, 0.02, 0.01, 1.0, 1.5),   # captured, within 2 N
            _campaign_row(1, False, 0.6, 0.05, 1.2, 0.9),    # late: not captured, within 2 N
            _campaign_row(2, False, 0.03, 0.02, 3.0, 9.0),   # captured, a snap at P
            _campaign_row(3, True, 20.0, 30.0, 4.0, 2.5),    # faulted, missed
            _campaign_row(4, True, 0.1, 0.1, 0.5, 1.9),      # faulted, captured, within 2 N
            _campaign_row(5, False, None, None, None, None, status="failed")]
    path = tmp_path / "runs.jsonl"
    path.write_text("\n".join(rows) + "\n")
    return path


def test_campaign_counts_and_figure(campaign_file, tmp_path, capsys):
    out = tmp_path / "figs"
    assert af.main(["--figures", "campaign", "--campaign", str(campaign_file), "--out", str(out), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    counts = result["numbers"]["campaign"]
    assert counts["no fault"] == {"runs": 4, "failed": 1, "captured": 2, "peak_within_limit": 2,
                                  "captured_and_within_limit": 1, "error_tf_median_m": 0.03, "peak_median_N": 1.5}
    assert counts["fault"]["runs"] == 2 and counts["fault"]["captured"] == 1 and counts["fault"]["peak_within_limit"] == 1
    assert counts["all"]["captured_and_within_limit"] == 2
    png = out / "campaign_miss.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000


@pytest.mark.parametrize("argv, words", [
    (["--figures", "shape,nope"], "--figures"),
    (["--figures", "campaign", "--campaign", "/nonexistent/runs.jsonl"], "--campaign"),
    (["--beads", "0"], "--beads"),
    (["--tf", "nan"], "--tf"),
])
def test_bad_input_is_one_line_and_exit_2(argv, words, tmp_path, capsys):
    try:
        code = af.main(argv + ["--out", str(tmp_path)])
    except SystemExit as exc:  # argparse's own checks (OneLineParser: one line, exit 2)
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and words in err, err


def test_a_file_that_is_not_a_campaign_is_refused(tmp_path, capsys):
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"run_id": 0}\n')
    assert af.main(["--figures", "campaign", "--campaign", str(bad), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "bad.jsonl:1" in err, err


def test_recorder_reads_the_line_every_20_s_and_the_substep_peaks_of_every_period(tmp_path):
    from tsr_sil.spec import RunSpec

    spec = RunSpec(plant_model="beads", beads=5, deviation=True)  # the chapter's method: a fast flight
    summary, rec = af.fly_recorded(spec, snapshot_s=20.0)
    t, r_c, peak_c, peak_p = rec.arrays()
    assert summary["status"] == "ok" and t[-1] == pytest.approx(summary["sim_time_s"])
    assert sorted(rec.snapshots) == pytest.approx([20.0 * k for k in range(12)] + [float(t[-1])])
    for ts, pts in rec.snapshots.items():
        k = int(np.argmin(np.abs(t - ts)))
        assert np.allclose(pts[0], 0.0) and np.allclose(pts[-1], r_c[k])  # P first, C last
        assert pts.shape[1] == 2
    assert len(rec.snapshots[200.0]) > 2  # beads paid out by then
    # the per-period peaks are the plant's: their maxima are the run's substep peaks of the summary
    assert np.all(peak_c >= 0) and np.all(peak_p >= 0)
    assert peak_c[1:].max() == pytest.approx(summary["tether"]["peak_substep_tension_C_N"], rel=1e-12)
    assert peak_p[1:].max() == pytest.approx(summary["tether"]["peak_substep_tension_P_N"], rel=1e-12)
    shape = af.shape_figure(rec, summary, tmp_path / "shape.png", "chapter on beads N = 5")
    tens = af.tension_figure({"chapter": (summary, rec)}, tmp_path / "tensions.png", 230.0, 5)
    for f in (shape, tens):
        data = open(f, "rb").read()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
