"""Campaign benchmarks (JSON lines): the core loop per period and per run, its breakdown, and campaigns on the
embedded Dask cluster with 1 and 2 workers (speed-up). `--full` adds the 1000-run shipped campaign.

The machine may be shared: every line carries the 1-minute load average at its start; times are medians
with min and max over repeats.
"""
import argparse
import json
import os
import shutil
import statistics
import sys
import tempfile
import time
import timeit
from pathlib import Path


def load():
    return round(os.getloadavg()[0], 2)


def emit(**kw):
    print(json.dumps(kw), flush=True)


def spread(values, scale=1.0, nd=1):
    return {"median": round(statistics.median(values) * scale, nd), "min": round(min(values) * scale, nd),
            "max": round(max(values) * scale, nd), "n": len(values)}


def bench_core_loop(repeats: int):
    from tsr_sil import campaign, core_loop, sil

    args = sil.build_parser().parse_args(["--deviation", "--json"])
    cfg, spec = core_loop.config_from_sil_args(args)
    traj = core_loop.plan(spec)
    la = load()
    walls, cpus = [], []
    for _ in range(repeats):
        res = core_loop.fly(cfg, traj, record_y=False)
        walls.append(res.wall_s)
        cpus.append(res.cpu_s)
    periods = res.applied.shape[0]
    emit(bench="core_loop_nominal", plant="coupled", rate_hz=10.0, periods=periods, load_avg_1min=la,
         us_per_period=spread([w / periods for w in walls], 1e6), runs_per_s=spread([1 / w for w in walls], 1, 2),
         cpu_us_per_period=spread([c / periods for c in cpus], 1e6), cpu_runs_per_s=spread([1 / c for c in cpus], 1, 2),
         target_us_per_period=100.0, target_runs_per_s=10.0)

    shipped = Path(sys.prefix) / "share" / "tsr_sil" / "config" / "chapter_dispersions.yaml"
    c = campaign.load_campaign(shipped)
    payload = c.to_payload()
    la = load()
    runs = [campaign.run_one(payload, i, traj) for i in range(repeats)]
    walls, cpus = [r["wall_s"] for r in runs], [r["cpu_s"] for r in runs]
    emit(bench="core_loop_dispersed_run", campaign=c.name, periods=periods, load_avg_1min=la,
         wall_ms_per_run=spread(walls, 1e3), runs_per_s=spread([1 / w for w in walls], 1, 2),
         cpu_ms_per_run=spread(cpus, 1e3), cpu_runs_per_s=spread([1 / w for w in cpus], 1, 2),
         note="run_one: sampling, build, fly (sensor noise, latency, actuator errors), metrics")

    plant, sensor, act = core_loop.build_plant(cfg.plant, 230.0)
    tracker = core_loop.build_tracker(cfg.controller, traj)
    x = plant.x.copy()
    y = tuple(float(v) for v in x)
    u = (-0.05, 0.01, 0.01, 0.0)

    def advance():
        plant.k, plant.x = 0, x
        plant.advance(u)

    n = 5000
    parts = {"plant_advance": advance, "sensor_measure": lambda: sensor.measure(x),
             "controller_decide": lambda: tracker.decide_fast(12.3, y), "actuators_apply": lambda: act.apply(1.0, u)}
    la = load()
    out = {k: round(min(timeit.repeat(f, number=n, repeat=5)) / n * 1e6, 2) for k, f in parts.items()}
    emit(bench="core_loop_breakdown_us", load_avg_1min=la, **out,
         note="best of 5 x 5000 calls; plant_advance = Plant.advance (RK4 10 substeps in CasADi, tension, clip)")


def bench_campaign(runs: int, workers_list, name: str):
    from tsr_sil import campaign

    shipped = Path(sys.prefix) / "share" / "tsr_sil" / "config" / "chapter_dispersions.yaml"
    results = {}
    for workers in workers_list:
        out = Path(tempfile.mkdtemp(prefix="bench_campaign_"))
        try:
            c = campaign.load_campaign(shipped, runs)
            la = load()
            t0 = time.monotonic()
            s = campaign.execute(c, out / "o", workers=workers, scheduler=None, resume=False, quiet=True,
                                 dashboard=False)
            total = time.monotonic() - t0
            cpu = campaign.read_results(out / "o" / campaign.RESULTS_DIR).column("cpu_s").to_pylist()
        finally:
            shutil.rmtree(out, ignore_errors=True)
        results[workers] = s
        emit(bench=name, runs=runs, workers=workers, load_avg_1min=la, total_wall_s=round(total, 1),
             setup_wall_s=round(s["setup_wall_s"], 1), runs_wall_s=round(s["runs_wall_s"], 1),
             runs_per_s=round(s["runs_per_s"], 2), cpu_s_per_run=spread(cpu, 1, 3),
             runs_per_cpu_s=round(len(cpu) / sum(cpu), 2), load_avg_1min_end=load(), status=s["status_counts"],
             estimate={k: s["estimate"][k] for k in ("captured", "missed", "failed")},
             note="runs_per_cpu_s: runs per second of one core's CPU time (less sensitive to a shared machine)")
    if 1 in results and 2 in results:
        emit(bench=name + "_speedup", runs=runs,
             speedup_2_vs_1=round(results[2]["runs_per_s"] / results[1]["runs_per_s"], 2), target=1.7,
             load_avg_1min=load())


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--repeats", type=int, default=15)
    p.add_argument("--runs", type=int, default=120, help="runs of the 1-vs-2-worker comparison")
    p.add_argument("--full", action="store_true", help="also the 1000-run shipped campaign on 2 workers")
    args = p.parse_args()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    bench_core_loop(args.repeats)
    bench_campaign(args.runs, (1, 2), "campaign_local_cluster")
    if args.full:
        bench_campaign(1000, (2,), "campaign_1000_runs")


if __name__ == "__main__":
    main()
