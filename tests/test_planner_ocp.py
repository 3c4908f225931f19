"""Planner core (no ROS): LGR machinery, structured NLP derivatives, convergence, bounds, refinement, accuracy,
failures, warm start, CLI."""
import json
import math

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from tsr_plant import model, scenario
from tsr_planner import cli, lgr, ocp
from tsr_planner import transcription as tx

VARIANTS = ("coupled", "chapter", "rod")


@pytest.fixture(scope="module")
def plans():
    """Default chapter-scenario plan per model variant, solved once for the module."""
    cache = {}

    def get(variant):
        if variant not in cache:
            cache[variant] = ocp.Planner(ocp.PlannerConfig(model=variant)).plan()
        return cache[variant]

    return get


# ------------------------------------------------------------------------------------ LGR / NLP
@pytest.mark.parametrize("n", [1, 2, 3, 6, 12])
def test_lgr_quadrature_differentiation_integration_exact_on_polynomials(n):
    tau, w = lgr.points(n), lgr.weights(n)
    assert tau[0] == -1.0 and np.all(np.diff(tau) > 0) and tau[-1] < 1.0
    k = 2 * n - 2  # LGR quadrature exact to degree 2n - 2
    assert abs(w @ tau**k - (1 - (-1) ** (k + 1)) / (k + 1)) < 1e-13
    s = lgr.support(n)
    assert np.allclose(lgr.radau_differentiation(n) @ s**n, n * tau ** (n - 1), atol=1e-11)
    assert np.allclose(lgr.integration_matrix(n) @ tau ** (n - 1), (s[1:] ** n - (-1) ** n) / n, atol=1e-12)


@pytest.mark.parametrize("free_tf,tension", [(False, False), (True, False), (False, True), (True, True)])
def test_structured_derivatives_equal_casadi_ad_of_the_plain_nlp(free_tf, tension):
    mesh = ocp.Mesh((0.2, 0.5, 0.3), (3, 5, 4))
    tr = tx.Transcription(mesh, "coupled", free_tf, (1e-8, 100, 10.0), tension=tension)
    assert tr.n_con == 6 * mesh.n_collocation + (mesh.n_collocation if tension else 0)
    ref = tx.reference_nlp(tr)
    z, p = ref["x"], ref["p"]
    lam_f, lam_g = ca.SX.sym("lf"), ca.SX.sym("lg", tr.n_con)
    jac = ca.Function("J", [z, p], [ca.jacobian(ref["g"], z)])
    grad = ca.Function("G", [z, p], [ca.gradient(ref["f"], z)])
    hess = ca.Function("H", [z, p, lam_f, lam_g],
                       [ca.triu(ca.hessian(lam_f * ref["f"] + ca.dot(lam_g, ref["g"]), z)[0])])
    rng = np.random.default_rng(1)
    zz = rng.normal(size=tr.n_vars)
    if free_tf:
        zz[-1] = 2.3
    pp = np.concatenate([model.Params().vector(), [230.0, 0.05, 0.1, -0.03, 100.0]])
    lf, lg = 0.7, rng.normal(size=tr.n_con)
    _, g1 = tr.fn_grad_f(zz, pp)
    _, j1 = tr.fn_jac_g(zz, pp)
    h1 = tr.fn_hess_l(zz, pp, lf, lg)
    pairs = [(g1, grad(zz, pp)), (j1, jac(zz, pp)), (h1, hess(zz, pp, lf, lg))]
    if tension:
        # the tension rows on their own scale: their Jacobian rows, and the Hessian of their multipliers alone
        nd = tr.n_defects
        g_val, _ = tr.fn_jac_g(zz, pp)
        t_ref = np.asarray(ca.Function("T", [z, p], [ref["g"][nd:]])(zz, pp)).ravel()
        assert np.max(np.abs(np.asarray(g_val).ravel()[nd:] - t_ref)) <= 1e-12 * max(1.0, np.max(np.abs(t_ref)))
        lt = np.concatenate([np.zeros(nd), rng.normal(size=tr.nc)])
        pairs += [(ca.densify(j1)[nd:, :], ca.densify(jac(zz, pp))[nd:, :]),
                  (tr.fn_hess_l(zz, pp, 0.0, lt), hess(zz, pp, 0.0, lt))]
    for mine, theirs in pairs:
        mine, theirs = np.array(ca.densify(mine)), np.array(ca.densify(theirs))
        assert np.max(np.abs(theirs)) > 0  # not trivially zero
        assert np.max(np.abs(mine - theirs)) <= 1e-12 * max(1.0, np.max(np.abs(theirs)))


# ---------------------------------------------------------------------------------- solutions
@pytest.mark.parametrize("variant", VARIANTS)
def test_ocp_converges_with_boundary_conditions_and_bounds(plans, variant):
    res = plans(variant)
    assert res.ok, res.reason
    assert res.ipopt_status in ocp.SUCCESS_STATUSES
    cfg = res.config
    traj = res.trajectory
    assert traj.info["model"] == variant
    assert np.allclose(traj.x[0], scenario.initial_state(), atol=1e-9)
    assert np.allclose(traj.x[-1], scenario.final_state(), atol=1e-6)
    assert traj.t[0] == 0.0 and traj.t[-1] == pytest.approx(cfg.tf_s)
    assert np.all(traj.u >= cfg.input_lower - 1e-8) and np.all(traj.u <= cfg.input_upper + 1e-8)
    assert np.all(np.abs(traj.x[:, 4]) <= cfg.phi_max + 1e-8)
    # xdot comes from the model at the nodes
    f = model.dynamics(variant)
    assert np.allclose(traj.xdot[5], np.asarray(f(traj.x[5], traj.u[5], cfg.params.vector())).ravel())
    assert math.isfinite(res.cost) and res.cost > 0
    assert res.iterations > 0 and res.solve_time_s > 0


@pytest.mark.parametrize("variant", ["coupled", "rod"])
def test_dense_resampling_is_consistent_and_keeps_bounds(plans, variant):
    res = plans(variant)
    cfg = res.config
    dense = res.dense(1.0)
    assert dense.t[0] == 0.0 and dense.t[-1] == pytest.approx(res.tf)
    assert np.all(np.diff(dense.t) > 0) and np.max(np.diff(dense.t)) <= 1.0 + 1e-9
    gap = np.abs(res.trajectory.t[:, None] - dense.t[None, :]).min(axis=1)
    assert np.all(gap < 1e-6)  # the collocation nodes are samples
    # the polynomials pass through the nodes
    x_nodes, u_nodes = res.solution.evaluate(res.trajectory.t[:-1])
    assert np.allclose(x_nodes, res.trajectory.x[:-1], rtol=1e-9, atol=1e-9)
    assert np.allclose(u_nodes, res.trajectory.u[:-1], rtol=1e-9, atol=1e-12)
    assert np.all(dense.u >= cfg.input_lower) and np.all(dense.u <= cfg.input_upper)
    # consumers sample with Hermite / linear interpolation: stays within the attitude bound to tolerance
    phi = np.array([dense.sample(t)[0][4] for t in np.linspace(0, res.tf, 3001)])
    assert np.max(np.abs(phi)) <= cfg.phi_max * (1 + 1e-3)
    assert np.max(np.abs(dense.x[:, 4])) <= cfg.phi_max * (1 + 1e-3)


def test_refinement_drives_error_below_tolerance(plans):
    res = plans("coupled")
    hist = res.mesh_history
    tol = res.config.mesh_tolerance
    assert len(hist) >= 2
    assert hist[0]["max_error"] > tol  # the initial mesh is not good enough...
    assert res.error_estimate <= tol and hist[-1]["max_error"] == res.error_estimate  # ...the final one is
    assert res.mesh_converged
    assert hist[-1]["nodes"] > hist[0]["nodes"]
    assert res.mesh.n_intervals == hist[-1]["intervals"]
    for h in hist:
        assert {"intervals", "degrees", "max_error", "cost", "nodes"} <= set(h)


def _resimulate(res, rtol=1e-10):
    """Integrate the plan's own model with the control interpolant, interval by interval."""
    sol, cfg = res.solution, res.config
    f, p = model.dynamics(cfg.model), cfg.params.vector()
    x = sol.X[0].copy()
    b, off = sol.interval_times, sol.mesh.offsets
    for k, n in enumerate(sol.mesh.degrees):
        coef = np.polynomial.legendre.legfit(lgr.points(n), sol.U[off[k]:off[k] + n], n - 1)
        t0, h = b[k], b[k + 1] - b[k]

        def rhs(t, xx, coef=coef, t0=t0, h=h):
            u = np.polynomial.legendre.legval(2 * (t - t0) / h - 1, coef)
            u = np.clip(u, cfg.input_lower, cfg.input_upper)
            return np.asarray(f(xx, u, p)).ravel()

        x = solve_ivp(rhs, (b[k], b[k + 1]), x, method="DOP853", rtol=rtol, atol=1e-12).y[:, -1]
    return x


def test_plan_resimulated_on_its_model_ends_at_the_capture_point(plans):
    res = plans("coupled")
    x_end = _resimulate(res)
    miss = np.linalg.norm(model.point_C(x_end) - np.array(scenario.CAPTURE_POINT_XZ_M))
    assert miss < 0.05, f"open-loop re-simulation misses C by {miss:.4f} m"


def test_deploy_acceleration_is_smooth_decelerate_keep_decelerate(plans):
    res = plans("chapter")
    dense = res.dense(1.0)
    a, t = dense.u[:, 0], dense.t
    # no chattering: total variation close to the minimum of a -0.2 -> -0.02 -> final-decel profile
    tv = float(np.sum(np.abs(np.diff(a))))
    assert tv < 0.6, f"total variation {tv:.3f} m/s^2 suggests chattering"
    inner = (t >= 10.0) & (t <= t[-1] - 2.0)
    seconds = inner & np.isclose(t, np.round(t))
    assert np.max(np.abs(np.diff(a[seconds]))) < 0.012  # no jumps between neighbouring 1 s samples
    # the chapter's strategy
    assert np.all(a[t <= 2.0] < -0.19)  # first deceleration at the bound
    keep = (t > 20) & (t < 140)
    assert np.all(np.abs(a[keep] + 0.02) < 2e-3)  # keep at about -0.02
    second = t[(t > 20) & (a < -0.025)].min()
    assert 130.0 <= second <= 175.0  # second, gradual deceleration from about 150 s
    assert a[(t > 190) & (t < 215)].min() < -0.07


# ----------------------------------------------------------------------- tether tension constraint
@pytest.fixture(scope="module")
def taut_plan():
    """Coupled default plan with the tether kept taut: tension at C >= 0 N at every collocation point."""
    return ocp.Planner(ocp.PlannerConfig(min_tether_tension_N=0.0)).plan()


def test_tension_constraint_keeps_the_tether_taut_at_some_fuel_cost(plans, taut_plan):
    free, res = plans("coupled"), taut_plan
    cfg = res.config
    assert res.ok and res.mesh_converged, res.reason
    T = model.tether_force("coupled")
    p = cfg.params.vector()
    # the finding: unconstrained, the straight tether would have to push (slack)
    assert ocp.node_tensions(free.solution, free.config).min() < -0.02
    t_nodes = ocp.node_tensions(res.solution, cfg)
    assert t_nodes.min() >= -1e-6  # imposed at the collocation points (IPOPT constr_viol_tol 1e-8 scaled = 1e-9 N)
    assert res.trajectory.info["tension_min_at_nodes_N"] == pytest.approx(t_nodes.min())
    # between the nodes: the control polynomials are not constrained there. At an interval boundary the resampling
    # may evaluate the previous interval's control polynomial extrapolated to its end (controls may jump there,
    # that point is no collocation point), so boundaries are excluded; inside the intervals the dip is measured
    # 3.3e-5 N (0.1 % of the unconstrained -0.023 N), checked with 1e-4 N
    dense = res.dense(1.0)
    td = np.asarray(T(dense.x.T, dense.u.T, p))[0]
    at_boundary = np.abs(dense.t[:, None] - res.solution.interval_times[None, :]).min(axis=1) < 1e-6
    assert td[~at_boundary].min() >= -1e-4
    assert res.cost >= free.cost * (1 - 1e-9)  # a constraint can only cost fuel (+0.4 % measured)
    assert res.cost < free.cost * 1.05
    assert np.allclose(res.trajectory.x[-1], scenario.final_state(), atol=1e-6)


def test_tension_constraint_replan_warm_starts_its_duals(taut_plan):
    cold = taut_plan
    x20, _ = cold.solution.evaluate([20.0])
    warm = ocp.Planner(cold.config).replan(x20[0] + np.array([0.1, 0.0, math.radians(0.01), 0, 0, 0]), 20.0, cold)
    assert warm.ok, warm.reason
    assert warm.mesh_history[0]["warm_start"] and warm.iterations < cold.iterations / 2
    assert ocp.node_tensions(warm.solution, warm.config).min() >= -1e-6
    # duals of an unconstrained plan: the tension rows start at 0 (the sizes differ)
    tr = ocp.SOLVER_CACHE.get(cold.mesh, "coupled", False, cold.config.solver_key(), True)
    free_warm = dict(cold.warm_data, lam_g=cold.warm_data["lam_g"][:tr.n_defects])
    _, lam_x, lam_g = ocp.transfer_guess(cold.solution, free_warm, tr, cold.tf, 0.0, cold.config,
                                         cold.config.initial_state(), cold.config.final_state())
    assert lam_g.size == tr.n_con and np.all(lam_g[tr.n_defects:] == 0.0)
    _, _, lam_g_same = ocp.transfer_guess(cold.solution, cold.warm_data, tr, cold.tf, 0.0, cold.config,
                                          cold.config.initial_state(), cold.config.final_state())
    assert np.allclose(lam_g_same, cold.warm_data["lam_g"], rtol=1e-9, atol=1e-12)  # same mesh: exact transfer


@pytest.mark.parametrize("value", [-0.01, float("nan"), float("inf"), True, "taut"])
def test_bad_min_tension_raises(value):
    with pytest.raises(ocp.PlannerConfigError):
        ocp.PlannerConfig(min_tether_tension_N=value)


def test_min_tension_is_off_by_default_and_in_the_cache_key():
    assert ocp.PlannerConfig().min_tether_tension_N is None and not ocp.PlannerConfig().tension_constrained
    mesh = ocp.Mesh.uniform(2, 3)
    off = ocp.SOLVER_CACHE.get(mesh, "rod", False, (1e-8, 100, 10.0))
    on = ocp.SOLVER_CACHE.get(mesh, "rod", False, (1e-8, 100, 10.0), True)
    assert off is not on and not off.tension and on.tension and on.n_con == off.n_con + mesh.n_collocation


def test_regularization_has_small_effect_on_fuel():
    base = dict(model="rod", mesh_tolerance=1e-4)
    j_small = ocp.plan(ocp.PlannerConfig(deploy_reg_weight=1e-3, **base)).cost
    j_default = ocp.plan(ocp.PlannerConfig(**base)).cost
    assert j_default >= j_small * (1 - 1e-4)  # regularizing can only cost fuel...
    assert (j_default - j_small) / j_small < 0.01  # ...but less than 1 %


# ------------------------------------------------------------------------------- failures
def test_infeasible_final_time_is_reported_before_solving():
    res = ocp.Planner(ocp.PlannerConfig(tf_s=150.0)).plan()
    assert res.status == "failure" and res.trajectory is None
    assert "infeasible" in res.reason and "tf=150" in res.reason
    assert res.ipopt_status == "not_run"


def test_infeasible_problem_detected_by_ipopt_is_a_failure():
    res = ocp.Planner(ocp.PlannerConfig(model="rod", thrust_max=1e-3, max_wall_time_s=10.0)).plan()
    assert res.status == "failure" and res.trajectory is None
    assert res.ipopt_status not in ocp.SUCCESS_STATUSES
    assert "IPOPT status" in res.reason


def test_wall_time_limit_gives_failure():
    res = ocp.Planner(ocp.PlannerConfig(model="rod", max_wall_time_s=0.05, mesh_intervals=40)).plan()
    assert res.status == "failure"
    assert "Maximum_WallTime_Exceeded" in res.reason


@pytest.mark.parametrize("bad", [dict(deploy_accel_min=-0.01, deploy_accel_max=-0.02), dict(phi_min=0.1, phi_max=0.0),
                                 dict(x0=(1.0, float("nan"), 0, 0, 0, 0)), dict(model="string"), dict(thrust_max=0.0),
                                 dict(mesh_degree=1, degree_min=1), dict(tf_s=-5.0)])
def test_bad_settings_raise_clear_errors(bad):
    with pytest.raises(ocp.PlannerConfigError):
        ocp.PlannerConfig(**bad)


def test_bad_initial_states_are_failures_not_exceptions():
    planner = ocp.Planner(ocp.PlannerConfig(model="rod"))
    nan = planner.plan(x0=[1.0, 10.0, float("nan"), 0, 0, 0])
    assert nan.status == "failure" and "non-finite" in nan.reason
    tilted = planner.plan(x0=[1.0, 10.0, 0, 0, math.radians(3.0), 0])
    assert tilted.status == "failure" and "attitude" in tilted.reason


# ---------------------------------------------------------------------------- warm start, tf
def test_warm_replan_from_a_perturbed_state(plans):
    cold = plans("coupled")
    x20, _ = cold.solution.evaluate([20.0])
    x_new = x20[0] + np.array([0.1, 0.0, math.radians(0.01), 0.0, 0.0, 0.0])  # a tracking error
    warm = ocp.Planner(cold.config).replan(x_new, 20.0, cold)
    assert warm.ok, warm.reason
    assert warm.mesh_history[0]["warm_start"]
    assert warm.tf == pytest.approx(cold.tf - 20.0)
    assert np.allclose(warm.trajectory.x[0], x_new) and np.allclose(warm.trajectory.x[-1], scenario.final_state())
    assert warm.iterations < cold.iterations / 2  # primal-dual warm start on the cut mesh
    assert warm.mesh_converged
    assert warm.error_estimate <= cold.config.mesh_tolerance * cold.config.replan_tolerance_factor
    # a larger perturbation still converges (possibly with refinement)
    big = ocp.Planner(cold.config).replan(x20[0] + np.array([0.5, 0.01, math.radians(0.2), 0, 0, 0]), 20.0, cold)
    assert big.ok, big.reason


def test_free_final_time_with_time_weight():
    cfg = ocp.PlannerConfig(model="rod", free_tf=True, time_weight=0.05, mesh_tolerance=1e-4)
    res = ocp.plan(cfg)
    assert res.ok, res.reason
    lo, hi = ocp.feasible_tf_range(cfg)
    assert lo <= res.tf <= hi and cfg.tf_min_s <= res.tf <= cfg.tf_max_s
    assert res.objective == pytest.approx(res.cost + cfg.deploy_reg_weight * res.regularization + 0.05 * res.tf,
                                          rel=1e-6)
    # a heavier time weight buys a shorter flight
    faster = ocp.plan(cfg.replace(time_weight=0.2))
    assert faster.ok and faster.tf < res.tf


# ------------------------------------------------------------------------------------- CLI
def test_cli_prints_json_and_writes_a_loadable_trajectory(tmp_path, capsys):
    from tsr_msgs_py.views import Trajectory

    out = tmp_path / "plan.npz"
    rc = cli.main(["--scenario", "chapter", "--model", "rod", "--tol", "1e-4", "--json", "--out", str(out)])
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert rc == 0 and summary["status"] == "success"
    for key in ("cost", "tf", "solve_time_s", "iterations", "mesh_intervals", "error_estimate", "model"):
        assert key in summary
    assert "mesh iteration 0" in captured.err
    traj = Trajectory.load(out)
    assert traj.info["model"] == "rod" and traj.duration == pytest.approx(summary["tf"])
    data = np.load(out)
    assert data["mesh_degrees"].size == summary["mesh_intervals"]


def test_cli_min_tension(capsys):
    rc = cli.main(["--model", "rod", "--tol", "1e-4", "--min-tension", "0", "--json", "--quiet"])
    summary = json.loads(capsys.readouterr().out)
    assert rc == 0 and summary["status"] == "success" and summary["min_tether_tension_N"] == 0.0
    assert summary["tension_min_at_nodes_N"] >= -1e-6
    assert cli.main(["--min-tension", "-1", "--json", "--quiet"]) == 2
    capsys.readouterr()


def test_cli_failure_exit_code(capsys):
    rc = cli.main(["--tf", "100", "--json", "--quiet"])
    summary = json.loads(capsys.readouterr().out)
    assert rc == 1 and summary["status"] == "failure" and summary["reason"]
