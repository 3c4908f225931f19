"""Approach measurements on the truth plant (docs/approach.md), JSON lines on stdout.

  PYTHONPATH=... python bench/approach_study.py tradeoff   # free-flyer vs tether-aware, t_f x N
  PYTHONPATH=... python bench/approach_study.py robust     # strings and seeds not tuned on, t_f = 230 s
  PYTHONPATH=... python bench/approach_study.py dispersed [runs]  # chapter_dispersions-like draws, no faults
  ... [--replan P] [--min-horizon s] [--behind-thrust N] [--shard k/K] [--draws i,j,...]
      # tether-aware with receding-horizon guidance every P s (receding.RecedingConfig); --shard: only every
      # K-th flight from the k-th (parallel processes); --draws: only these flight indices
Each line: the FlightSpec fields and the metrics of tsr_controller.approach.harness.fly (with --replan also
replan_period_s, replans, replans_failed, replans_behind, replan_cpu_s_median / _max)."""
import copy
import json
import statistics
import sys

import numpy as np

from tsr_controller.approach import controller as ctl
from tsr_controller.approach import harness as h
from tsr_controller.approach import receding
from tsr_plant.actuators import ActuatorConfig


def dispersed(runs: int, approach: str = "tether-aware", seed: int = 20261220):
    """Draws as src/tsr_controller/config/chapter_dispersions.yaml (1 sigma), faults excluded, on beads N = 20."""
    rng = np.random.default_rng(seed)
    for k in range(runs):
        n = rng.normal
        x0 = (n(0, 0.02), n(0, 0.1), n(0, 0.0175), n(0, 0.002), n(0, 0.0175), n(0, 0.005))
        x0 = (x0[0], max(x0[1], -9.9), *x0[2:])
        truth = (("m_B", n(2.0, 0.04)), ("I_B", n(0.1, 0.005)), ("d", n(0.3, 0.003)))
        act = ActuatorConfig(thrust_scale=tuple(n(1.0, 0.03, 3)), misalignment_rad=tuple(n(0.0, 0.0087, 2)),
                             deploy_accel_scale=n(1.0, 0.02), deploy_accel_bias_mps2=n(0.0, 0.001),
                             command_drop_probability=rng.uniform(0.0, 0.05), seed=k)
        bias = (0.0, 0.0, n(0, 1e-5), 0.0, n(0, 5e-4), 0.0)
        yield h.FlightSpec(approach=approach, t_f=230.0, n_beads=20, mu_scale=n(1.0, 0.05), seed=k, truth=truth,
                           actuator=act, sensor_bias=bias, latency_periods=int(rng.choice([0, 1, 2], p=[.5, .3, .2])),
                           x0_offset=x0)


def specs(which: str):
    if which == "tradeoff":
        for n in (20, 40):
            for a in ("free-flyer", "tether-aware"):
                for tf in (230.0, 260.0, 300.0, 400.0):
                    yield h.FlightSpec(approach=a, t_f=tf, n_beads=n)
    elif which == "robust":
        for a in ("tether-aware", "free-flyer"):
            for kw in ({"n_beads": 10}, {"n_beads": 80}, {"EA_scale": 0.3}, {"EA_scale": 3.0}, {"mu_scale": 0.8},
                       {"mu_scale": 1.2}, {"alpha_s": 0.002}, {"alpha_s": 0.05}, {"seed": 1}, {"seed": 2},
                       {"seed": 3}, {"noise": False}, {"load_cell": False}):
                yield h.FlightSpec(approach=a, t_f=230.0, **kw)
    elif which == "dispersed":
        yield from dispersed(int(ARGS[1]) if len(ARGS) > 1 else 30)
    elif which == "rh-nominal":  # the receding-horizon measurements of docs/approach.md: nominal N = 20/40
        for n in (20, 40):
            yield h.FlightSpec(approach="tether-aware", t_f=230.0, n_beads=n)
    elif which == "rh-untuned":  # strings and seeds never flown while choosing the receding-horizon design
        for kw in ({"n_beads": 10}, {"n_beads": 80}, {"seed": 11}, {"seed": 12}, {"mu_scale": 1.2}):
            yield h.FlightSpec(approach="tether-aware", t_f=230.0, **kw)
    elif which == "dispersed-other":  # 30 draws from another seed range (not the 60 of `dispersed`)
        yield from dispersed(int(ARGS[1]) if len(ARGS) > 1 else 30, seed=7)
    else:
        raise SystemExit(f"unknown study {which!r}: tradeoff | robust | dispersed | rh-nominal | rh-untuned | "
                         "dispersed-other")


def _option(name: str, default: str) -> str:
    if name in sys.argv:
        i = sys.argv.index(name)
        value = sys.argv[i + 1]
        del sys.argv[i:i + 2]
        return value
    return default


def fly_receding(spec, period_s: float, cache: dict, **rh) -> dict:
    """One flight with receding-horizon guidance; the first plan (from the nominal start) is made once per t_f."""
    cfg = ctl.default_config("tether-aware", spec.t_f)
    if spec.t_f not in cache:
        cache[spec.t_f] = receding.build(cfg, receding.RecedingConfig(replan_period_s=period_s, **rh))
    c = copy.deepcopy(cache[spec.t_f])
    out = h.fly(spec, cfg=cfg, controller=c)
    st = c.reference.stats
    cpu = st["cpu_s"] or [0.0]
    out.update(replan_period_s=period_s, **rh, replans=st["replans"], replans_failed=st["failed"],
               replans_behind=st["behind"], replan_cpu_s_median=statistics.median(cpu), replan_cpu_s_max=max(cpu))
    return out


if __name__ == "__main__":
    replan = float(_option("--replan", "0"))
    k, K = (int(v) for v in _option("--shard", "0/1").split("/"))
    rh = {}
    if "--min-horizon" in sys.argv:
        rh["min_horizon_s"] = float(_option("--min-horizon", "20"))
    if "--behind-thrust" in sys.argv:
        rh["behind_thrust_max_N"] = float(_option("--behind-thrust", "0.18"))
    draws = _option("--draws", "")
    draws = {int(v) for v in draws.split(",")} if draws else None
    ARGS = sys.argv[1:]
    cache = {}
    for i, spec in enumerate(specs(ARGS[0] if ARGS else "tradeoff")):
        if i % K != k or (draws is not None and i not in draws):
            continue
        out = fly_receding(spec, replan, cache, **rh) if replan > 0 else h.fly(spec)
        out["draw"] = i
        print(json.dumps({k_: (round(v, 4) if isinstance(v, float) else v) for k_, v in out.items()}), flush=True)
