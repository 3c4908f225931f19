"""Closed-loop SIL benchmark (JSON lines): real-time factor and steps/s, in-process and --processes,
with and without recording. Median, min and max of 3 runs (the machine is shared: compare ratios)."""
import json
import os
import statistics
import subprocess
import sys
import tempfile

from tsr_sil import sil

TARGETS = {False: 200.0, True: 100.0}  # issue: >= 200x in-process, >= 100x with --processes (10 Hz)


def main():
    os.environ.setdefault("ROS_DOMAIN_ID", str(55 + os.getpid() % 45))
    plan = os.path.join(tempfile.mkdtemp(prefix="bench_sil_"), "plan.npz")
    # plan once, then fly the saved plan: the loop's speed, not the planner's
    subprocess.run([sys.executable, "-m", "tsr_planner.cli", "--out", plan, "--quiet"], check=True,
                   stdout=subprocess.DEVNULL)
    for processes, bag in ((False, False), (True, False), (False, True)):
        rtf, sps = [], []
        for i in range(3):
            argv = ["--deviation", "--json", "--quiet", "--plan", plan]
            if processes:
                argv.append("--processes")
            if bag:
                argv += ["--bag", os.path.join(os.path.dirname(plan), f"run{i}.mcap")]
            s = sil.run(sil.build_parser().parse_args(argv))
            rtf.append(s["real_time_factor"])
            sps.append(s["steps_per_s"])
        print(json.dumps({"bench": "sil_closed_loop", "processes": processes, "bag": bag, "rate_hz": 10.0,
                          "median_real_time_factor": round(statistics.median(rtf), 1),
                          "min_real_time_factor": round(min(rtf), 1), "max_real_time_factor": round(max(rtf), 1),
                          "median_steps_per_s": round(statistics.median(sps), 1),
                          "target_real_time_factor": TARGETS[processes],
                          "final_error_C_m": round(s["final_error_C_m"], 6)}), flush=True)


if __name__ == "__main__":
    main()
