"""`tsr-reproduce`: the chapter's experiments run and give the chapter's qualitative results."""
import json
import subprocess
import sys


def test_reproduce_json_has_the_experiments_and_e1_shows_the_model_mismatch(tmp_path):
    out = subprocess.run([sys.executable, "-m", "tsr_sil.reproduce", "--json", "--out", str(tmp_path)],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    r = json.loads(out.stdout)
    for key in ("e1_rod_plan_final_error_m", "e1_coupled_plan_final_error_m", "e2_final_error_C_m",
                "e2_settling_time_s", "e3_fuel_total_proposed_Ns", "e3_fuel_total_traditional_Ns",
                "e3_fuel_reduction_percent"):
        assert isinstance(r[key], float), key
    assert r["e1_rod_plan_final_error_m"] > 50.0  # a plan without tether mass misses by far (chapter: 174 m)
    assert r["e1_coupled_plan_final_error_m"] < 1.0  # the coupled plan hits (chapter: 3.34 m)
    assert r["e2_final_error_C_m"] < 0.5
    assert r["e3_fuel_total_proposed_Ns"] > 0 and r["e3_fuel_total_traditional_Ns"] > 0
    assert (tmp_path / "results.json").is_file() and (tmp_path / "e2_closed_loop.mcap").is_file()


def _row(approach, plant, err_tf, err_hold, captured, peak=None):
    return {"approach": approach, "plant": plant, "runner": "x", "tf_s": 230.0, "sim_time_s": 230.0, "status": "ok",
            "error_C_tf_m": err_tf, "error_C_tf_plus_20_m": err_hold, "fuel_to_tf_Ns": 50.0, "peak_tension_C_N": peak,
            "peak_tension_P_N": peak, "min_tension_C_N": None, "max_bow_m": None, "captured": captured}


def test_approach_table_says_n_a_for_what_a_run_does_not_give():
    from tsr_sil.reproduce import format_approach_table

    table = format_approach_table({"tf_s": 230.0, "beads": 20, "rows": [
        _row("chapter", "coupled", 6.9e-5, None, True), _row("tether-aware", "beads", 0.2, 0.01, True, 1.5)]})
    lines = table.splitlines()
    assert len(lines) == 5 and "t_f = 230 s" in lines[0]
    chapter, aware = lines[3].split(" | "), lines[4].split(" | ")
    assert chapter[4] == "n/a" and chapter[6] == "n/a" and chapter[3] == "6.9e-05"  # no hold, no peak on a straight plant
    assert aware[4] == "0.010" and aware[6] == "1.50 / 1.50" and aware[1] == "beads N=20"


def test_reproduce_refuses_bad_approach_options_in_one_line():
    for bad in (["--section", "nope"], ["--section", "approaches", "--beads", "0"], ["--tf", "inf"]):
        out = subprocess.run([sys.executable, "-m", "tsr_sil.reproduce", *bad], capture_output=True, text=True,
                             timeout=60)
        assert out.returncode == 2, (bad, out.stderr)
        assert len(out.stderr.strip().splitlines()) == 1 and "Traceback" not in out.stderr, out.stderr


def test_reproduce_approaches_section_compares_the_two_methods_on_both_plants():
    # the shortest case that flies: t_f below ~185 s is infeasible for the chapter planner (fixed capture point)
    out = subprocess.run([sys.executable, "-m", "tsr_sil.reproduce", "--section", "approaches", "--json"],
                         capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-2000:]
    r = json.loads(out.stdout)
    assert "e1_rod_plan_final_error_m" not in r  # E1-E3 not run in this section
    rows = {(row["approach"], row["plant"]): row for row in r["approaches"]["rows"]}
    assert list(rows) == [("chapter", "coupled"), ("tether-aware", "coupled"), ("chapter", "beads"),
                          ("tether-aware", "beads")]
    for (approach, plant), row in rows.items():
        assert row["status"] == "ok", row
        assert 40.0 < row["fuel_to_tf_Ns"] < 120.0, row
        if approach == "chapter":  # the chapter's run ends at t_f: no hold
            assert row["error_C_tf_plus_20_m"] is None and abs(row["sim_time_s"] - 230.0) < 1e-6
            assert row["captured"] == (row["error_C_tf_m"] <= 0.5)
        else:
            assert abs(row["sim_time_s"] - 250.0) < 1e-6
            assert row["captured"] == (row["error_C_tf_m"] <= 0.5 and row["error_C_tf_plus_20_m"] <= 0.5)
        if plant == "beads":  # substep peaks exist on the beads plant only
            assert row["peak_tension_C_N"] > 0.0 and row["peak_tension_P_N"] > 0.0
        else:
            assert row["peak_tension_C_N"] is None
    # the findings of docs/approach.md section 11
    assert rows[("chapter", "coupled")]["error_C_tf_m"] < 0.05
    assert rows[("chapter", "beads")]["error_C_tf_m"] > 5.0 and not rows[("chapter", "beads")]["captured"]
    assert rows[("tether-aware", "beads")]["captured"]
    assert rows[("tether-aware", "beads")]["peak_tension_C_N"] < 2.0
