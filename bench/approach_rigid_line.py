"""The reel's outer loop reading of the tension at C (laws.ReelGains.tension_C) side by side: the sign-blind
magnitude |f| (the law before) against the pull along the chord -f.e (compression reads negative), on the
straight `coupled` plant and the `beads` truth plant, estimator in the loop, typical navigation noise,
the chapter's deviations (docs/approach.md section 14). One JSON line per run on stdout.

  PYTHONPATH=... .venv/bin/python bench/approach_rigid_line.py [--jobs 2] [--quick]
"""
from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
import os
import subprocess
import sys

VARIANTS = {  # name -> laws.ReelGains overrides
    "magnitude": ["tension_C=magnitude"],  # the law before (main)
    "along_chord": ["tension_C=along_chord"],
    "by_shape": ["tension_C=by_shape"],
    "by_shape+inertia": ["tension_C=by_shape", "straight_line_inertia=true"],
}
HERE = os.path.dirname(os.path.abspath(__file__))


def cases(quick: bool, variants=tuple(VARIANTS)):
    plants = [("coupled", None, 0), ("coupled", None, 1), ("beads", 10, 0), ("beads", 20, 0), ("beads", 20, 1),
              ("beads", 40, 0)]
    tfs = (230.0,) if quick else (230.0, 300.0)
    for tf in tfs:
        for plant, n, seed in plants:
            for variant in variants:
                yield plant, n, seed, tf, variant


def run(case) -> dict:
    plant, n, seed, tf, variant = case
    cmd = [sys.executable, os.path.join(HERE, "approach_loop_diagnose.py"), "--plant", plant, "--seed", str(seed),
           "--tf", str(tf), "--reel", *VARIANTS[variant]]
    if n:
        cmd += ["--beads", str(n)]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
    d = json.loads(out.strip().splitlines()[-1])
    cap = d["capture"]
    return {"plant": plant if not n else f"beads N={n}", "seed": seed, "tf_s": tf, "reel": variant,
            "status": d["status"],
            "err_tf_m": cap["error_C_at_tf_m"], "err_end_m": cap["error_C_end_m"],
            "fuel_to_tf_Ns": cap["fuel_to_tf_Ns"], "peak_T_C_N": d["peak_T_C_N"], "peak_T_P_N": d["peak_T_P_N"],
            "min_tension_N": d["min_tether_tension_N"], "max_l0_m": d["max_l0_m"],
            "F_Bx_saturated_percent": d["F_Bx_saturated_percent"]}


def main(argv=None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--quick", action="store_true", help="t_f = 230 s only")
    p.add_argument("--variants", nargs="*", default=list(VARIANTS), choices=list(VARIANTS))
    a = p.parse_args(argv)
    with cf.ThreadPoolExecutor(max(1, a.jobs)) as ex:
        for row in ex.map(run, list(cases(a.quick, a.variants))):
            print(json.dumps(row), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
