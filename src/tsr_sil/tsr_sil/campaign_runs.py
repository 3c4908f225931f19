"""From a campaign row to a run: the one seam where a (campaign, run id) becomes what is flown.

`loop_config` (core-loop settings of a run), `plan_spec` (what the planner is told) and `replay_argv` (the
tsr-sil command line of a run) are the only functions that turn a row into a run; `run_one` flies it in the
core loop and returns its results row (never raises).
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from .campaign_dispersions import QUANTITIES, CampaignError, nominal_value, run_seed, sample_run  # noqa: F401
from .campaign_file import Campaign
from . import campaign_file
from .campaign_store import METRIC_COLUMNS


def load_campaign(path, runs_override: int | None = None) -> Campaign:
    """A campaign file, parsed and checked buildable (CampaignError otherwise)."""
    c = campaign_file.load_campaign(path, runs_override)
    check_buildable(c)
    return c


def parse_campaign(data, text: str = "", default_name: str = "campaign", runs_override: int | None = None) -> Campaign:
    c = campaign_file.parse_campaign(data, text, default_name, runs_override)
    check_buildable(c)
    return c


def check_buildable(c: Campaign) -> None:
    """Every parameter name known and the nominal run's plant and controller valid (before anything runs)."""
    from . import core_loop

    known = core_loop.known_plant_parameters()
    unknown = sorted(set(c.plant_params) - known)
    if unknown:
        raise CampaignError(f"unknown plant parameter(s) {unknown} in plant.params")
    for d in c.dispersions:
        q = QUANTITIES[d.name]
        if q.param is not None and q.param not in known:
            raise CampaignError(f"dispersion {d.name} sets plant parameter {q.param!r}, which this build's plant "
                                f"does not have (needs the truth plant)")
    cfg = loop_config(c, {d.name: nominal_value(d) for d in c.dispersions}, 0)
    try:
        core_loop.build_plant(cfg.plant, 1.0)
        core_loop.build_tracker(cfg.controller, None)
    except (ValueError, TypeError, KeyError) as exc:
        raise CampaignError(f"invalid plant or controller settings: {exc}") from None



def loop_config(c: Campaign, values: dict, seed: int):
    """The core-loop configuration of a run: nominal settings, campaign overrides, then the dispersed values."""
    from . import core_loop, sil

    args = argparse.Namespace(plant_model=c.plant_model, rate=c.rate_hz, deviation=c.deviation,
                              deviation_length=0.1, deviation_angle=5.0)
    plant = sil.plant_values(args, 1e6)
    for k in ("end_time_s", "autostart", "lockstep_timeout_s"):
        plant.pop(k, None)
    plant.update(c.plant_params)
    plant["sensor_seed"] = int(seed % (2**31 - 1))
    plant["actuator_seed"] = int((seed >> 31) % (2**31 - 1))
    arrays: dict[str, list] = {}
    defaults = core_loop.plant_defaults()
    for name, v in values.items():
        q = QUANTITIES[name]
        if q.param is None:
            continue
        if q.index is None:
            plant[q.param] = v
        else:
            arr = arrays.setdefault(q.param, list(plant.get(q.param, defaults[q.param])))
            arr[q.index] = float(v)
    plant.update(arrays)
    if "fault_duration_s" in values:
        plant["fault_end_s"] = float(plant.get("fault_start_s", 0.0)) + float(values["fault_duration_s"])
    thr, mode = plant.get("fault_thruster", "none"), plant.get("fault_mode", "none")
    if thr == "none" or mode == "none":  # one of them off: no fault
        plant["fault_thruster"], plant["fault_mode"] = "none", "none"
    ctrl = sil.controller_overrides(c.controller, c.schedule, c.rate_hz)
    ctrl.pop("use_sim_time", None)
    ctrl.update(c.controller_params)
    return core_loop.LoopConfig(plant=plant, controller=ctrl, end_time_s=c.end_time_s)


def plan_spec(c: Campaign):
    from . import core_loop
    return core_loop.PlanSpec(model=c.plan_model, tf_s=c.tf_s, min_tension_N=c.min_tension_N)


def run_one(payload: dict, run_id: int, trajectory) -> dict:
    """One run as a results row. Never raises: an exception is a row with status 'failed' and the reason."""
    from . import core_loop

    w0, c0 = time.perf_counter(), time.process_time()
    c = Campaign.from_payload(payload) if isinstance(payload, dict) else payload
    row = {k: math.nan for k in METRIC_COLUMNS}
    row.update(run_id=int(run_id), seed=0, steps=0, dropped_commands=0, status="failed", reason="")
    try:
        seed, values = sample_run(c, run_id)
        row["seed"] = seed
        for name, v in values.items():
            row[f"d_{name}"] = v
        cfg = loop_config(c, values, seed)
        res = core_loop.fly(cfg, trajectory, record_y=False)
        d = float(cfg.plant.get("d", core_loop.plant_defaults()["d"]))
        s = core_loop.summarize(res, trajectory, d)
        row["status"], row["reason"], row["steps"] = s["status"], s["reason"], int(s["steps"])
        if s["steps"] > 0:
            f, sat = s["fuel"], s["saturation_percent"]
            row.update(final_error_C_m=s["final_error_C_m"], final_error_B_m=s["final_error_B_m"],
                       fuel_F_Bx=f["F_Bx"], fuel_F_Bz=f["F_Bz"], fuel_F_M=f["F_M"], fuel_total=f["total"], J=f["J"],
                       sat_l_ddot0=sat["l_ddot0"], sat_F_Bx=sat["F_Bx"], sat_F_Bz=sat["F_Bz"], sat_F_M=sat["F_M"],
                       max_error_l=s["max_error_l"], max_error_theta=s["max_error_theta"],
                       max_error_phi=s["max_error_phi"], max_position_error_C_m=s["max_position_error_C_m"],
                       min_tension_N=s["min_tension_N"], slack_percent=s["slack_percent"],
                       dropped_commands=int(s["dropped_commands"]), sim_time_s=float(res.t[s["steps"]]))
            ts = s.get("tether_state") or {}
            if "tension_C_N" in ts and not math.isfinite(row["min_tension_N"]):
                row["min_tension_N"] = float(ts["tension_C_N"])
            x_end = res.x[s["steps"]]
            row["final_error_C_plan_m"] = _plan_error(trajectory, float(res.t[s["steps"]]), x_end)
            if s["status"] == "ok" and not all(math.isfinite(row[k]) for k in ("final_error_C_m", "fuel_total")):
                row["status"], row["reason"] = "diverged", "non-finite final error or fuel"
    except Exception as exc:  # noqa: BLE001  (a run that raises is a row, never a crashed campaign)
        row["status"], row["reason"] = "failed", f"{type(exc).__name__}: {exc}"[:500]
    row["wall_s"] = time.perf_counter() - w0
    row["cpu_s"] = time.process_time() - c0
    row["worker"] = f"{os.uname().nodename}:{os.getpid()}"
    return row


def _plan_error(trajectory, t: float, x) -> float:
    xr, _ = trajectory.sample(t - trajectory.start_time)
    c = np.array([x[0] * math.cos(x[2]), -x[0] * math.sin(x[2])])
    cr = np.array([xr[0] * math.cos(xr[2]), -xr[0] * math.sin(xr[2])])
    return float(np.linalg.norm(c - cr))


def run_chunk(payload: dict, run_ids: list, trajectory) -> list:
    return [run_one(payload, i, trajectory) for i in run_ids]



# ============================================================================ replay through the ROS SIL
def _yaml_float(v: float) -> str:
    """repr(v) in a form YAML 1.1 (PyYAML) reads back as the same float: a mantissa with a dot, a signed
    exponent ('1e-05' would be a string there, '1.0e-05' is the float)."""
    text = repr(float(v))
    mant, e, exp = text.partition("e")
    if "." not in mant and mant.lstrip("-").isdigit():
        mant += ".0"
    if e and exp[:1] not in "+-":
        exp = "+" + exp
    return mant + (("e" + exp) if e else "")


def _format_param(v) -> str:
    """A --plant-param value (tsr-sil parses values as YAML)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_yaml_float(x) for x in v) + "]"
    if isinstance(v, float):
        return _yaml_float(v)
    return str(v)


def replay_argv(c: Campaign, run_id: int, plan_path: Path, bag: Path | None, as_json: bool = True) -> list[str]:
    """The tsr-sil command line that re-flies run `run_id` through the ROS lockstep SIL (plant parameters via
    --plant-param NAME=VALUE, one per value that differs from the plant node's default; values in YAML syntax
    that reads back bit-exactly: floats with a dot and a signed exponent, arrays as [a, b, c])."""
    from . import core_loop

    if c.controller_params:
        raise CampaignError("replay: controller.params cannot be passed to tsr-sil (only kind, schedule, rate)")
    seed, values = sample_run(c, run_id)
    cfg = loop_config(c, values, seed)
    argv = ["--scenario", "chapter", "--plan", str(plan_path), "--plant-model", c.plant_model,
            "--controller", c.controller, "--schedule", c.schedule, "--rate", repr(c.rate_hz)]
    if c.deviation:
        argv.append("--deviation")
    if bag is not None:
        argv += ["--bag", str(bag)]
    if as_json:
        argv.append("--json")
    defaults = core_loop.plant_defaults()
    managed = {"model_variant", "control_period_s", "apply_deviation", "deviation_length_m", "deviation_angle_deg"}
    for name in sorted(cfg.plant):
        v = cfg.plant[name]
        if name in managed or defaults.get(name) == v:
            continue
        argv += ["--plant-param", f"{name}={_format_param(v)}"]
    if c.end_time_s is not None:
        argv += ["--plant-param", f"end_time_s={_yaml_float(c.end_time_s)}"]
    return argv


def sil_has_plant_param() -> bool:
    from . import sil
    return any("--plant-param" in a.option_strings for a in sil.build_parser()._actions)


def replay(c: Campaign, out: Path, run_id: int, bag: Path | None, as_json: bool) -> int:
    from . import sil

    if not 0 <= run_id < c.runs:
        raise CampaignError(f"run id {run_id} outside 0..{c.runs - 1}")
    plans = sorted((out / "plans").glob("plan-*.npz")) if (out / "plans").is_dir() else []
    key = plan_spec(c).key()
    plan_path = out / "plans" / f"plan-{key}.npz"
    if not plan_path.exists():
        from . import core_loop
        traj = core_loop.plan(plan_spec(c))
        plan_path.parent.mkdir(parents=True, exist_ok=True)
        traj.save(plan_path)
    del plans
    argv = replay_argv(c, run_id, plan_path, bag, as_json)
    if any(a == "--plant-param" for a in argv) and not sil_has_plant_param():
        raise CampaignError("replay needs tsr-sil --plant-param (not in this build) to pass the dispersed values: "
                            + " ".join(argv))
    print(f"[tsr-campaign] replay run {run_id}: tsr-sil {' '.join(argv)}", file=sys.stderr, flush=True)
    return sil.main(argv)

