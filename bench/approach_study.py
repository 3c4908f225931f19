"""Approach measurements on the truth plant (docs/approach.md), JSON lines on stdout.

  PYTHONPATH=... python bench/approach_study.py tradeoff   # free-flyer vs tether-aware, t_f x N
  PYTHONPATH=... python bench/approach_study.py robust     # strings and seeds not tuned on, t_f = 230 s
Each line: the FlightSpec fields and the metrics of tsr_controller.approach.harness.fly."""
import json
import sys

from tsr_controller.approach import harness as h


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
    else:
        raise SystemExit(f"unknown study {which!r}: tradeoff | robust")


if __name__ == "__main__":
    for spec in specs(sys.argv[1] if len(sys.argv) > 1 else "tradeoff"):
        out = h.fly(spec)
        print(json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in out.items()}), flush=True)
