"""Results of docs/replanning.md: PD-only vs receding-horizon replanning every 10 s / 30 s on the chapter scenario
from the chapter's deviations, nominal and under plant mismatch; a JSON line per run and the figure.

  .venv/bin/python bench/replanning_results.py --out build/replanning   # ~10 min on 2 shared cores
Each run is `tsr-sil --deviation --json` in its own process (a fresh planner: no caches from other runs).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # never multicast on the machine's network

CASES = {
    "nominal": [],
    "mu+20%": ["--plant-param", "mu=0.0054"],
    "mu+20%, m_B+20%": ["--plant-param", "mu=0.0054", "--plant-param", "m_B=2.4"],
}
MODES = {"PD only": [], "replan 10 s": ["--replan-period", "10"], "replan 30 s": ["--replan-period", "30"],
         "replan 10 s, L = 1 s": ["--replan-period", "10", "--replan-latency", "1"]}


def run_one(extra, bag: Path | None):
    argv = [str(Path(sys.prefix) / "bin" / "tsr-sil"), "--deviation", "--json", "--quiet", "--rate", "10", *extra]
    if bag is not None:
        argv += ["--bag", str(bag), "--bag-topics", "/tsr/state", "/tsr/plant/applied_command", "/tsr/trajectory"]
    out = subprocess.run(argv, capture_output=True, text=True, env=dict(os.environ), timeout=1800)
    lines = out.stdout.strip().splitlines()
    if not lines:
        return {"status": "failure", "reason": f"exit {out.returncode}: {out.stderr.strip()[-400:]}"}
    return json.loads(lines[-1])


def row(case, mode, s):
    r = s.get("replanning", {})
    st = r.get("replan_solve_time_s", {})
    return {"case": case, "mode": mode, "status": s.get("status"), "reason": s.get("reason"), "final_error_C_m": s.get("final_error_C_m"),
            "fuel_Ns": s["fuel"]["total"] if "fuel" in s else None, "J": s["fuel"]["J"] if "fuel" in s else None,
            "slack_percent": s.get("slack_percent"),
            "saturation_percent": s.get("saturation_percent"), "max_error_theta": s.get("max_error_theta"),
            "replan_count": r.get("replan_count"), "replan_failures": r.get("replan_failures"),
            "late_replans": r.get("late_replans"), "solve_max_s": st.get("max"), "solve_p95_s": st.get("p95"),
            "steps_per_s": s.get("steps_per_s"), "steps_per_s_excluding_waits": r.get("steps_per_s_excluding_waits"),
            "wall_s": s.get("wall_s"), "max_deviation_from_plan": r.get("max_deviation_from_plan"),
            "failure_reasons": r.get("failure_reasons"), "deferred_wall_s": r.get("deferred_wall_s"),
            "stopped_at_s": r.get("stopped_at_s"), "lockstep_timeouts": s.get("lockstep_timeouts")}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("build/replanning"))
    p.add_argument("--cases", nargs="+", default=list(CASES))
    p.add_argument("--modes", nargs="+", default=list(MODES))
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    done = set()
    if (args.out / "results.jsonl").exists():  # resume: keep the successful runs
        for line in (args.out / "results.jsonl").read_text().splitlines():
            r = json.loads(line)
            if r.get("status") == "success":
                done.add((r["case"], r["mode"]))
    with open(args.out / "results.jsonl", "a") as fh:
        for case in args.cases:
            for mode in args.modes:
                if (case, mode) in done:
                    continue
                bag = args.out / f"{case}_{mode}.mcap".replace(" ", "_").replace(",", "").replace("%", "pct")
                s = run_one(CASES[case] + MODES[mode], bag)
                r = row(case, mode, s)
                r["bag"] = str(bag)
                print(json.dumps(r), flush=True)
                fh.write(json.dumps(r) + "\n")
                fh.flush()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
