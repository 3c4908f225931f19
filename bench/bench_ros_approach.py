"""Real-time factor of an own-guidance approach: the core loop vs the ROS graph in-process vs --processes.

  python bench/bench_ros_approach.py [--rounds 2] [--beads 20] [extra tsr-sil args]

Each round runs the three, interleaved (the machine is shared: compare the ratios within one round), each
a fresh `tsr-sil` process (`tsr-sil --core` does not exist: the core loop runs through `tsr_sil.fly` in a fresh
python). RTF = simulated seconds / the summary's wall_s (the flight only: not the start-up, not the guidance
plan, which the controller makes before the first state). Prints one JSON line per run and the ratios.
ROS_DOMAIN_ID: the caller's."""
import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # never multicast on the machine's network

BIN = Path(sys.executable).parent


def run(kind: str, argv: list[str]) -> dict:
    if kind == "core":
        # the core loop builds the controller (plans the guidance) inside fly: built before, handed in, so that
        # its wall_s is the flight only, as the ROS runs' (their controller node plans before the first state)
        code = ("import json,sys,time; from tsr_sil import sil, core_run, approaches; "
                "from tsr_sil.sil_args import validate; "
                "spec,_ = validate(sil.build_parser().parse_args(sys.argv[1:])); "
                "w=time.perf_counter(); ctrl=approaches.make(spec.loop_config(), None); g=time.perf_counter()-w; "
                "approaches.make=lambda *a, **k: ctrl; "
                "s = core_run.fly(spec); out={k: s[k] for k in ('wall_s', 'real_time_factor', 'final_error_C_m', "
                "'steps', 'sim_time_s')}; out['guidance_wall_s']=g; print(json.dumps(out))")
        cmd = [sys.executable, "-c", code, *argv]
    else:
        cmd = [str(BIN / "tsr-sil"), *argv, "--json", "--quiet", *(["--processes"] if kind == "processes" else [])]
    w0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=3600, env=dict(os.environ))
    total = time.perf_counter() - w0
    if r.returncode not in (0, 3):
        raise SystemExit(f"{kind}: exit {r.returncode}: {r.stderr[-1500:]}")
    s = json.loads(r.stdout.strip().splitlines()[-1])
    return {"kind": kind, "rtf": round(s["real_time_factor"], 2), "wall_s": round(s["wall_s"], 2),
            "guidance_wall_s": round(s.get("guidance_wall_s", 0.0), 2), "process_wall_s": round(total, 2),
            "final_error_C_m": s["final_error_C_m"], "steps": s["steps"]}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("--beads", type=int, default=20)
    args, extra = p.parse_known_args()
    argv = ["--approach", "tether-aware", "--plant-model", "beads", "--beads", str(args.beads), "--deviation", *extra]
    rows = []
    for i in range(args.rounds):
        for kind in ("core", "in-process", "processes"):
            row = {"round": i, **run(kind, argv)}
            rows.append(row)
            print(json.dumps(row), flush=True)
    for i in range(args.rounds):
        r = {row["kind"]: row for row in rows if row["round"] == i}
        same = len({row["final_error_C_m"] for row in r.values()}) == 1
        print(json.dumps({"round": i, "in_process_over_core": round(r["in-process"]["rtf"] / r["core"]["rtf"], 3),
                          "processes_over_core": round(r["processes"]["rtf"] / r["core"]["rtf"], 3),
                          "same_final_error_C": same}))


if __name__ == "__main__":
    main()
