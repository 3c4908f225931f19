"""Why the estimator-in-the-loop flight differs from the load-cell one: per period, the estimated line force at C
against the perfect load cell (read here for the diagnosis only, never used by the controller), fuel per thruster.

  PYTHONPATH=... .venv/bin/python bench/approach_loop_diagnose.py [--beads 20] [--force-psd 1e-4] [--tf 230]
      [--plant coupled] [--reel NAME=VALUE ...]

The record (--dump, .npy, one row per period): t, estimated force at C (x, z), true force at C (x, z), u (4),
deployer reading (l0, l0_dot, T_P), the estimate's C position (x, z) and attitude phi.
"""
from __future__ import annotations

import argparse
import json

import numpy as np

from tsr_plant.navigation import TYPICAL_DEPLOYER_NOISE_STD, TYPICAL_NAV_NOISE_STD

import tsr_sil
from tsr_sil import approaches
from tsr_sil.spec import RunSpec

RECORD: list = []


def main(argv=None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--beads", type=int, default=20)
    p.add_argument("--plant", default="beads", help="plant model: beads (default) or a straight variant "
                   "(coupled, chapter, rod)")
    p.add_argument("--config", nargs="*", default=[], metavar="NAME=VALUE",
                   help="ApproachConfig overrides (numbers), e.g. plan_thrust_max_N=0.12")
    p.add_argument("--reel", nargs="*", default=[], metavar="NAME=VALUE",
                   help="ReelGains overrides, e.g. k_C=5 (numbers, or words: tension_C=magnitude)")
    p.add_argument("--tf", type=float, default=230.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--approach", default="tether-aware")
    p.add_argument("--estimator", nargs="*", default=[], metavar="NAME=VALUE",
                   help="EstimatorConfig overrides, e.g. force_psd=1e-5")
    p.add_argument("--attitude-tau", type=float, default=5.0, help="EstimatedApproach attitude_tau_s")
    p.add_argument("--load-cell", action="store_true", help="the perfect load cell instead of the estimator")
    p.add_argument("--dump", default=None, help="save the per-period record (t, f_est, f_true, u) to this .npy")
    p.add_argument("--k-c", type=float, default=None, help="reel outer-loop gain k_C (default: the approach's)")
    p.add_argument("--no-plan-prior", dest="plan_prior", action="store_false",
                   help="the estimator's force state is the whole line force (not its deviation from the plan)")
    p.add_argument("--gate", type=float, default=3.0, help="EstimatedApproach attitude_gate_sigma")
    a = p.parse_args(argv)
    changes = {k: float(v) for k, v in (s.split("=") for s in a.estimator)}

    def _value(v: str):
        if v.lower() in ("true", "false"):
            return v.lower() == "true"
        try:
            return float(v)
        except ValueError:
            return v
    reel_changes = {k: _value(v) for k, v in (s.split("=") for s in a.reel)}
    if a.k_c is not None:
        reel_changes["k_C"] = a.k_c
    config_changes = {k: float(v) for k, v in (s.split("=") for s in a.config)}

    def factory(spec, trajectory, **_kw):
        from tsr_controller.approach.estimated import EstimatedApproach, estimator_config
        ctrl = approaches.NavigationApproach(spec, trajectory, a.approach, load_cell=False)
        if reel_changes or config_changes:  # reel law / configuration overrides (e.g. the outer loop gain k_C on the tension at C, tether-aware: 10)
            import dataclasses
            from tsr_controller.approach import controller as ctl
            cfg0 = ctl.default_config(a.approach, a.tf, **config_changes)
            cfg0 = dataclasses.replace(cfg0, reel=dataclasses.replace(cfg0.reel, **reel_changes))
            ctrl.approach = ctl.build(cfg0)
        # the decision is made by ctrl.controller (tsr_controller.approach.navigation): swap its parts too
        nav_ctrl = ctrl.controller
        nav_ctrl.approach = ctrl.approach
        if a.load_cell:  # the perfect load cell drives the controller (the reference row)
            ctrl.estimated = nav_ctrl.estimated = None
            nav_ctrl.load_cell = True
            ctrl.needs_load_cell = True
            inner0 = ctrl.command

            def command0(t_ns, inputs):
                u = inner0(t_ns, inputs)
                dep = inputs.deployer
                RECORD.append((t_ns * 1e-9, *inputs.line_force_C, *inputs.line_force_C, *u,
                               dep.l0, dep.l0_dot, dep.tension_P, *inputs.nav.r_C, inputs.nav.phi))
                return u
            ctrl.command = command0
            return ctrl
        cfg = ctrl.approach.cfg
        ctrl.estimated = EstimatedApproach(ctrl.approach, estimator_config(cfg.params, cfg.control_period_s,
                                                                            **changes),
                                            attitude_tau_s=a.attitude_tau, attitude_gate_sigma=a.gate,
                                            plan_prior=a.plan_prior)
        nav_ctrl.estimated = ctrl.estimated
        ctrl.needs_load_cell = True  # the truth comes in for this record only
        inner = ctrl.command

        def command(t_ns, inputs):
            u = inner(t_ns, inputs)
            est = ctrl.estimated.last_estimate
            dep = inputs.deployer
            RECORD.append((t_ns * 1e-9, *est.force_C, *inputs.line_force_C, *u, dep.l0, dep.l0_dot, dep.tension_P,
                           *est.r_C, est.phi))
            return u
        ctrl.command = command
        return ctrl
    factory.uses_plan = False
    approaches.register("diagnose", factory)
    plant = {"plant_model": "beads", "beads": a.beads} if a.plant == "beads" else {"plant_model": a.plant}
    spec = RunSpec(**plant, approach="diagnose", deviation=True, tf_s=a.tf,
                   sensors={"nav_noise_std": list(TYPICAL_NAV_NOISE_STD),
                            "deployer_noise_std": list(TYPICAL_DEPLOYER_NOISE_STD)}, sensor_seed=a.seed)
    s = tsr_sil.fly(spec)
    r = np.array(RECORD)
    if a.dump:
        np.save(a.dump, r)
    t, fe, ft, u = r[:, 0], r[:, 1:3], r[:, 3:5], r[:, 5:9]
    err = np.linalg.norm(fe - ft, axis=1)
    mag = np.linalg.norm(ft, axis=1)
    tension_C_signed = -np.sum(ft * r[:, 12:14], axis=1) / np.linalg.norm(r[:, 12:14], axis=1)
    out = {"status": s["status"], "plant": a.plant, "reel": reel_changes, "config": config_changes, "plan_prior": a.plan_prior, "k_C": a.k_c, "estimator": changes, "attitude_tau_s": a.attitude_tau, "gate_sigma": a.gate, "beads": a.beads if a.plant == "beads" else None,
           "captured": s["captured"], "capture": s["capture"],
           "fuel_per_thruster": s["fuel"], "peak_T_C_N": (s["tether"] or {}).get("peak_substep_tension_C_N"),
           "peak_T_P_N": (s["tether"] or {}).get("peak_substep_tension_P_N"),
           "min_T_C_along_chord_N": float(tension_C_signed.min()), "max_l0_m": float(r[:, 9].max()),
           "F_Bx_saturated_percent": float(100 * np.mean(np.abs(r[:, 6]) >= 0.2 - 1e-9)), "slack_percent": s["slack_percent"],
           "min_tether_tension_N": s["min_tether_tension_N"],
           "force_error_p50_p90_max_N": [float(np.percentile(err, 50)), float(np.percentile(err, 90)), float(err.max())],
           "true_force_p50_N": float(np.median(mag)),
           "periods_true_force_below_10mN_percent": float(100 * np.mean(mag < 0.01)),
           "attitude_thrust_rms_N": float(np.sqrt(np.mean(u[:, 3] ** 2)))}
    for lo, hi in ((0, 30), (30, 100), (100, 200), (200, a.tf), (a.tf, a.tf + 20)):
        m = (t >= lo) & (t < hi)
        out[f"force_err_p50_{lo:g}_{hi:g}s"] = float(np.median(err[m]))
        out[f"true_force_p50_{lo:g}_{hi:g}s"] = float(np.median(mag[m]))
        out[f"F_M_fuel_{lo:g}_{hi:g}s"] = float(np.sum(np.abs(u[m, 3])) * 0.1)
        out[f"C_slack_percent_{lo:g}_{hi:g}s"] = float(100 * np.mean(mag[m] < 1e-9))
    k = int(np.argmax(mag))
    out["max_period_force_C"] = {"t_s": float(t[k]), "true_N": float(mag[k]),
                                 "estimated_N": float(np.linalg.norm(fe[k])),
                                 "true_window_N": [round(float(v), 4) for v in mag[max(0, k - 30):k + 5:5]],
                                 "estimated_window_N": [round(float(np.linalg.norm(v)), 4) for v in fe[max(0, k - 30):k + 5:5]]}
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
