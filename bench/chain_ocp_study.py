"""The chain planning model (tsr_planner.chain_ocp) against the truth plant (docs/chain_ocp.md).

  plan  --beads 1,2,3,4,5 [--intervals 100]          solve per K, save build/chain_plans/K{K}.npz, JSON lines
  open  --beads 1,...    --strings 20,40             fly each plan OPEN LOOP on beads N (no noise, nominal start):
                                                     the plan's world thrust (body axes from the measured attitude),
                                                     the plan's l0''; attitude PD along the plan's last segment
  tables [--out DIR]                                 the markdown tables of docs/chain_ocp.md from DIR's JSON lines
  closed --beads 3 --strings 20,40 [--robot-alone]   the chain plan as the reference of the tether-aware laws with
                                                     the line-force estimator (as approaches.NavigationApproach),
                                                     from the chapter's deviations, typical noise, seed 0, 230 s

PYTHONPATH=src/tsr_plant:src/tsr_planner:src/tsr_controller:src/tsr_msgs_py:src/tsr_sil \
  /work/main/.venv/bin/python bench/chain_ocp_study.py open --beads 1,2,3,4,5 --strings 20,40 --out F.jsonl
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

import numpy as np

from tsr_planner import chain_ocp as co

PLAN_DIR = os.path.join("build", "chain_plans")


def _plan_name(k, intervals, brake=None, ea=None):
    return (f"K{k}_n{intervals}" + (f"_brake{brake:g}" if brake else "") + (f"_ea{ea:g}" if ea else "") + ".npz")


def _plan_cfg(k, intervals, brake=None, ea=None):
    return co.from_scenario(beads=k, intervals=intervals, tension_brake_N=brake, **({"EA_N": ea} if ea else {}))


def load_plan(k: int, intervals: int, brake=None, ea=None) -> dict:
    path = os.path.join(PLAN_DIR, _plan_name(k, intervals, brake, ea))
    if os.path.exists(path):
        z = np.load(path)
        info = json.loads(str(z["info_json"]))
        sol = {n: z[n] for n in ("t", "grid_t", "x", "u", "xdot", "tension")}
        sol.update({n: info[n] for n in ("energy", "cost", "status", "ok", "solve_s", "iterations", "config")})
        return sol
    os.makedirs(PLAN_DIR, exist_ok=True)
    sol = co.plan_from_scenario(_plan_cfg(k, intervals, brake, ea))
    co.save_npz(path, sol)
    return sol


class Playback:
    """Open loop: the plan's F (world) and l0''; only the attitude is closed (PD along the plan's line at C)."""

    def __init__(self, thrust, deploy, direction, t_f, period=0.1, thrust_max=0.2, w=1.0, zeta=0.8):
        from tsr_plant.model import Params
        self.thrust, self.deploy, self.direction = thrust, deploy, direction
        self.t_f, self.period, self.thrust_max, self.w, self.zeta = t_f, period, thrust_max, w, zeta
        self.p = Params()
        self.saturated = 0

    def _phi(self, t):
        b = self.direction(min(t, self.t_f))
        return math.atan2(-b[1], b[0])

    def command(self, t_ns, inp):
        from tsr_controller.approach import laws
        t = t_ns * 1e-9
        tm = t + 0.5 * self.period
        if t >= self.t_f:
            f, l0dd = np.zeros(2), 0.0
        else:
            f, l0dd = self.thrust(tm), self.deploy(tm)
        fbx, fbz = laws.body_from_world(f, inp.phi)
        fbx, fbz, sat = laws.saturate_direction(fbx, fbz, self.thrust_max)
        self.saturated += sat
        phi_ref = self._phi(t)
        phi_dot_ref = laws.wrap_near(self._phi(t + 0.5) - phi_ref, 0.0) / 0.5
        f_m = laws.attitude_thrust(inp, phi_ref, phi_dot_ref, self.p.I_B, self.p.d_M, self.w, self.zeta)
        return np.array([l0dd, fbx, fbz, min(max(f_m, -self.thrust_max), self.thrust_max)])


def chain_playback(sol):
    plan = co.ChainPlan(sol)
    return Playback(lambda t: plan.control(t)[:2], lambda t: float(plan.control(t)[2]), plan.line_direction_C,
                    plan.t_f), (lambda t: plan.point_C(t)[0]), plan


def robot_alone_playback(t_f):
    """The shipped tether-aware guidance (robot alone, tension a control) flown the same way: its thrust and its
    range acceleration as l0''; attitude along its planned line force."""
    from tsr_controller.approach import controller as ctl
    from tsr_controller.approach.guidance import TetherAwareReference
    from tsr_controller.approach.inputs import cartesian_from_polar
    from tsr_plant import scenario
    cfg = ctl.default_config("tether-aware", t_f)
    r0, v0 = cartesian_from_polar(scenario.initial_state(deviation=False))
    c0 = time.process_time()
    ref = TetherAwareReference(cfg, r0, v0, scenario.CAPTURE_POINT_XZ_M)
    cpu = time.process_time() - c0
    pb = Playback(lambda t: ref.at(t).thrust_ff, lambda t: ref.at(t).l0_ddot,
                  lambda t: -ref.at(t).line_force / np.linalg.norm(ref.at(t).line_force), t_f)
    return pb, (lambda t: ref.at(t).r), ref, cpu


def fly_open(controller, c_plan, n_beads, t_f):
    from tsr_controller.approach import harness
    spec = harness.FlightSpec(approach="tether-aware", t_f=t_f, n_beads=n_beads, deviation=False, noise=False)
    out = harness.fly(spec, controller=controller, record=True)
    s = out.pop("series")
    dev = {}
    for tq in (30, 60, 100, 150, 200, t_f):
        i = int(np.argmin(np.abs(s[:, 0] - tq)))
        dev[f"dev_{int(tq)}s_m"] = float(np.hypot(*(s[i, 1:3] - c_plan(s[i, 0]))))
    k_f = s[:, 0] <= t_f + 1e-9
    devs = np.array([np.hypot(*(r[1:3] - c_plan(r[0]))) for r in s[k_f]])
    cap = np.array([1000.0, -1000.0])
    i_f = int(np.argmin(np.abs(s[:, 0] - t_f)))
    return {"n_beads": n_beads, "status": out["status"], "dev_max_m": float(devs.max()), **dev,
            "err_capture_tf_m": float(np.hypot(*(s[i_f, 1:3] - cap))),
            "peak_tension_C_N": out.get("peak_tension_C_N"), "peak_tension_P_N": out.get("peak_tension_P_N"),
            "fuel_tf_Ns": out["fuel_tf_Ns"], "thrust_sat_percent": out["translation_saturated_percent"],
            "max_bow_m": out["max_bow_m"], "slack_percent": out["slack_percent"],
            "series_t": s[k_f, 0][::50].tolist(), "series_dev_m": devs[::50].tolist()}


class ChainReference:
    """The chain plan as the tether-aware laws' reference (laws.Reference at any t; capture hold after t_f as
    guidance.TetherAwareReference): C's planned path, the plan's thrust as feed-forward, the planned line force
    at C (last segment's tension along it), the reel set-point the planned reel-segment tension, l0'' the plan's."""

    def __init__(self, sol, m_B, omega, floor_N):
        self.plan = co.ChainPlan(sol)
        self.t_f, self.m, self.w, self.floor = self.plan.t_f, m_B, omega, floor_N
        self.r_f = self.plan.point_C(self.t_f)[0]

    def at(self, t):
        from tsr_controller.approach import laws
        from tsr_controller.approach.cw import cw_drift
        if t >= self.t_f:
            r, v = self.r_f.copy(), np.zeros(2)
            line = -self.floor * r / np.linalg.norm(r)
            return laws.Reference(r, v, self.m * (-cw_drift(r, v, self.w)) - line, line, self.floor, 0.0)
        t = max(t, 0.0)
        r, v = self.plan.point_C(t)
        u, tens = self.plan.control(t), self.plan.tension(t)
        line = -max(float(tens[-1]), 0.0) * self.plan.line_direction_C(t)
        return laws.Reference(r, v, u[:2].copy(), line, max(float(tens[0]), self.floor), float(u[2]))


def register_chain_approach(k: int, intervals: int, brake=None) -> str:
    """Register 'tether-aware-chain-K{k}' in tsr_sil.approaches: the tether-aware laws and estimator with the
    chain plan as reference (as approaches.NavigationApproach with the estimator)."""
    from tsr_sil import approaches
    name = f"tether-aware-chain-K{k}" + (f"-brake{brake:g}" if brake else "")

    class ChainNavigationApproach(approaches.NavigationApproach):
        def __init__(self, spec, trajectory, **_kw):
            from tsr_controller.approach import controller as ctl
            from tsr_controller.approach.estimated import EstimatedApproach
            cfg = approaches._approach_config(spec, "tether-aware")
            sol = load_plan(k, intervals, brake)
            ref = ChainReference(sol, cfg.params.m_B, cfg.params.omega, cfg.tension_ref_N)
            self.approach = ctl.ApproachController(cfg, ref)
            self.estimated = EstimatedApproach(self.approach)
            self.needs_load_cell = False
            self.trajectory = None
            self.x_ref = None

    def factory(spec, trajectory, **kw):
        return ChainNavigationApproach(spec, trajectory, **kw)
    factory.uses_plan = False
    approaches.register(name, factory)
    return name


def _rows(path):
    return [json.loads(line) for line in open(path)] if os.path.exists(path) else []


def tables(results_dir: str) -> str:
    """The markdown tables of docs/chain_ocp.md from the JSON lines in results_dir (plan rows without EA_N were
    solved before the summary carried it, with the default 200 N)."""
    f = lambda v, d=2: "–" if v is None else (f"{v:.{d}f}" if isinstance(v, float) else str(v))  # noqa: E731
    out = ["| K | ceiling | EA [N] | status | energy ∫\|F\|²/2 [N² s] | thrust impulse [N s] | planned T max [N] | l₀(t_f) [m] "
           "| CPU [s] | iterations | re-int. C at t_f [m] | re-int. T min [N] |", "|" + "---|" * 12]
    for name in ("plans.jsonl", "plans_brake.jsonl", "plans_ea.jsonl"):
        for r in _rows(os.path.join(results_dir, name)):
            out.append(f"| {r['beads']} | {f(r.get('tension_brake_N'))} | {f(float(r.get('EA_N', 200.0)), 0)} | {r['status']} | {f(r['energy_N2s'], 3)} | "
                       f"{f(r['thrust_impulse_Ns'], 1)} | {f(r['tension_max_N'])} | {f(r['l0_final_m'], 0)} | "
                       f"{f(r['solve_time_s'], 1)} | {r['iterations']} | {f(r['reintegrated_C_end_m'])} | "
                       f"{f(r['reintegrated_tension_min_N'], 3)} |")
    out += ["", "| plan | truth N | dev 30 s | 60 s | 100 s | 150 s | 200 s | t_f [m] | max dev [m] | peak T_C / T_P [N] "
            "| slack periods | max bow [m] | fuel to t_f [N s] | plan CPU [s] |", "|" + "---|" * 14]
    for name in ("open_loop.jsonl", "open_loop_n10.jsonl"):
        for r in _rows(os.path.join(results_dir, name)):
            out.append(f"| {r['plan']} | {r['n_beads']} | " + " | ".join(f(r[f'dev_{t}s_m'], 1) for t in
                       (30, 60, 100, 150, 200, 230)) + f" | {f(r['dev_max_m'], 1)} | {f(r['peak_tension_C_N'], 1)} / "
                       f"{f(r['peak_tension_P_N'], 1)} | {f(r['slack_percent'], 0)} % | {f(r['max_bow_m'], 0)} | "
                       f"{f(r['fuel_tf_Ns'], 1)} | {f(r['plan_cpu_s'], 1)} |")
    out += ["", "| reference | truth N | status | captured | err t_f [m] | err t_f+20 [m] | fuel to t_f [N s] "
            "| peak T_C / T_P [N] | slack periods | max bow [m] |", "|" + "---|" * 10]
    for name in ("closed_loop.jsonl", "closed_loop_brake.jsonl"):
        for r in _rows(os.path.join(results_dir, name)):
            out.append(f"| {r['approach']} | {r['beads']} | {r['status']} | {'**yes**' if r['captured'] else 'no'} | "
                       f"{f(r['error_tf_m'], 3)} | {f(r['error_end_m'], 3)} | {f(r['fuel_to_tf_Ns'], 1)} | "
                       f"{f(r['peak_T_C_N'], 2)} / {f(r['peak_T_P_N'], 2)} | {f(r['slack_percent'], 0)} % | "
                       f"{f(r['max_bow_m'], 0)} |")
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("what", choices=["plan", "open", "closed", "tables"])
    ap.add_argument("--beads", default="1,2,3,4,5")
    ap.add_argument("--strings", default="20,40")
    ap.add_argument("--intervals", type=int, default=100)
    ap.add_argument("--robot-alone", action="store_true", help="open/closed: also the shipped robot-alone plan")
    ap.add_argument("--brake", type=float, help="plan with the robot-alone guidance's tension ceiling "
                    "(ChainConfig.tension_brake_N, e.g. 0.3)")
    ap.add_argument("--ea", type=float, help="planning EA [N] (default: ChainConfig's 200 N)")
    ap.add_argument("--out")
    a = ap.parse_args(argv)
    ks = [int(k) for k in a.beads.split(",") if k]
    ns = [int(n) for n in a.strings.split(",") if n]
    if a.what == "tables":
        print(tables(a.out or os.path.join("docs", "chain_ocp_results")))
        return
    out = open(a.out, "a") if a.out else sys.stdout

    def emit(row):
        out.write(json.dumps(row) + "\n")
        out.flush()

    if a.what == "plan":
        for k in ks:
            sol = co.plan_from_scenario(_plan_cfg(k, a.intervals, a.brake, a.ea))
            os.makedirs(PLAN_DIR, exist_ok=True)
            co.save_npz(os.path.join(PLAN_DIR, _plan_name(k, a.intervals, a.brake, a.ea)), sol)
            r = co.reintegrate(sol)
            o = 4 * k
            row = co.summary(sol)
            row["reintegrated_C_end_m"] = float(np.hypot(*(r["x"][o:o + 2, -1] - sol["x"][o:o + 2, -1])))
            row["reintegrated_tension_min_N"] = float(r["tension"][:, 1:].min())
            emit(row)
    elif a.what == "open":
        if a.robot_alone:
            pb0, c0, _, cpu = robot_alone_playback(230.0)
            for n in ns:
                pb0.saturated = 0
                emit({"plan": "robot-alone (guidance.py)", "plan_cpu_s": cpu, **fly_open(pb0, c0, n, 230.0)})
        for k in ks:
            sol = load_plan(k, a.intervals, a.brake, a.ea)
            for n in ns:
                pb, c_plan, plan = chain_playback(sol)
                emit({"plan": f"chain K={k}" + (f", brake {a.brake:g} N" if a.brake else "")
                      + (f", EA {a.ea:g} N" if a.ea else ""), "beads_plan": k, "plan_cpu_s": sol["solve_s"],
                      "plan_iterations": sol["iterations"], **fly_open(pb, c_plan, n, plan.t_f)})
    elif a.what == "closed":
        sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
        from approach_loop_study import row, spec_of
        names = ["tether-aware"] if a.robot_alone else []
        names += [register_chain_approach(k, a.intervals, a.brake) for k in ks]
        for n in ns:
            for name in names:
                emit(row(spec_of(name, n, 230.0, 0, True)))
    if out is not sys.stdout:
        out.close()


if __name__ == "__main__":
    main()
