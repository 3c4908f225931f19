"""Closed-loop SIL benchmark (JSON lines): real-time factor and steps/s, in-process and --processes."""
import json
import os
import statistics

from tsr_controller import sil


def main():
    os.environ.setdefault("ROS_DOMAIN_ID", str(55 + os.getpid() % 45))
    for processes in (False, True):
        rtf, sps, wall = [], [], []
        for _ in range(3):
            args = sil.build_parser().parse_args(["--deviation", "--json"] + (["--processes"] if processes else []))
            s = sil.run(args)
            rtf.append(s["real_time_factor"])
            sps.append(s["steps_per_s"])
            wall.append(s["wall_s"])
        print(json.dumps({"bench": "sil_closed_loop", "processes": processes, "rate_hz": 10.0,
                          "median_real_time_factor": round(statistics.median(rtf), 1),
                          "median_steps_per_s": round(statistics.median(sps), 1),
                          "median_loop_wall_s": round(statistics.median(wall), 2),
                          "target_real_time_factor": 10.0 if processes else 50.0,
                          "final_error_C_m": round(s["final_error_C_m"], 4)}), flush=True)


if __name__ == "__main__":
    main()
