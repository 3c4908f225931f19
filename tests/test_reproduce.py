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
