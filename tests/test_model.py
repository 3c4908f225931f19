"""The dynamics model: derivation check against the Lagrangian, invariants, API contract."""
import math

import casadi as ca
import numpy as np
import pytest

from lagrangian_reference import reference_dynamics
from tsr_plant import model, scenario
from tsr_plant.integrator import Stepper

RNG = np.random.default_rng(7)


def random_states(n):
    for _ in range(n):
        x = np.array([RNG.uniform(1, 1500), RNG.uniform(-10, 10), RNG.uniform(-1.2, 1.2),
                      RNG.uniform(-0.05, 0.05), RNG.uniform(-1.2, 1.2), RNG.uniform(-0.5, 0.5)])
        u = RNG.uniform(-0.2, 0.2, 4)
        p = model.Params().vector() * np.array([1, 1, 1, 1, 1, RNG.uniform(0.5, 30)])
        yield x, u, p


@pytest.mark.parametrize("variant, tether_mass", [("coupled", True), ("rod", False)])
def test_matches_equations_derived_from_the_lagrangian(variant, tether_mass):
    ref = reference_dynamics(tether_mass)
    for x, u, p in random_states(300):
        got = np.array(model.dynamics(variant)(x, u, p)).ravel()
        want = np.array(ref(x, u, p)).ravel()
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)


def test_chapter_variant_differs_only_by_the_tether_coriolis_terms():
    ref = reference_dynamics(True)
    worst = 0.0
    for x, u, p in random_states(200):
        got = np.array(model.dynamics("chapter")(x, u, p)).ravel()
        want = np.array(ref(x, u, p)).ravel()
        worst = max(worst, np.max(np.abs(got - want)))
        x_still = x.copy()
        x_still[1] = 0.0  # without deployment the missing terms vanish
        np.testing.assert_allclose(np.array(model.dynamics("chapter")(x_still, u, p)).ravel(),
                                   np.array(ref(x_still, u, p)).ravel(), rtol=1e-9, atol=1e-12)
    assert worst > 1e-4


def test_rod_equals_coupled_without_tether_mass():
    for x, u, p in random_states(100):
        p0 = p.copy()
        p0[2] = 0.0
        np.testing.assert_allclose(np.array(model.dynamics("rod")(x, u, p)).ravel(),
                                   np.array(model.dynamics("coupled")(x, u, p0)).ravel(), rtol=1e-12, atol=1e-15)


def integrate(variant, params, x0, u, t_end, n_out=50):
    x, uu, p = ca.SX.sym("x", 6), ca.SX.sym("u", 4), ca.SX.sym("p", 6)
    dae = {"x": x, "p": ca.vertcat(uu, p), "ode": model.dynamics(variant)(x, uu, p)}
    grid = np.linspace(0, t_end, n_out)
    f = ca.integrator("check", "cvodes", dae, 0.0, grid[1:], {"abstol": 1e-12, "reltol": 1e-12,
                                                              "max_num_steps": 200000})
    xs = np.array(f(x0=x0, p=np.concatenate([u, params.vector()]))["xf"]).T
    return np.vstack([x0, xs])


@pytest.mark.parametrize("variant", model.VARIANTS)
def test_jacobi_integral_is_conserved_at_constant_length(variant):
    params = model.Params(omega=20 * model.Params().omega)  # faster orbit: more motion per second
    x0 = np.array([300.0, 0.0, 0.4, 0.01, -0.3, 0.2])
    xs = integrate(variant, params, x0, np.zeros(4), 2000.0)
    h = np.array([model.jacobi_integral(x, variant, **dataclass_dict(params)) for x in xs])
    scale = abs(params.m_B * (xs[:, 0] * xs[:, 3]).max() ** 2) + abs(h[0])
    assert np.ptp(xs[:, 2]) > 0.1, "the test must exercise the motion"
    assert np.max(np.abs(h - h[0])) / scale < 1e-8


def test_jacobi_check_can_fail_when_the_tether_deploys():
    params = model.Params(omega=20 * model.Params().omega)
    x0 = np.array([300.0, 2.0, 0.4, 0.01, -0.3, 0.2])
    xs = integrate("coupled", params, x0, np.zeros(4), 500.0)
    h = np.array([model.jacobi_integral(x, "coupled", **dataclass_dict(params)) for x in xs])
    assert np.max(np.abs(h - h[0])) / abs(h[0]) > 1e-3


def dataclass_dict(params):
    return {n: getattr(params, n) for n in model.PARAM_NAMES}


@pytest.mark.parametrize("variant, conserved", [("coupled", True), ("rod", True), ("chapter", False)])
def test_angular_momentum_while_deploying_without_orbit(variant, conserved):
    params = model.Params(omega=0.0, mu=0.05)  # heavier tether: tether terms matter
    x0 = np.array([5.0, 2.0, 0.3, 0.05, 0.1, -0.2])  # l_dot = 2 m/s, l_ddot0 = 0, no thrust
    xs = integrate(variant, params, x0, np.zeros(4), 100.0)
    hs = np.array([model.angular_momentum(x, variant, **dataclass_dict(params)) for x in xs])
    drift = np.max(np.abs(hs - hs[0])) / abs(hs[0])
    assert xs[-1, 0] > 200.0
    if conserved:
        assert drift < 1e-6  # integrator tolerance; the chapter variant drifts by O(1)
    else:
        assert drift > 1e-2  # the chapter's eq. 5.27 omits the tether's Coriolis force


def test_xdot_api_shape_params_and_errors():
    x, u = scenario.initial_state(), np.array([-0.1, 0.01, 0.02, 0.0])
    out = model.xdot(x, u)
    assert out.shape == (6,) and out[0] == x[1] and out[1] == u[0]
    heavier = model.xdot(x, u, m_B=4.0)
    assert not np.allclose(out, heavier)
    np.testing.assert_allclose(model.xdot(x, u, variant="rod"), model.xdot(x, u, variant="coupled", mu=0.0))
    with pytest.raises(model.ModelError, match="unknown model parameter"):
        model.xdot(x, u, mass=3)
    with pytest.raises(model.ModelError, match="6 elements"):
        model.xdot(x[:5], u)
    with pytest.raises(model.ModelError, match="variant"):
        model.xdot(x, u, variant="string")
    with pytest.raises(model.ModelError, match="m_B"):
        model.Params(m_B=-1.0)
    with pytest.raises(model.ModelError, match="finite"):
        model.Params(omega=float("nan"))


def test_points_c_and_b_match_the_scenario_geometry():
    xf = scenario.final_state()
    np.testing.assert_allclose(model.point_C(xf), scenario.CAPTURE_POINT_XZ_M, atol=1e-9)
    x_dev = scenario.initial_state(deviation=True)
    np.testing.assert_allclose(model.point_C(x_dev), [1.0958, -0.0959], atol=1e-4)  # chapter, section 5.3
    b = model.point_B([10.0, 0, 0, 0, math.radians(90), 0], d=0.3)
    np.testing.assert_allclose(b, [10.0, -0.3], atol=1e-12)  # phi > 0 turns x_B away from Earth
    assert model.Params().omega == pytest.approx(1.1068e-3, rel=1e-3)


def test_rk4_stepper_agrees_with_adaptive_integration():
    x0, u = scenario.initial_state(deviation=True), np.array([-0.05, 0.1, -0.05, 0.01])
    rk4 = Stepper(dt=0.1, substeps=10)
    cvodes = Stepper(dt=0.1, method="cvodes")
    xa, xb = x0.copy(), x0.copy()
    for _ in range(300):
        xa, xb = rk4.step(xa, u), cvodes.step(xb, u)
    assert abs(xa[0] - xb[0]) < 1e-6
    np.testing.assert_allclose(xa[2:], xb[2:], atol=1e-6)


def test_tether_tension_of_a_steady_rotation_and_of_braking():
    # no orbit, no thrust, length held, robot aligned with the tether: a rigid rotation
    tension, shear = model.tether_force_at_C([50.0, 0.0, 0.3, 0.02, 0.3, 0.02], [0, 0, 0, 0], omega=0.0)
    assert tension == pytest.approx(2.0 * (50.0 + 0.3) * 0.02**2, rel=1e-9)  # m_B (l + d) theta_dot^2
    assert shear == pytest.approx(0.0, abs=1e-12)
    # braking the deployment pulls: tension = -m_B l_ddot
    tension, _ = model.tether_force_at_C([50.0, 5.0, 0.0, 0.0, 0.0, 0.0], [-0.1, 0, 0, 0], omega=0.0)
    assert tension == pytest.approx(0.2, rel=1e-9)
    # accelerating it outward with nothing pushing the robot: the tether would have to push (slack)
    tension, _ = model.tether_force_at_C([50.0, 5.0, 0.0, 0.0, 0.0, 0.0], [0.1, 0, 0, 0], omega=0.0)
    assert tension < 0
