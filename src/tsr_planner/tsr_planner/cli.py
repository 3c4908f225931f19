"""`tsr-plan`: solve the chapter's approach OCP offline and print one JSON object.

    tsr-plan --scenario chapter [--model coupled|chapter|rod] [--tf SECONDS | --free-tf] [--out FILE] [--json]
             [--min-tension N] [--cost energy|fuel] [--reference-settings]
    tsr-plan --model chain [--chain-beads K] [--chain-ea N] [--chain-intervals N] [--tf S] [--min-tension N]
             [--deviation] [--out FILE.npz]      (the lumped-mass chain OCP, chain_ocp.py, docs/chain_ocp.md;
             --out: chain_ocp.save_npz arrays; energy cost, fixed t_f)

stdout: one JSON object (status, reason, cost, tf, solve_time_s, iterations, mesh_intervals, error_estimate, model, ...);
        pretty-printed, or on one line with --json.
stderr: one progress line per mesh-refinement iteration.
--out FILE: tsr_msgs_py.views.Trajectory.save (npz: t, x, u, xdot, info_json, start_time) of the trajectory
        resampled from the collocation polynomials every --dt s (plus mesh boundaries), with extra arrays
        node_t, node_x, node_u (collocation nodes), mesh_fractions, mesh_degrees, mesh_boundaries_s and the
        refinement history history_intervals, history_nodes, history_max_error, history_cost.
        Load with Trajectory.load(FILE); numpy.load(FILE) gives the extra arrays.
Exit status: 0 success, 1 planning failure, 2 bad arguments or settings: then one line on stderr naming the bad
input ("tsr-plan: error: ..."), nothing on stdout, and nothing is solved (every argument, the settings and the --out
location are checked first).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys

import numpy as np


# accepted ranges of the numeric options (the planner node's parameter ranges), closed intervals
RANGES = {"tf": (1.0, 5000.0, "s"), "time_weight": (0.0, 100.0, "N^2"), "tol": (1e-9, 0.1, ""),
          "reg": (0.0, 100.0, "N^2 s^4/m^2"), "max_wall_time": (0.05, 600.0, "s"), "min_tension": (0.0, 10.0, "N"),
          "dt": (0.0, 60.0, "s")}


class UsageError(Exception):
    """A bad command-line input; the message names it."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, no usage block
        raise UsageError(message)


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="tsr-plan", description="Minimum-fuel approach trajectory (LGR collocation, "
                "IPOPT, hp mesh refinement) for the tethered space robot.")
    p.add_argument("--scenario", default="chapter", choices=["chapter"], help="scenario (section 5.3 of the chapter)")
    p.add_argument("--model", default="coupled", choices=["coupled", "chapter", "rod", "chain"],
                   help="model variant; chain: robot + a K-bead lumped-mass string (chain_ocp.py)")
    p.add_argument("--chain-beads", type=int, metavar="K", help="--model chain: beads K in [1, 10] (default 3)")
    p.add_argument("--chain-ea", type=float, metavar="N", help="--model chain: planning EA [N] (default 200)")
    p.add_argument("--chain-intervals", type=int, metavar="N", help="--model chain: collocation intervals "
                   "(default 100)")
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
    p.add_argument("--cost", default="energy", choices=["energy", "fuel"], help="energy: the chapter's "
                   "int 1/2 (F_Bx^2 + F_Bz^2 + F_M^2) dt; fuel: int (|F_Bx| + |F_Bz| + |F_M|) dt (propellant)")
    p.add_argument("--transcription", default="lgr", choices=["lgr", "zoh"], help="lgr: LGR collocation with hp "
                   "refinement (default) | zoh: controls held over each 0.1 s control period (docs/planner.md)")
    p.add_argument("--reference-settings", action="store_true", help="the planner's behaviour before the speed "
                   "options (every refinement step solved, no mesh reuse): for comparisons")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="physical parameter the planner believes (repeatable): m_B, I_B, mu, d, d_M, orbit_altitude_m")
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
    """Strict JSON: non-finite floats as null (tsr_msgs_py.metrics, shared with tsr-sil and tsr-report)."""
    from tsr_msgs_py.metrics import json_safe
    return json_safe(obj)


def _check_numbers(args) -> None:
    for name, (lo, hi, unit) in RANGES.items():
        value = getattr(args, name)
        if value is None:
            continue
        flag = "--" + name.replace("_", "-")
        if not math.isfinite(value):
            raise UsageError(f"{flag}={value}: must be a finite number")
        if not lo <= value <= hi:
            raise UsageError(f"{flag}={value:g}: must be in [{lo:g}, {hi:g}]" + (f" {unit}" if unit else ""))


def _check_out(path: str) -> None:
    """--out must name a file that can be created (or overwritten) now, before the solve."""
    if os.path.isdir(path):
        raise UsageError(f"--out {path}: is a directory")
    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent):
        raise UsageError(f"--out {path}: directory {parent} does not exist")
    existed = os.path.exists(path)
    try:
        with open(path, "ab"):
            pass
    except OSError as exc:
        raise UsageError(f"--out {path}: cannot write there ({exc.strerror or exc})") from None
    if not existed:
        os.remove(path)


def _physical(items: list[str]):
    """model.Params from --param NAME=VALUE items (tsr_plant.physical_params: the nodes' table)."""
    from tsr_plant.model import ModelError
    from tsr_plant.physical_params import PHYSICAL_PARAMS, model_params

    specs = {spec.name: spec for spec in PHYSICAL_PARAMS}
    values = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or name not in specs:
            raise UsageError(f"--param {item!r}: expected NAME=VALUE with NAME one of {', '.join(specs)}")
        try:
            value = float(text)
        except ValueError:
            raise UsageError(f"--param {item!r}: {text!r} is not a number") from None
        lo, hi = specs[name].range
        if not (math.isfinite(value) and lo <= value <= hi):
            raise UsageError(f"--param {name}={text}: must be in [{lo:g}, {hi:g}]")
        values[name] = value
    try:
        return model_params(values)
    except ModelError as exc:
        raise UsageError(f"--param: {exc}") from None


def _settings(args, scenario) -> dict:
    settings = {"model": args.model, "cost": args.cost, "params": args.physical, "transcription": args.transcription}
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
    return settings


def _fail(message: str) -> int:
    print(f"tsr-plan: error: {' '.join(str(message).split())}", file=sys.stderr, flush=True)
    return 2


def main(argv=None) -> int:
    try:
        args = _parser().parse_args(argv)
        _check_numbers(args)
        args.physical = _physical(args.param)
        if args.out:
            _check_out(args.out)
    except UsageError as exc:
        return _fail(exc)
    if args.model == "chain":
        return _main_chain(args)
    for flag in ("chain_beads", "chain_ea", "chain_intervals"):
        if getattr(args, flag) is not None:
            return _fail(f"--{flag.replace('_', '-')} needs --model chain")
    from tsr_plant import scenario

    from .ocp import Planner, PlannerConfig, PlannerConfigError, node_tensions

    try:
        settings = _settings(args, scenario)
        cfg = PlannerConfig.reference(**settings) if args.reference_settings else PlannerConfig(**settings)
    except PlannerConfigError as exc:
        return _fail(f"bad settings: {exc}")
    result = Planner(cfg, progress=None if args.quiet else _progress).plan()
    out = result.summary()
    out["scenario"] = args.scenario
    out["free_tf"] = cfg.free_tf
    out["min_tether_tension_N"] = cfg.min_tether_tension_N
    out["cost_kind"] = cfg.cost
    if result.ok:
        u0 = result.dense(1.0).u[:, 0]
        out["deploy_accel_total_variation"] = float(np.sum(np.abs(np.diff(u0))))
        out["tension_min_at_nodes_N"] = float(np.min(node_tensions(result.solution, cfg)))
    if result.ok and args.out:
        traj = result.dense(args.dt) if args.dt > 0 else result.trajectory
        hist = result.mesh_history
        mesh = {} if result.mesh is None else {  # (zoh: no mesh; the periods are in node_t)
            "mesh_fractions": np.array(result.mesh.fractions), "mesh_degrees": np.array(result.mesh.degrees),
            "mesh_boundaries_s": result.solution.interval_times}
        traj.save(args.out, node_t=result.trajectory.t, node_x=result.trajectory.x, node_u=result.trajectory.u, **mesh,
                  history_intervals=np.array([h["intervals"] for h in hist]),
                  history_nodes=np.array([h["nodes"] for h in hist]),
                  history_max_error=np.array([h["max_error"] for h in hist]),
                  history_cost=np.array([h["cost"] for h in hist]))
        out["out"] = args.out
    out["mesh_history"] = [{k: h[k] for k in ("iteration", "intervals", "nodes", "max_error", "cost",
                                             "ipopt_iterations")} for h in result.mesh_history]
    print(json.dumps(_clean(out), separators=(",", ":")) if args.json else json.dumps(_clean(out), indent=2))
    return 0 if result.ok else 1


def _main_chain(args) -> int:
    """--model chain: the lumped-mass chain OCP (chain_ocp.py). Options of the chapter planner that do not
    apply are refused (exit 2) before anything is solved."""
    for flag, bad in (("--free-tf", args.free_tf), ("--time-weight", args.time_weight is not None),
                      ("--cost fuel", args.cost != "energy"), ("--transcription zoh", args.transcription != "lgr"),
                      ("--tol", args.tol is not None), ("--reg", args.reg is not None),
                      ("--reference-settings", args.reference_settings)):
        if bad:
            return _fail(f"{flag} is not supported with --model chain")
    from . import chain_ocp
    changes = {"beads": 3 if args.chain_beads is None else args.chain_beads}
    if args.tf is not None:
        changes["t_f"] = args.tf
    if args.chain_ea is not None:
        changes["EA_N"] = args.chain_ea
    if args.chain_intervals is not None:
        changes["intervals"] = args.chain_intervals
    if args.min_tension is not None:
        changes["tension_floor_N"] = args.min_tension
    p = args.physical
    changes.update(m_B=p.m_B, mu=p.mu, omega=p.omega)
    try:
        cfg = chain_ocp.from_scenario(**changes)
    except chain_ocp.ChainOCPError as exc:
        return _fail(f"bad settings: {exc}")
    sol = chain_ocp.plan_from_scenario(cfg, deviation=args.deviation)
    out = chain_ocp.summary(sol)
    out["scenario"] = args.scenario
    if sol["ok"] and args.out:
        chain_ocp.save_npz(args.out, sol)
        out["out"] = args.out
    print(json.dumps(_clean(out), separators=(",", ":")) if args.json else json.dumps(_clean(out), indent=2))
    return 0 if sol["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
