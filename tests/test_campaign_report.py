"""tsr-campaign report for engineers (percentile intervals, failure categories, conditional analyses, the HTML
page, convergence), sweeps with their envelope, and the truncated normal, lognormal and correlated draws."""
import json
import math

import numpy as np
import pyarrow as pa
import pytest

from campaign_helpers import SMALL, rows, write
from tsr_sil import campaign, campaign_report, campaign_stats
from tsr_sil.campaign_file import parse_campaign


def test_percentile_intervals_are_the_order_statistic_ranks_of_the_binomial():
    v = np.arange(1.0, 101.0)  # X_(i) = i
    iv = campaign_stats.percentile_intervals(v, qs=(50, 95))
    assert iv["P50"] == [40.0, 61.0]  # the classic distribution-free 95 % interval of the median for n = 100
    from scipy.stats import binom
    lo, hi = iv["P95"]
    assert binom.cdf(hi - 1, 100, 0.95) - binom.cdf(lo - 1, 100, 0.95) >= 0.95 or math.isnan(hi)
    assert campaign_stats.percentile_intervals([1.0, 2.0], qs=(99,))["P99"][1] != campaign_stats.percentile_intervals(
        [1.0, 2.0], qs=(99,))["P99"][1]  # nan: two runs cannot bound a 99th percentile


def _table(n_fault_end=4, n_fault_ok=6, n_clean=30):
    """Synthetic rows: faults that last to the end always miss; recovered faults and clean runs capture."""
    r = []
    rid = 0
    for kind, count in (("end", n_fault_end), ("ok", n_fault_ok), ("clean", n_clean)):
        for _ in range(count):
            fault = kind != "clean"
            r.append({"run_id": rid, "seed": rid, "status": "ok", "reason": "",
                      "d_fault_thruster": "F_M" if fault else "none", "d_fault_mode": "scale",
                      "d_fault_start_s": 100.0 if fault else 5.0, "d_fault_duration_s": 200.0 if kind == "end" else
                      (10.0 + rid if fault else 50.0 + rid), "d_m_B": 2.0 + 0.001 * rid,
                      "final_error_C_m": 3.0 if kind == "end" else 0.01, "final_error_C_plan_m": math.nan,
                      "fuel_total": 50.0 + rid, "fuel_F_Bx": 1.0, "fuel_F_Bz": 1.0, "fuel_F_M": 1.0,
                      "sim_time_s": 230.0})
            rid += 1
    meta = {"name": "synthetic", "capture_tolerance_m": 0.5, "end_time_s": None,
            "dispersion_specs": {"m_B": {"dist": "normal", "a": 2.0, "b": 0.04}}}
    table = pa.Table.from_pylist(r)
    return table.replace_schema_metadata({"tsr_campaign": json.dumps(meta)})


def test_misses_are_categorised_by_rule_and_fault_quantities_are_analysed_over_faulted_runs():
    rep = campaign_report.analyse(_table())
    cats = {c["category"]: c for c in rep["failure_categories"]}
    assert cats["fault to the end"]["misses"] == 4 and cats["fault to the end"]["runs_meeting_rule"] == 4
    assert cats["fault, recovered window"]["misses"] == 0 and cats["fault, recovered window"]["runs_meeting_rule"] == 6
    assert cats["no rule"]["misses"] == 0
    dur = [e for e in rep["sensitivity"] if e["name"] == "fault_duration_s"][0]
    assert dur["over_runs"] == 10 and dur["over"] == "runs with a fault"  # not the 30 clean runs' values
    assert rep["conditional"]["with a fault"]["successes"] == 6 and rep["conditional"]["without a fault"][
        "success_rate"] == 1.0
    assert rep["final_error_m_interval95"]["P50"][0] <= rep["final_error_m"]["P50"] <= rep[
        "final_error_m_interval95"]["P50"][1]
    conv = rep["convergence"]
    assert conv["runs"][-1] == 40 and conv["rate"][-1] == pytest.approx(36 / 40)


def test_an_out_of_family_draw_is_named():
    t = _table(0, 0, 10).to_pylist()
    t[3]["d_m_B"] = 2.0 + 4 * 0.04  # 4 sigma
    t[3]["final_error_C_m"] = 2.0
    table = pa.Table.from_pylist(t).replace_schema_metadata(_table().schema.metadata)
    cats = {c["category"]: c for c in campaign_report.analyse(table)["failure_categories"]}
    assert cats["out of family"]["misses"] == 1 and cats["out of family"]["quantities"] == ["m_B"]
    assert cats["out of family"]["run_ids"] == [3]


TINY = dict(SMALL, name="tiny", runs=12, end_time_s=3.0)


def test_the_report_writes_one_html_page_with_figures_tables_the_file_and_versions(tmp_path, capsys):
    out = tmp_path / "out"
    assert campaign.main([str(write(tmp_path, TINY)), "--workers", "0", "--out", str(out), "--quiet"]) == 0
    capsys.readouterr()
    assert campaign.main(["report", str(out / "results.parquet"), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    page = (out / "report" / "report.html").read_text()
    for name in ("final_error_cdf.png", "fuel_hist.png", "final_error_scatter.png", "convergence.png"):
        assert (out / "report" / name).stat().st_size > 1000 and name in page
    assert page.count("data:image/png;base64,") == len(rep["figures"])
    assert "Misses by category" in page and "The campaign file" in page and campaign.code_version() in page
    assert "sensor_noise_phi" in page  # the campaign file's text
    assert rep["nominal"]["status"] == "ok" and math.isfinite(rep["nominal"]["fuel_total"])
    assert rep["code_versions"] == [campaign.code_version()] and len(rep["plan_hashes"]) == 1


def test_a_sweep_flies_each_point_with_common_random_numbers_and_reports_the_envelope(tmp_path, capsys):
    data = dict(TINY, name="sweep", runs=3, sweep={"mu": [0.0045, 0.009]})
    data["dispersions"] = dict(TINY["dispersions"])
    del data["dispersions"]["mu"]
    out = tmp_path / "out"
    assert campaign.main([str(write(tmp_path, data)), "--workers", "0", "--out", str(out), "--quiet"]) == 0
    got = rows(out)
    assert [r["run_id"] for r in got] == list(range(6)) and [r["d_mu"] for r in got] == [0.0045] * 3 + [0.009] * 3
    assert [r["seed"] for r in got[:3]] == [r["seed"] for r in got[3:]]  # the same draws at each point
    assert [r["d_m_B"] for r in got[:3]] == [r["d_m_B"] for r in got[3:]]
    assert got[0]["final_error_C_plan_m"] != got[3]["final_error_C_plan_m"]  # mu acts
    capsys.readouterr()
    assert campaign.main(["report", str(out / "results.parquet"), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert [e["point"] for e in rep["envelope"]] == [{"mu": 0.0045}, {"mu": 0.009}]
    assert all(e["runs"] == 3 for e in rep["envelope"]) and (out / "report" / "envelope.png").stat().st_size > 1000
    assert "mu" not in [e["name"] for e in rep["sensitivity"]]
    assert "mu=0.009: " in campaign_report.format_report(rep)
    assert campaign.main(["replay", "4", "--out", str(out), "--print-argv"]) == 0
    argv = json.loads(capsys.readouterr().out)
    assert "mu=0.009" in argv


def test_a_two_parameter_grid_sweep_orders_points_first_quantity_slowest():
    c = parse_campaign({"runs": 2, "sweep": {"mu": {"grid": [0.004, 0.006, 3]}, "m_B": [1.5, 2.5]}})
    assert c.runs == 12 and c.runs_per_point == 2
    pts = [(campaign.sample_run(c, i)[1]["mu"], campaign.sample_run(c, i)[1]["m_B"]) for i in range(0, 12, 2)]
    assert pts == [(0.004, 1.5), (0.004, 2.5), (0.005, 1.5), (0.005, 2.5), (0.006, 1.5), (0.006, 2.5)]


def _draws(spec, name, n=4000, **extra):
    c = parse_campaign({"runs": n, "seed": 3, "dispersions": spec, **extra})
    return np.array([[campaign.sample_run(c, i)[1][k] for k in name] for i in range(n)])


def test_truncated_normal_draws_stay_in_their_bounds_with_the_right_shape():
    x = _draws({"m_B": {"dist": "truncnormal", "mean": 2.0, "std": 0.1, "low": 1.95, "high": 2.2}}, ["m_B"])[:, 0]
    assert x.min() >= 1.95 and x.max() <= 2.2
    from scipy.stats import truncnorm
    a, b = (1.95 - 2.0) / 0.1, (2.2 - 2.0) / 0.1
    mean, std = truncnorm.stats(a, b, loc=2.0, scale=0.1, moments="mv")
    assert x.mean() == pytest.approx(float(mean), abs=4 * math.sqrt(std) / math.sqrt(x.size))


def test_lognormal_draws_have_the_median_and_log_sigma():
    x = _draws({"m_B": {"dist": "lognormal", "median": 2.0, "sigma": 0.1}}, ["m_B"])[:, 0]
    assert np.median(x) == pytest.approx(2.0, rel=0.01) and np.log(x).std() == pytest.approx(0.1, rel=0.05)


def test_correlated_normals_have_their_correlation_and_margins():
    spec = {"m_B": {"dist": "normal", "mean": 2.0, "std": 0.04}, "I_B": {"dist": "normal", "mean": 0.1, "std": 0.005}}
    x = _draws(spec, ["m_B", "I_B"], correlations=[{"names": ["m_B", "I_B"], "matrix": [[1, 0.8], [0.8, 1]]}])
    assert np.corrcoef(x.T)[0, 1] == pytest.approx(0.8, abs=0.03)
    assert x[:, 0].std() == pytest.approx(0.04, rel=0.05) and x[:, 1].mean() == pytest.approx(0.1, abs=0.0005)
    plain = _draws(spec, ["m_B", "I_B"])
    assert abs(np.corrcoef(plain.T)[0, 1]) < 0.05


@pytest.mark.parametrize("data,message", [
    ({"dispersions": {"m_B": {"dist": "truncnormal", "mean": 2.0, "std": 0.1, "low": 2.2, "high": 1.9}}}, "low < high"),
    ({"dispersions": {"sensor_bias_theta": {"dist": "lognormal", "median": 1.0, "sigma": 0.1}}}, "outside its domain"),
    ({"dispersions": {"sensor_latency": {"dist": "lognormal", "median": 1.0, "sigma": 0.1}}}, "whole number"),
    ({"dispersions": {"m_B": {"dist": "normal", "mean": 2.0, "std": 0.04},
                      "I_B": {"dist": "normal", "mean": 0.1, "std": 0.005}},
      "correlations": [{"names": ["m_B", "I_B"], "matrix": [[1, 1.5], [1.5, 1]]}]}, "|r| <= 1"),
    ({"dispersions": {"m_B": {"dist": "uniform", "low": 1.9, "high": 2.1}, "I_B": 0.1},
      "correlations": [{"names": ["m_B", "I_B"], "matrix": [[1, 0.5], [0.5, 1]]}]}, "dist normal"),
    ({"dispersions": {"mu": 0.0045}, "sweep": {"mu": [0.004, 0.005]}}, "also a dispersion"),
    ({"sweep": {"mu": [0.004, 0.004]}}, "repeated values"),
    ({"sweep": {"mu": [-1.0]}}, "outside its domain"),
    ({"sweep": {"mu": [0.004], "m_B": [2.0], "I_B": [0.1]}}, "one or two"),
    ({"runs": 5000, "sweep": {"mu": {"grid": [0.001, 0.01, 3000]}}}, "more than 10000000 runs"),
])
def test_bad_sweeps_and_draws_are_refused_in_one_line(tmp_path, capsys, data, message):
    assert campaign.main([str(write(tmp_path, dict({"runs": 2}, **data))), "--workers", "0",
                          "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err


def test_the_shipped_sweep_example_is_installed_and_valid():
    import sys
    from pathlib import Path
    c = campaign.load_campaign(Path(sys.prefix) / "share" / "tsr_sil" / "config" / "sweep_mu.yaml")
    assert c.sweep_names == ("mu",) and c.runs == 4 * c.runs_per_point and c.correlations
