"""`tsr-plan`: solve the chapter's approach OCP offline and print one JSON object.

    tsr-plan --scenario chapter [--model coupled|chapter|rod] [--tf SECONDS | --free-tf] [--out FILE] [--json]
             [--min-tension N]

stdout: one JSON object (status, reason, cost, tf, solve_time_s, iterations, mesh_intervals, error_estimate, model, ...);
        pretty-printed, or on one line with --json.
stderr: one progress line per mesh-refinement iteration.
--out FILE: tsr_msgs_py.views.Trajectory.save (npz: t, x, u, xdot, info_json, start_time) of the trajectory
        resampled from the collocation polynomials every --dt s (plus mesh boundaries), with extra arrays
        node_t, node_x, node_u (collocation nodes), mesh_fractions, mesh_degrees, mesh_boundaries_s and the
        refinement history history_intervals, history_nodes, history_max_error, history_cost.
        Load with Trajectory.load(FILE); numpy.load(FILE) gives the extra arrays.
Exit status: 0 success, 1 planning failure, 2 bad arguments or settings.
"""
from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="tsr-plan", description="Minimum-fuel approach trajectory (LGR collocation, "
                                "IPOPT, hp mesh refinement) for the tethered space robot.")
    p.add_argument("--scenario", default="chapter", choices=["chapter"], help="scenario (section 5.3 of the chapter)")
    p.add_argument("--model", default="coupled", choices=["coupled", "chapter", "rod"], help="model variant")
    tf = p.add_mutually_exclusive_group()
    tf.add_argument("--tf", type=float, metavar="SECONDS", help="fixed final time [s] (default: scenario default)")
    tf.add_argument("--free-tf", action="store_true", help="free final time with a time weight (--time-weight)")
    p.add_argument("--time-weight", type=float, help="free tf: cost per second [N^2]")
    p.add_argument("--deviation", action="store_true", help="start from the chapter's deviated initial state "
                   "(l0 + 0.1 m, theta0 + 5 deg)")
    p.add_argument("--tol", type=float, help="mesh error tolerance (relative)")
    p.add_argument("--reg", type=float, help="deploy-acceleration regularization weight eps")
    p.add_argument("--max-wall-time", type=float, help="wall-time limit [s]")
    p.add_argument("--min-tension", type=float, metavar="N", help="keep the tether taut: tension at C >= N newtons "
                   "at every collocation point (default: no tension constraint)")
    p.add_argument("--out", metavar="FILE", help="write the trajectory (npz, see module doc)")
    p.add_argument("--dt", type=float, default=1.0, help="resampling step of --out [s] (0: collocation nodes)")
    p.add_argument("--json", action="store_true", help="print the JSON object on one line")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    return p


def _progress(entry: dict) -> None:
    print(f"tsr-plan: mesh iteration {entry['iteration']}: {entry['intervals']} intervals, {entry['nodes']} nodes, "
          f"IPOPT {entry['ipopt_status']} in {entry['ipopt_iterations']} it, cost {entry['cost']:.6g}, "
          f"max error {entry['max_error']:.3g}", file=sys.stderr, flush=True)


def _clean(obj):
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.generic):
        return _clean(obj.item())
    return obj


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    from tsr_plant import scenario

    from .ocp import Planner, PlannerConfig, PlannerConfigError, node_tensions

    settings = {"model": args.model}
    if args.deviation:
        settings["x0"] = tuple(scenario.initial_state(deviation=True))
    if args.tf is not None:
        settings["tf_s"] = args.tf
    if args.free_tf:
        settings["free_tf"] = True
    for name, key in (("time_weight", "time_weight"), ("tol", "mesh_tolerance"), ("reg", "deploy_reg_weight"),
                      ("max_wall_time", "max_wall_time_s"), ("min_tension", "min_tether_tension_N")):
        if getattr(args, name) is not None:
            settings[key] = getattr(args, name)
    try:
        cfg = PlannerConfig(**settings)
    except PlannerConfigError as exc:
        print(json.dumps({"status": "failure", "reason": f"bad settings: {exc}", "model": args.model}))
        return 2
    result = Planner(cfg, progress=None if args.quiet else _progress).plan()
    out = result.summary()
    out["scenario"] = args.scenario
    out["free_tf"] = cfg.free_tf
    out["min_tether_tension_N"] = cfg.min_tether_tension_N
    if result.ok:
        u0 = result.dense(1.0).u[:, 0]
        out["deploy_accel_total_variation"] = float(np.sum(np.abs(np.diff(u0))))
        out["tension_min_at_nodes_N"] = float(np.min(node_tensions(result.solution, cfg)))
    if result.ok and args.out:
        traj = result.dense(args.dt) if args.dt > 0 else result.trajectory
        hist = result.mesh_history
        traj.save(args.out, node_t=result.trajectory.t, node_x=result.trajectory.x, node_u=result.trajectory.u,
                  mesh_fractions=np.array(result.mesh.fractions), mesh_degrees=np.array(result.mesh.degrees),
                  mesh_boundaries_s=result.solution.interval_times,
                  history_intervals=np.array([h["intervals"] for h in hist]),
                  history_nodes=np.array([h["nodes"] for h in hist]),
                  history_max_error=np.array([h["max_error"] for h in hist]),
                  history_cost=np.array([h["cost"] for h in hist]))
        out["out"] = args.out
    out["mesh_history"] = [{k: h[k] for k in ("iteration", "intervals", "nodes", "max_error", "cost",
                                             "ipopt_iterations")} for h in result.mesh_history]
    print(json.dumps(_clean(out), separators=(",", ":")) if args.json else json.dumps(_clean(out), indent=2))
    return 0 if result.ok else 1


if __name__ == "__main__":
    sys.exit(main())
