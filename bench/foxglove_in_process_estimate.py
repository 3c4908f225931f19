"""Estimate (JSON lines) of what hosting the Foxglove bridge inside tsr-sil costs, until the runner has
`--foxglove`: the runner's in-process recorder slot (`--bag`) is given a FoxgloveBridge instead of a BagRecorder
(monkeypatched here only), so the bridge runs on the runner's executor exactly where a recorder would, with a
websockets client subscribed to every channel. Modes, each run in its own process, interleaved:
  no_bag     the default run (EventsExecutor, no recorder)
  recorder   `--bag` (SingleThreadedExecutor + BagRecorder)
  bridge     `--bag` slot holding the bridge (SingleThreadedExecutor + FoxgloveBridge)
  bridge_events  no `--bag`; the bridge is added to the runner's EventsExecutor loop when that is made
             (the executor that flies the default run), as `tsr-sil --foxglove` can host it
Not a bench_*.py: `make bench` does not run it; bench_foxglove.py measures `--foxglove` itself once it exists.

    python bench/foxglove_in_process_estimate.py [REPS [MODE,MODE,...]]
"""
import json
import os
import statistics
import subprocess
import sys
import tempfile
import types
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_DOMAIN_ID", str(55 + os.getpid() % 45))
os.environ.setdefault("ROS_LOG_DIR", os.path.join(tempfile.gettempdir(), "tsr_bench_foxglove_log"))


def one_run(mode, plan, tmp):
    """In this process: one tsr-sil run in `mode`; prints its summary line."""
    from tsr_sil import sil

    argv = ["--deviation", "--json", "--quiet", "--plan", plan]
    client = None
    if mode in ("recorder", "bridge"):
        argv += ["--bag", os.path.join(tmp, f"{mode}.mcap")]
    if mode == "bridge_events":
        import rclpy.experimental
        from bench_foxglove import CountingClient, free_port

        from tsr_msgs_py.foxglove_bridge import start_bridge

        port = free_port()
        make_events_executor = rclpy.experimental.EventsExecutor  # a factory in rclpy 7.1.6, not a class

        def loop_with_bridge(*a, **k):
            executor = make_events_executor(*a, **k)
            executor.add_node(start_bridge(port))  # left to the process end (this run only)
            return executor

        rclpy.experimental.EventsExecutor = loop_with_bridge
        client = CountingClient(port)
        client.start()
    if mode == "bridge":
        from bench_foxglove import CountingClient, free_port

        from tsr_msgs_py import recorder_node
        from tsr_msgs_py.foxglove_bridge import start_bridge

        port = free_port()

        class BridgeInRecorderSlot:
            """What sil.run asks of its recorder, answered by a FoxgloveBridge."""

            def __new__(cls, _name, _path, topics=None):
                bridge = start_bridge(port)
                bridge.writer = types.SimpleNamespace(message_count=0)  # drain() returns at once
                bridge.recorded_topics = list(bridge.topics)
                return bridge

        recorder_node.BagRecorder = BridgeInRecorderSlot
        client = CountingClient(port)
        client.start()
    summary = sil.run(sil.build_parser().parse_args(argv))
    line = {"mode": mode, "real_time_factor": summary["real_time_factor"], "steps": summary["steps"]}
    if client is not None:
        client.finish()
        line["client_received_state"] = client.counts.get("/tsr/state", 0)
    print(json.dumps(line), flush=True)


def main():
    if len(sys.argv) == 5 and sys.argv[1] == "--one":
        one_run(*sys.argv[2:])
        return
    reps = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    tmp = tempfile.mkdtemp(prefix="foxglove_estimate_")
    plan = os.path.join(tmp, "plan.npz")
    subprocess.run([sys.executable, "-m", "tsr_planner.cli", "--out", plan, "--quiet"], check=True,
                   stdout=subprocess.DEVNULL)
    modes = tuple(sys.argv[2].split(",")) if len(sys.argv) > 2 else ("no_bag", "recorder", "bridge", "bridge_events")
    rtf, received = {m: [] for m in modes}, {m: [] for m in modes}
    for _ in range(reps):
        for m in modes:
            out = subprocess.run([sys.executable, __file__, "--one", m, plan, tmp], capture_output=True, text=True,
                                 timeout=900)
            if out.returncode != 0:
                raise RuntimeError(f"{m}: exit {out.returncode}: {out.stderr.strip()[-400:]}")
            line = json.loads(out.stdout.strip().splitlines()[-1])
            rtf[m].append(line["real_time_factor"])
            if "client_received_state" in line:
                received[m].append([line["steps"] + 1, line["client_received_state"]])
    med = {m: statistics.median(v) for m, v in rtf.items()}
    for m in modes:
        print(json.dumps({"bench": "foxglove_in_process_estimate", "mode": m, "runs": reps,
                          "median_real_time_factor": round(med[m], 1), "min_real_time_factor": round(min(rtf[m]), 1),
                          "max_real_time_factor": round(max(rtf[m]), 1),
                          **{f"slowdown_vs_{b}": round(med[b] / med[m], 3) for b in ("no_bag", "recorder") if b in med},
                          **({"state_published_received": received[m]} if received.get(m) else {})}), flush=True)


if __name__ == "__main__":
    main()
