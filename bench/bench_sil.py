"""Closed-loop SIL benchmark (JSON lines): real-time factor and steps/s, in-process and --processes,
with and without recording. Median, min and max of 3 runs (the machine is shared: compare ratios).
Then where the time goes: CPU milliseconds per lockstep step of the runner, the plant and the controller
process over the flight (sil_cpu_per_step): on a loaded machine the CPU per step, not the wall time, is what
the code costs; its inverse bounds the real-time factor (0.1 s / CPU per step on the critical path)."""
import json
import os
import statistics
import subprocess
import sys
import tempfile

from tsr_sil import sil

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # never multicast on the machine's network

TARGETS = {False: 200.0, True: 100.0}  # issue: >= 200x in-process, >= 100x with --processes (10 Hz)


def _cpu_s(pid: int):
    """utime + stime of a process [s], or None once it is gone."""
    try:
        fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _node_children(pid: int) -> dict:
    out = {}
    for child in subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout.split():
        try:
            cmd = open(f"/proc/{child}/cmdline").read()
        except OSError:
            continue
        for name in ("plant_node", "controller_node", "planner_node"):
            if name in cmd:
                out[name] = int(child)
    return out


def cpu_per_step(plan: str, processes: bool) -> dict:
    """Where the time goes: CPU time per lockstep step of each process (runner, and plant / controller with
    --processes) over the flight only (sampled every 0.1 s from /proc, from 'closed loop to t_f' to the end)."""
    import threading
    import time

    argv = [os.path.join(os.path.dirname(sys.executable), "tsr-sil"), "--plan", plan, "--deviation", "--json"]
    proc = subprocess.Popen(argv + (["--processes"] if processes else []), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    last: dict = {}

    def sample():
        while proc.poll() is None:
            for name, pid in {"runner": proc.pid, **_node_children(proc.pid)}.items():
                c = _cpu_s(pid)
                if c is not None:
                    last[name] = c
            time.sleep(0.1)

    threading.Thread(target=sample, daemon=True).start()
    start: dict = {}
    for line in proc.stderr:
        if "closed loop to t_f" in line:
            time.sleep(0.15)  # one sample after the flight started
            start = dict(last)
            break
    out, _ = proc.communicate()
    s = json.loads(out)
    return {k: 1e3 * (v - start.get(k, 0.0)) / s["steps"] for k, v in last.items()}, s["real_time_factor"]


def cpu_breakdown(plan: str) -> None:
    for processes in (False, True):
        runs = [cpu_per_step(plan, processes) for _ in range(3)]
        names = sorted({k for r, _ in runs for k in r})
        print(json.dumps({"bench": "sil_cpu_per_step", "processes": processes, "runs": 3,
                          "median_cpu_ms_per_step": {k: round(statistics.median(r.get(k, 0.0) for r, _ in runs), 3)
                                                     for k in names},
                          "max_cpu_ms_per_step": {k: round(max(r.get(k, 0.0) for r, _ in runs), 3) for k in names},
                          "real_time_factors": [round(f, 1) for _, f in runs]}), flush=True)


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
    cpu_breakdown(plan)


if __name__ == "__main__":
    main()
