"""Minimum-fuel cost (PlannerConfig(cost="fuel")) on a problem with a known answer, through the planner's own
transcription, refinement and continuation: a double integrator s_ddot = F, |F| <= a, rest to rest over a distance D
in a fixed tf, min int |F| dt. The unique optimum is bang-coast-bang: +a until t1, coast at v = a t1, -a from
tf - t1, with D = a t1 (tf - t1), so t1 = (tf - sqrt(tf^2 - 4 D / a)) / 2 and the fuel is 2 a t1 (= 2 v_coast)."""
import math

import numpy as np
import pytest

from tsr_planner import cli, models, ocp

D_M, TF_S, A_MAX = 1000.0, 230.0, 0.15
T1_S = (TF_S - math.sqrt(TF_S**2 - 4 * D_M / A_MAX)) / 2  # 34.016 s
FUEL = 2 * A_MAX * T1_S  # 10.205 (m/s of delta-v per unit mass)


def _config(cost):
    return ocp.PlannerConfig(model=models.double_integrator(), cost=cost, fuel_smoothing_N=1e-4,
                             x0=(1.0, 0, 0, 0, 0, 0), xf=(1.0 + D_M, 0, 0, 0, 0, 0), tf_s=TF_S, thrust_max=A_MAX)


@pytest.fixture(scope="module")
def fuel_and_energy():
    return ocp.plan(_config("fuel")), ocp.plan(_config("energy"))


def test_fuel_plan_matches_the_analytic_bang_coast_bang(fuel_and_energy):
    res, _ = fuel_and_energy
    assert res.ok and res.mesh_converged, res.reason
    assert res.cost_kind == "fuel" and res.summary()["cost_kind"] == "fuel"
    # fuel: exact |F| by the LGR quadrature, and the smoothed objective term (delta = 1e-4 N: slightly below)
    assert res.fuel_Ns == pytest.approx(FUEL, rel=1e-3)  # 4.4e-4 measured
    assert FUEL * (1 - 2e-3) <= res.cost <= res.fuel_Ns
    # switching times from the coast speed v = a t1 (the switch itself lies inside a mesh interval)
    v_coast = res.solution.evaluate([TF_S / 2])[0][0, 1]
    assert v_coast / A_MAX == pytest.approx(T1_S, abs=0.05)  # 0.015 s measured
    # the switches, where the control crosses +-a/2 (the refinement splits intervals holding a switch down to
    # switch_resolution_s = 0.5 s): measured 0.04 s and 0.15 s early
    tt = np.linspace(0.0, TF_S, 230001)
    F_dense = res.solution.evaluate(tt)[1][:, 1]
    assert tt[np.argmax(F_dense < 0.5 * A_MAX)] == pytest.approx(T1_S, abs=0.25)
    assert tt[np.argmax(F_dense < -0.5 * A_MAX)] == pytest.approx(TF_S - T1_S, abs=0.25)
    coast = (tt > T1_S + 1.0) & (tt < TF_S - T1_S - 1.0)
    assert np.max(np.abs(F_dense[coast])) <= 0.02 * A_MAX  # no Gibbs overshoot on the coast arc (1 % measured)
    # bang-off-bang at the collocation points, 0.5 s (the switch resolution) away from the switches
    t, F = res.solution.node_times[:-1], res.solution.U[:, 1]
    assert np.all(np.abs(F[t < T1_S - 0.5] - A_MAX) <= 1e-6)
    # (coast: O(delta) from the smoothing, largest next to the switches: 0.67 % of a measured)
    assert np.all(np.abs(F[(t > T1_S + 0.5) & (t < TF_S - T1_S - 0.5)]) <= 1e-2 * A_MAX)
    assert np.all(np.abs(F[t > TF_S - T1_S + 0.5] + A_MAX) <= 1e-6)
    assert res.mesh_history[1].get("unresolved_switches", 0) > 0  # the refinement saw the switches...
    assert "unresolved_switches" not in res.mesh_history[-1]  # ...and resolved them
    assert np.allclose(res.trajectory.x[-1], [1.0 + D_M, 0, 0, 0, 0, 0], atol=1e-6)


def test_energy_plan_of_the_same_problem_burns_more_fuel(fuel_and_energy):
    fuel, energy = fuel_and_energy
    assert energy.ok and energy.cost_kind == "energy" and energy.cost == pytest.approx(energy.energy_N2s)
    assert energy.fuel_Ns > 1.2 * fuel.fuel_Ns  # 13.04 vs 10.21: the energy optimum never coasts
    assert fuel.energy_N2s > energy.energy_N2s  # and each plan is best in its own measure


def test_cost_setting_is_validated():
    with pytest.raises(ocp.PlannerConfigError):
        ocp.PlannerConfig(cost="time")
    with pytest.raises(ocp.PlannerConfigError):
        ocp.PlannerConfig(cost="fuel", fuel_smoothing_N=0.0)
    assert ocp.PlannerConfig().cost == "energy" and ocp.PlannerConfig().cost_key == ("energy",)
    assert ocp.PlannerConfig(cost="fuel").cost_key == ("fuel", 1.5e-3)
    # fuel plans need more intervals and time (switches); explicit values win
    assert (ocp.PlannerConfig().max_intervals, ocp.PlannerConfig().max_wall_time_s) == (120, 20.0)
    assert (ocp.PlannerConfig(cost="fuel").max_intervals, ocp.PlannerConfig(cost="fuel").max_wall_time_s) == (400, 120.0)
    assert ocp.PlannerConfig(cost="fuel", max_intervals=50, max_wall_time_s=5.0).max_intervals == 50
    assert (ocp.PlannerConfig().max_refinements, ocp.PlannerConfig(cost="fuel").max_refinements) == (10, 20)
    with pytest.raises(ocp.PlannerConfigError):
        ocp.PlannerConfig(model=models.double_integrator(), min_tether_tension_N=0.0)  # no tether there


def test_cli_passes_the_cost_to_the_planner(capsys):
    import json

    # (a TSR fuel plan takes ~30 s: docs/planner.md; here the wall-time limit stops it at once)
    rc = cli.main(["--model", "rod", "--cost", "fuel", "--max-wall-time", "0.05", "--json", "--quiet"])
    summary = json.loads(capsys.readouterr().out)
    assert rc == 1 and summary["cost_kind"] == "fuel" and "wall-time" in summary["reason"]
