"""Per-run overheads of the run description and its summary (JSON lines): RunSpec construction (validation by
the node tables), the controller's per-state decision (law + reference sampling) and the one summary builder,
against the core loop's own time per run. The machine may be shared: medians with min and max, and the load."""
import json
import os
import statistics
import sys
import timeit


def spread(values, scale=1.0, nd=2):
    return {"median": round(statistics.median(values) * scale, nd), "min": round(min(values) * scale, nd),
            "max": round(max(values) * scale, nd), "n": len(values)}


def main():
    from tsr_sil import RunSpec, core_loop

    la = round(os.getloadavg()[0], 2)
    make = lambda: RunSpec(deviation=True, plant_params={"mu": 0.005}, sensor_seed=7,  # noqa: E731
                           actuators={"command_drop_probability": 0.01})
    spec = make()
    per = [t / 50 for t in timeit.repeat(make, number=50, repeat=7)]
    traj = core_loop.plan(spec.plan_spec())
    cfg = spec.loop_config()
    walls, summ = [], []
    for _ in range(5):
        res = core_loop.fly(cfg, traj, record_y=False)
        walls.append(res.wall_s)
        summ.append(min(timeit.repeat(lambda: core_loop.summarize(res, traj), number=1, repeat=3)))
    from tsr_sil.approaches import ChapterApproach
    ctrl = ChapterApproach(spec, traj)
    y = tuple(float(v) for v in traj.x[500])
    t_ns = int(round(float(traj.t[500]) * 1e9))
    decide = [t / 20000 for t in timeit.repeat(lambda: ctrl.command(t_ns, y), number=20000, repeat=7)]
    periods = res.applied.shape[0]
    print(json.dumps({"bench": "run_spec_overheads", "load_avg_1min": la, "periods": periods,
                      "run_spec_construct_ms": spread(per, 1e3, 3),
                      "controller_decision_us": spread(decide, 1e6),
                      "summary_build_ms": spread(summ, 1e3),
                      "core_loop_run_ms": spread(walls, 1e3, 1),
                      "note": "spec + summary per run vs the loop itself; decision = law + reference sampling"}),
          flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
