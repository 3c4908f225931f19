"""The lumped-mass (beads) tether plant: invariants, string behaviour, limits, interface."""
import math

import numpy as np
import pytest

from tsr_plant import model, scenario
from tsr_plant.beads import BETA, DEFAULT_EA_N, BeadsTether, TetherConfig
from tsr_plant.plant_core import PLANT_VARIANTS, Plant, PlantConfig

W0 = model.Params().omega


def fly(b, u, periods, every=1, probe=None):
    out = []
    for i in range(periods):
        b.step(np.asarray(u, dtype=float))
        if probe is not None and i % every == 0:
            out.append(probe(b))
    return np.array(out)


def test_defaults_are_the_chapter_kevlar_line():
    cfg = TetherConfig()
    assert DEFAULT_EA_N == pytest.approx(100e9 * 0.0045 / 1440)  # E A with A = mu / rho
    assert cfg.EA_N == pytest.approx(3.125e5) and cfg.n_beads == 20 and cfg.alpha_s >= 0
    assert BETA == pytest.approx(5 / 14)
    assert "beads" in PLANT_VARIANTS and set(model.VARIANTS) < set(PLANT_VARIANTS)


def _jacobi_drift(substeps, l_dot=0.0, omega=W0, periods=10000):
    p = model.Params(omega=omega)
    b = BeadsTether(TetherConfig(n_beads=5, alpha_s=0.0, reference_length_m=300.0, substeps=substeps), p, 0.1,
                    [300.0, l_dot, 0.4, 0.05, 0.4, 0.05])  # fixed length (l0_dot = 0), spinning, taut
    js = fly(b, np.zeros(4), periods, 10, lambda b: b.jacobi_integral())
    ref = js[20]  # after the 2 s start transient of the (unbalanced, unstrained) initial line
    return np.max(np.abs(js[20:] - ref)) / abs(ref), b


def test_jacobi_integral_is_conserved_at_fixed_length_without_damping():
    drift, b = _jacobi_drift(20)
    assert b.k == 5 and b.paid_out_length == pytest.approx(300.0)
    assert drift < 1e-3  # over 1000 s
    drift_fine, _ = _jacobi_drift(80)
    assert drift_fine < 0.4 * drift  # first-order integrator: the drift is integration error, shrinking with h


def test_jacobi_check_can_fail_while_paying_out():
    drift, _ = _jacobi_drift(20, l_dot=1.0, periods=3000)
    assert drift > 1e-2


def test_angular_momentum_about_p_is_conserved_while_paying_out_without_orbit():
    p = model.Params(omega=0.0, mu=0.05)  # heavier line: the tether matters
    b = BeadsTether(TetherConfig(n_beads=10, reference_length_m=200.0, substeps=10), p, 0.1,
                    [5.0, 2.0, 0.3, 0.05, 0.1, -0.2])  # paying out at 2 m/s, no thrust
    h0 = b.angular_momentum()
    hs = fly(b, np.zeros(4), 1000, 1, lambda b: b.angular_momentum())
    assert b.splits == 10 and b.paid_out_length == pytest.approx(205.0)  # beads were split off
    assert np.max(np.abs(hs - h0)) / abs(h0) < 1e-9


def test_tether_mass_is_mu_times_paid_out_length_at_all_times():
    p = model.Params()
    b = BeadsTether(TetherConfig(n_beads=20), p, 0.1, scenario.initial_state())
    errs = fly(b, [-0.02, 0.0, 0.0, 0.0], 1500, 1, lambda b: b.total_mass - p.mu * b.paid_out_length)
    assert b.k >= 12
    assert np.max(np.abs(errs)) < 1e-12


def test_a_string_never_pushes_buckles_and_snaps_taut_again():
    cfg = PlantConfig(variant="beads", initial_state=(200.0, 0.0, 0.3, 0.0, 0.3, 0.0), end_time_s=0.0,
                      tether=TetherConfig(n_beads=10, reference_length_m=200.0))
    plant = Plant(cfg)
    reports = []
    for k in range(900):
        # thrust toward P along x_B (= along the line) for 20 s, then away from P for 70 s
        u = [0.0, -0.2 if k < 200 else 0.2, 0.0, -0.5 * plant.x[4] + 0.3 - 2.0 * plant.x[5]]
        plant.advance(u)
        reports.append(plant.tether_state())
        assert np.all(plant.beads.tension_min >= 0)
        assert np.all(plant.beads.tension_max >= plant.beads.tension) and np.all(plant.beads.tension >= plant.beads.tension_min)
        assert np.all(np.isfinite(plant.tether_points()))
    slack = [r["slack"] for r in reports]
    assert any(slack[:250]) and plant.slack_steps > 50
    assert max(r["max_bow_m"] for r in reports) > 1.0  # it buckled
    assert reports[-1]["tension_C_N"] > 0.01 and not reports[-1]["slack"]  # and it is taut again
    assert max(r["max_tension_N"] for r in reports) < 1e3  # no blow-up at the snap
    st = plant.tether_stats  # peaks over every substep bound the period-end extremes
    assert st["max_substep_tension_C_N"] >= st["max_tension_C_N"] > 0
    assert st["max_substep_tension_P_N"] >= st["max_tension_P_N"] > 0


def _compare_with_straight(variant, mu, n_beads, t_end, x0):
    p = model.Params(mu=mu)
    beads = Plant(PlantConfig(variant="beads", params=p, initial_state=x0, end_time_s=0.0,
                              tether=TetherConfig(n_beads=n_beads, reference_length_m=x0[0])))
    straight = Plant(PlantConfig(variant=variant, params=p, initial_state=x0, end_time_s=0.0))
    worst = 0.0
    for _ in range(int(t_end / 0.1)):
        beads.advance(np.zeros(4))
        straight.advance(np.zeros(4))
        worst = max(worst, float(np.linalg.norm(model.point_C(beads.x) - model.point_C(straight.x))))
    return worst, beads, straight


def test_agrees_with_coupled_when_spinning_taut():
    # fixed length 500 m spinning at 0.02 rad/s: tension ~0.4 N, the line stays straight
    worst, beads, coupled = _compare_with_straight("coupled", model.Params().mu, 20, 200.0,
                                                   (500.0, 0.0, 0.3, 0.02, 0.3, 0.02))
    assert not beads.tether_state()["slack"] and beads.tether_state()["max_bow_m"] < 0.5
    assert worst < 0.05  # m (5 mm measured), after 200 s and 4 rad of rotation (C moved ~2 km)
    assert abs(math.remainder(beads.x[2] - coupled.x[2], 2 * math.pi)) < 2e-3


def test_agrees_with_rod_when_the_line_is_massless_and_taut():
    worst, beads, rod = _compare_with_straight("rod", 1e-7, 5, 200.0, (500.0, 0.0, 0.3, 0.02, 0.3, 0.02))
    assert worst < 0.05  # 7 mm measured
    assert abs(math.remainder(beads.x[4] - rod.x[4], 2 * math.pi)) < 1e-3


@pytest.mark.parametrize("changes, reason", [
    ({"n_beads": 0}, "n_beads"), ({"n_beads": 100000}, "n_beads"), ({"EA_N": 0.0}, "EA_N"),
    ({"EA_N": -3e5}, "EA_N"), ({"alpha_s": -0.01}, "alpha_s"), ({"EA_N": math.nan}, "finite"),
    ({"substeps": 0}, "substeps"), ({"n_beads": 2.5}, "integer"), ({"reference_length_m": -1.0}, "reference"),
])
def test_bad_tether_parameters_are_refused_with_the_reason(changes, reason):
    with pytest.raises(model.ModelError, match=reason):
        TetherConfig(**changes)


def test_beads_plant_interface():
    with pytest.raises(model.ModelError, match="cannot reel in"):
        PlantConfig(variant="beads", initial_state=(10.0, -1.0, 0, 0, 0, 0))
    with pytest.raises(model.ModelError, match="variant"):
        PlantConfig(variant="lumped")
    plant = Plant(PlantConfig(variant="beads"))
    np.testing.assert_allclose(plant.x, scenario.initial_state(), atol=1e-12)
    applied, mask = plant.advance([-1.0, 0.0, 0.0, 0.0])
    assert applied[0] == -0.2 and mask.tolist() == [True, False, False, False]
    report = plant.tether_state()
    for key in ("tension_C_N", "tension_P_N", "paid_out_length_m", "paid_out_rate_mps", "max_bow_m", "slack"):
        assert key in report
    assert plant.tether_points().shape == (2, 2)  # P and C until the first bead splits off
    assert plant.x.shape == (6,) and plant.k == 1
    for variant in model.VARIANTS:
        straight = Plant(PlantConfig(variant=variant))
        straight.advance([-0.02, 0, 0, 0])
        assert straight.tether_points().shape == (2, 2)
        assert straight.tether_state()["paid_out_length_m"] == pytest.approx(straight.x[0])


def test_passive_deployer_does_not_reel_in():
    plant = Plant(PlantConfig(variant="beads", initial_state=(50.0, 0.5, 0.0, 0.0, 0.0, 0.0)))
    for _ in range(100):
        plant.advance([-0.2, 0.0, 0.0, 0.0])
    report = plant.tether_state()
    assert report["paid_out_rate_mps"] == 0.0 and report["paid_out_length_m"] >= 50.0


def test_nan_integration_raises_floating_point_error():
    plant = Plant(PlantConfig(variant="beads"))
    with pytest.raises(FloatingPointError, match="diverged at t=0.000"):
        plant.advance([math.nan, 0.0, 0.0, 0.0])
