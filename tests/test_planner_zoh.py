"""The zero-order-hold transcription (PlannerConfig(transcription="zoh")): plans whose controls are what the
controller applies (one value per 0.1 s period, held). Flown as the controller flies them, on their own model, they
land C at the capture point; bounds hold on the applied values; the exact-L1 fuel plan burns less fuel than the
energy plan; bad settings are refused with a reason."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from tsr_planner import accuracy, models, ocp
from tsr_planner.problem import CONTROL_PERIOD_S
from tsr_plant import model as tsr_model

# J of the LGR reference plan (docs/planner.md "Accuracy": 632 nodes, coupled, tf = 230 s)
LGR_REFERENCE_J = 3.3920514890069504


@pytest.fixture(scope="module")
def energy():
    return ocp.Planner(ocp.PlannerConfig(transcription="zoh")).plan()


@pytest.fixture(scope="module")
def energy_and_fuel(energy):
    return energy, ocp.Planner(ocp.PlannerConfig(transcription="zoh", cost="fuel")).plan()


def _fly_dop853(res):
    """The applied controls (the controller's hold, sampled at the period midpoints) flown on the plan's model by
    an independent integrator; the final state and the largest |phi| at the ticks."""
    cfg, sol = res.config, res.solution
    t_k, dt_k, u = accuracy.held_controls(sol, cfg)
    f, p = tsr_model.dynamics(cfg.model), cfg.params.vector()
    x, phi_max = sol.X[0].copy(), 0.0
    for k in range(t_k.size):
        out = solve_ivp(lambda _t, y, uk=u[k]: np.asarray(f(y, uk, p)).ravel(), (0.0, dt_k[k]), x, method="DOP853",
                        rtol=1e-10, atol=1e-12)
        x = out.y[:, -1]
        phi_max = max(phi_max, abs(x[4]))
    return x, phi_max


@pytest.mark.parametrize("which", ["energy", "fuel"])
def test_zoh_plan_flown_with_the_hold_lands_on_the_capture_point(energy_and_fuel, which):
    res = energy_and_fuel[0 if which == "energy" else 1]
    assert res.ok and res.mesh_converged, res.reason
    cfg = res.config
    x_end, phi_max = _fly_dop853(res)
    c_miss = float(np.linalg.norm(tsr_model.point_C(x_end) - tsr_model.point_C(cfg.final_state())))
    # target 1 cm; measured (DOP853) 8e-7 m energy, see docs/planner.md for fuel
    assert c_miss <= 1e-3
    assert math.degrees(phi_max - cfg.phi_max) <= 0.01  # attitude bound kept to 0.01 deg (measured 0.0007)
    figures = accuracy.resimulate(res.solution, cfg)  # the project's RK4 re-simulation agrees
    assert figures["c_miss_m"] <= 1e-3 and figures["phi_excess_deg"] <= 0.01


def test_zoh_energy_plan_has_the_lgr_reference_cost(energy):
    assert abs(energy.cost - LGR_REFERENCE_J) <= 1e-4 * LGR_REFERENCE_J  # 2.2e-6 relative measured
    assert energy.cost_kind == "energy" and energy.trajectory.info["transcription"] == "zoh"


def test_zoh_controls_are_held_per_period_and_within_bounds(energy_and_fuel):
    for res in energy_and_fuel:
        cfg, sol = res.config, res.solution
        assert sol.dts.size == round(cfg.tf_s / CONTROL_PERIOD_S) and np.allclose(sol.dts, CONTROL_PERIOD_S)
        # the applied values themselves (no clipping needed): IPOPT keeps bounds to its tolerance
        slack = 1e-8
        assert np.all(sol.U >= cfg.input_lower - slack) and np.all(sol.U <= cfg.input_upper + slack)
        assert np.all(np.abs(sol.X[:, 4]) <= cfg.phi_max + 1e-9)
        # what the controller reads: u* at each period's midpoint is exactly the held value
        dense = res.dense()
        mid = sol.node_times[:-1] + 0.5 * sol.dts
        u_mid = np.array([dense.sample(float(t))[1] for t in mid[::37]])
        assert np.allclose(u_mid, np.clip(sol.U[::37], cfg.input_lower, cfg.input_upper), atol=1e-15)
        # inside a period the control does not change
        _, u_in = sol.evaluate(sol.node_times[5] + np.array([0.0, 0.03, 0.099]))
        assert np.all(u_in == sol.U[5])


def test_zoh_fuel_plan_burns_less_fuel_than_the_energy_plan(energy_and_fuel):
    energy, fuel = energy_and_fuel
    assert fuel.cost_kind == "fuel" and fuel.cost == pytest.approx(fuel.fuel_Ns)
    assert fuel.fuel_Ns <= 0.95 * energy.fuel_Ns  # the target ratio
    assert fuel.energy_N2s >= energy.energy_N2s  # each plan is best in its own measure
    # fuel by continuation from the energy plan: two solves, the second warm
    assert [e["cost_kind"] for e in fuel.mesh_history] == ["energy", "fuel"] and fuel.mesh_history[1]["warm_start"]


def test_zoh_fuel_on_the_double_integrator_is_the_analytic_bang_coast_bang():
    d_m, tf_s, a_max = 1000.0, 230.0, 0.15
    t1 = (tf_s - math.sqrt(tf_s**2 - 4 * d_m / a_max)) / 2
    cfg = ocp.PlannerConfig(model=models.double_integrator(), cost="fuel", transcription="zoh",
                            x0=(1.0, 0, 0, 0, 0, 0), xf=(1.0 + d_m, 0, 0, 0, 0, 0), tf_s=tf_s, thrust_max=a_max)
    res = ocp.Planner(cfg).plan()
    assert res.ok, res.reason
    # the exact L1 on held controls: the continuous optimum 2 a t1, up to the switch falling inside a period
    assert res.fuel_Ns == pytest.approx(2 * a_max * t1, rel=1e-3)
    F = res.solution.U[:, 1]
    t = res.solution.node_times[:-1]
    assert np.all(np.abs(F[t < t1 - 0.2] - a_max) <= 1e-6) and np.all(np.abs(F[t > tf_s - t1 + 0.2] + a_max) <= 1e-6)
    assert np.max(np.abs(F[(t > t1 + 0.2) & (t < tf_s - t1 - 0.2)])) <= 1e-6  # coasting: no thrust at all


@pytest.mark.parametrize("changes,words", [
    ({"transcription": "euler"}, "transcription"),
    ({"transcription": "zoh", "free_tf": True}, "free_tf"),
    ({"transcription": "zoh", "min_tether_tension_N": 0.01}, "tension"),
    ({"zoh_substeps": 0}, "zoh_substeps"),
    ({"zoh_substeps": 2.5}, "integer"),
    ({"control_period_s": 0.0}, "control_period_s"),
    ({"control_period_s": float("nan")}, "finite"),
    ({"zoh_fine_periods": -1}, "zoh_fine_periods"),
    ({"zoh_tolerance": -1.0}, "zoh_tolerance"),
    ({"zoh_compile": "yes"}, "true or false"),
])
def test_bad_zoh_settings_are_refused_with_a_reason(changes, words):
    with pytest.raises(ocp.PlannerConfigError, match=words):
        ocp.PlannerConfig(**changes)


def test_zoh_replan_from_a_perturbed_state_is_warm_and_lands(energy):
    x20 = energy.solution.evaluate([20.0])[0][0] + np.array([0.1, 0.0, math.radians(0.01), 0.0, 0.0, 0.0])
    res = ocp.Planner(energy.config).replan(x20, 20.0, energy)
    assert res.ok and res.mesh_converged, res.reason
    assert res.solution.dts.size == 2100 and np.allclose(res.solution.X[0], x20)
    assert res.mesh_history[0]["warm_start"] and res.iterations < energy.iterations  # 16 vs 28 measured
    figures = accuracy.resimulate(res.solution, res.config)
    assert figures["c_miss_m"] <= 1e-3 and figures["phi_excess_deg"] <= 0.01
    # an LGR plan is no warm start for a ZOH planner (and vice versa): planned cold, still correct
    lgr_like = ocp.Planner(energy.config.replace(transcription="lgr"))
    assert not lgr_like._request(x20, 210.0, energy, 20.0).warm


def test_tsr_plan_transcription_option(capsys, tmp_path):
    from tsr_planner import cli
    assert cli.main(["--transcription", "euler"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "transcription" in err[0]
    out = tmp_path / "plan.npz"
    assert cli.main(["--transcription", "zoh", "--quiet", "--json", "--out", str(out)]) == 0
    import json
    summary = json.loads(capsys.readouterr().out)
    assert summary["mesh_intervals"] == 2300 and summary["mesh_history"][0]["nodes"] == 2301
    assert out.exists()
