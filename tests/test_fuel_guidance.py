"""The fuel-cost (L1) tether-aware guidance (guidance.BrakeGuidanceConfig(cost="fuel"), docs/approach.md section 16)."""
import numpy as np
import pytest

from tsr_controller.approach import controller as ctl
from tsr_controller.approach import guidance as gd
from tsr_controller.approach.inputs import cartesian_from_polar
from tsr_plant import scenario
from tsr_plant.model import Params

T_F = 300.0


def _chord_axes_fuel(s) -> float:
    """integral |F along the chord| + |F across it| dt of a plan, trapezoid on its nodes (computed here)."""
    r, f = s["x"][:2], s["F"]
    e = r / np.linalg.norm(r, axis=0)
    l1 = np.abs(e[0] * f[0] + e[1] * f[1]) + np.abs(-e[1] * f[0] + e[0] * f[1])
    return float(np.trapezoid(l1, s["t"]))


@pytest.fixture(scope="module")
def plans():
    p = Params()
    r0, v0 = cartesian_from_polar(scenario.initial_state(deviation=False))
    out = {}
    for cost in ("energy", "fuel"):
        g = gd.BrakeGuidanceConfig(cost=cost, intervals=120)
        out[cost] = (g, gd.plan(T_F, r0, v0, scenario.CAPTURE_POINT_XZ_M, p.m_B, p.omega, g))
    return out, r0, v0


def test_fuel_plan_satisfies_its_constraints(plans):
    (g, s), r0, v0 = plans[0]["fuel"], plans[1], plans[2]
    rn = np.linalg.norm(s["x"][:2], axis=0)
    cap = g.tension_floor_N + (g.tension_brake_N - g.tension_floor_N) / (1 + (rn / g.brake_length_m) ** 4)
    assert np.all(s["T"] >= g.tension_floor_N - 1e-6) and np.all(s["T"] <= cap + 1e-6)
    assert np.all(np.linalg.norm(s["F"], axis=0) <= g.thrust_max_N + 1e-6)
    assert np.allclose(s["x"][:, 0], np.r_[r0, v0], atol=1e-6)
    assert np.allclose(s["x"][:, -1], [1000.0, -1000.0, 0.0, 0.0], atol=1e-6)
    range_rate = np.sum(s["x"][:2] * s["x"][2:], axis=0) / rn
    assert g.range_rate_slope_m_s2 > 0  # the fuel plan's default: the reel pays out until t_f
    assert np.all(range_rate >= g.range_rate_slope_m_s2 * (T_F - s["t"]) - 1e-6)  # (and the passive reel)
    # the collocation defects: the trapezoid rule holds between the nodes
    h = np.diff(s["t"])
    assert np.allclose(s["x"][:, 1:] - s["x"][:, :-1], h / 2 * (s["xdot"][:, 1:] + s["xdot"][:, :-1]), atol=1e-6)
    assert s["fuel_chord_axes_Ns"] == pytest.approx(_chord_axes_fuel(s), rel=1e-6)


def test_fuel_plan_uses_less_fuel_than_the_energy_plan(plans):
    (_, fuel), (_, energy) = plans[0]["fuel"], plans[0]["energy"]
    assert _chord_axes_fuel(fuel) < 0.95 * _chord_axes_fuel(energy)
    # and it is not a free lunch on the other cost: more energy than the energy optimum
    assert np.trapezoid(np.sum(fuel["F"] ** 2, axis=0), fuel["t"]) > np.trapezoid(np.sum(energy["F"] ** 2, axis=0),
                                                                                 energy["t"])


@pytest.mark.parametrize("kw, words", [
    ({"cost": "l1"}, "cost"),
    ({"fuel_energy_weight": -1.0}, "fuel_energy_weight"),
    ({"fuel_rate_weight": float("nan")}, "fuel_rate_weight"),
    ({"tension_brake_N": 0.01}, "tension_brake_N"),
    ({"intervals": 2}, "intervals"),
    ({"range_rate_slope_m_s2": -0.1}, "range_rate_slope_m_s2"),
])
def test_bad_guidance_configuration_is_refused_with_the_reason(kw, words):
    with pytest.raises(ctl.ApproachConfigError, match=words):
        gd.BrakeGuidanceConfig(**kw)


def test_approach_config_selects_the_guidance_cost():
    with pytest.raises(ctl.ApproachConfigError, match="guidance_cost"):
        ctl.ApproachConfig(guidance_cost="fuel-ish")
    cfg = ctl.default_config("tether-aware", 230.0, guidance_cost="fuel")
    assert cfg.guidance_cost == "fuel" and ctl.default_config("tether-aware").guidance_cost == "energy"


def test_the_fuel_approach_is_registered():
    from tsr_sil import approaches
    assert "tether-aware-fuel" in approaches.APPROACHES and not approaches.uses_plan("tether-aware-fuel")
