"""From a campaign row to a run: the one seam where a (campaign, run id) becomes what is flown.

`loop_config` (core-loop settings of a run), `plan_spec` (what the planner is told) and `replay_argv` (the
tsr-sil command line of a run) are the only functions that turn a row into a run; `run_one` flies it in the
core loop and returns its results row (never raises).
"""
from __future__ import annotations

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


def load_campaign(path, runs_override: int | None = None, pinned_plan: Path | None = None) -> Campaign:
    """A campaign file, parsed and checked buildable (CampaignError otherwise)."""
    c = campaign_file.load_campaign(path, runs_override, pinned_plan)
    check_buildable(c)
    return c


def parse_campaign(data, text: str = "", default_name: str = "campaign", runs_override: int | None = None,
                   base_dir: Path | None = None) -> Campaign:
    c = campaign_file.parse_campaign(data, text, default_name, runs_override, base_dir)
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
    from .campaign_dispersions import sweep_point

    points = max(1, c.runs // c.runs_per_point) if c.sweep else 1
    for point in sorted({0, points - 1}):  # the nominal run at the first and the last sweep point
        values = {d.name: nominal_value(d) for d in c.dispersions}
        values.update(sweep_point(c.sweep, point))
        cfg = loop_config(c, values, 0)
        try:
            core_loop.build_plant(cfg.plant, 1.0)
            core_loop.build_tracker(cfg.controller, None)
        except (ValueError, TypeError, KeyError) as exc:
            where = f" at sweep point {sweep_point(c.sweep, point)}" if c.sweep else ""
            raise CampaignError(f"invalid plant or controller settings{where}: {exc}") from None



def run_spec(c: Campaign, values: dict, seed: int):
    """The RunSpec of a run: nominal settings, campaign overrides, then the dispersed values; the seeds of the
    sensor noise and the command drops from the run seed. CampaignError if the spec refuses the values."""
    from .spec import RunSpec, SpecError
    from tsr_plant import plant_params

    plant = dict(c.plant_params)
    plant["sensor_seed"] = int(seed % (2**31 - 1))
    plant["actuator_seed"] = int((seed >> 31) % (2**31 - 1))
    arrays: dict[str, list] = {}
    defaults = plant_params.defaults()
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
    fields = RunSpec.fields_of_plant_values(plant)
    if c.end_time_s is not None:
        fields["end_time_s"] = c.end_time_s
    try:
        return RunSpec(deviation=c.deviation, plant_model=c.plant_model, rate_hz=c.rate_hz, plan_model=c.plan_model,
                       tf_s=c.tf_s, min_tension_N=c.min_tension_N, controller=c.controller, schedule=c.schedule,
                       controller_params=dict(c.controller_params), approach=getattr(c, "approach", "chapter"),
                       **fields)
    except SpecError as exc:
        raise CampaignError(f"invalid plant or controller settings: {exc}") from None


def loop_config(c: Campaign, values: dict, seed: int):
    """The core-loop configuration of a run (its RunSpec's)."""
    return run_spec(c, values, seed).loop_config()


def plan_spec(c: Campaign):
    """What the planner is told: the nominal run's RunSpec's plan (no dispersion reaches the planner)."""
    from .spec import RunSpec
    return RunSpec(plan_model=c.plan_model, tf_s=c.tf_s, min_tension_N=c.min_tension_N).plan_spec()


def plan_file_name(c: Campaign) -> str:
    """Name of the plan in DIR/plans/: the pinned plan by its content, else by the planner spec's key."""
    return f"plan-pinned-{c.plan_sha256[:16]}.npz" if c.plan_file else f"plan-{plan_spec(c).key()}.npz"


def campaign_plan(c: Campaign):
    """The plan the runs fly: the pinned file (read as tsr-sil --plan reads it, the wire form), or the nominal
    plan solved here (cached by its spec)."""
    from . import core_loop

    if not c.plan_file:
        return core_loop.plan(plan_spec(c))
    from tsr_msgs_py.views import Trajectory, ValidationError

    if campaign_file.file_sha256(Path(c.plan_file)) != c.plan_sha256:
        raise CampaignError(f"plan {c.plan_file} changed since the campaign file was read")
    try:
        return core_loop.wire_trajectory(Trajectory.load(c.plan_file))
    except (ValidationError, OSError, ValueError) as exc:
        raise CampaignError(f"plan {c.plan_file}: not a plan file ({' '.join(str(exc).split())[:80]})") from None


def run_one(payload: dict, run_id: int, trajectory, nominal: bool = False) -> dict:
    """One run as a results row. Never raises: an exception is a row with status 'failed' and the reason.
    `nominal`: the campaign's configuration without any dispersion (seed 0), the report's reference run."""
    from . import core_loop

    w0, c0 = time.perf_counter(), time.process_time()
    c = Campaign.from_payload(payload) if isinstance(payload, dict) else payload
    row = {k: math.nan for k in METRIC_COLUMNS}
    row.update(run_id=int(run_id), seed=0, steps=0, dropped_commands=0, status="failed", reason="")
    try:
        seed, values = (0, {}) if nominal else sample_run(c, run_id)
        row["seed"] = seed
        for name, v in values.items():
            row[f"d_{name}"] = v
        cfg = loop_config(c, values, seed)
        res = core_loop.fly(cfg, trajectory, record_y=False)
        every = int(payload.get("trace_every", 0)) if isinstance(payload, dict) else 0
        if every > 0:
            row["_trace"] = run_trace(res, cfg, c.plant_model, every)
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
                       min_tension_N=_float(s["min_tether_tension_N"]), slack_percent=_float(s["slack_percent"]),
                       dropped_commands=int(s["dropped_commands"]), sim_time_s=float(res.t[s["steps"]]))
            x_end = res.x[s["steps"]]
            row["final_error_C_plan_m"] = _plan_error(trajectory, float(res.t[s["steps"]]), x_end)
            if s["status"] == "ok" and not all(math.isfinite(row[k]) for k in ("final_error_C_m", "fuel_total")):
                row["status"], row["reason"] = "diverged", "non-finite final error or fuel"
    except Exception as exc:  # noqa: BLE001  (a run that raises is a row, never a crashed campaign)
        row["status"], row["reason"] = "failed", f"{type(exc).__name__}: {exc}"[:500]
    extra = payload if isinstance(payload, dict) else {}
    row["plan_hash"], row["code_version"] = extra.get("plan_hash"), extra.get("code_version")
    row["wall_s"] = time.perf_counter() - w0
    row["cpu_s"] = time.process_time() - c0
    row["worker"] = f"{os.uname().nodename}:{os.getpid()}"
    return row


TRACE_STATES = ("l", "l_dot", "theta", "theta_dot", "phi", "phi_dot")
TRACE_INPUTS = ("l_ddot0", "F_Bx", "F_Bz", "F_M")


def run_trace(res, cfg, variant: str, every: int) -> dict:
    """A run's time series, every `every`-th control period, float32 (0.1 mm at 1.4 km): the true states, the
    commands the plant held, the inputs applied after actuators and saturation, and the tether tension at C of
    the coupled model (Newton's law for the robot with the run's physical parameters; the truth plant's own
    tension is in its row's min_tension_N)."""
    from tsr_plant import model

    defaults = model.Params()
    p = model.Params(**{k: float(cfg.plant.get(k, getattr(defaults, k))) for k in ("m_B", "I_B", "mu", "d")})
    n = res.applied.shape[0]
    k = np.arange(0, res.t.shape[0], every)
    trace = {"t": res.t[k]}
    for i, name in enumerate(TRACE_STATES):
        trace[name] = res.x[k, i]
    ku = k[k < n]
    for i, name in enumerate(TRACE_INPUTS):
        trace[f"cmd_{name}"] = res.commanded[ku, i]
        trace[f"u_{name}"] = res.applied[ku, i]
    tension = np.full(ku.shape, np.nan)
    if ku.size:
        f = model.tether_force(variant if variant in model.VARIANTS else "coupled").map(int(ku.size))
        out = np.asarray(f(res.x[ku].T, res.applied[ku].T, np.tile(p.vector().reshape(-1, 1), (1, ku.size))))
        tension = out[0]
    trace["tension_C_N"] = tension
    return {name: np.asarray(v, dtype=np.float32) for name, v in trace.items()}


def _float(v) -> float:
    """A summary value as a results float (None: not available -> nan)."""
    return math.nan if v is None else float(v)


def _plan_error(trajectory, t: float, x) -> float:
    xr, _ = trajectory.sample(t - trajectory.start_time)
    c = np.array([x[0] * math.cos(x[2]), -x[0] * math.sin(x[2])])
    cr = np.array([xr[0] * math.cos(xr[2]), -xr[0] * math.sin(xr[2])])
    return float(np.linalg.norm(c - cr))


def run_chunk(payload: dict, run_ids: list, trajectory) -> list:
    """The rows of some runs, on a worker that runs the client's code and has its plan (RuntimeError otherwise:
    the runs stay outstanding, never rows)."""
    expected = payload.get("code_version")
    here = code_version()
    if expected is not None and here != expected:
        raise RuntimeError(f"worker {os.uname().nodename}:{os.getpid()} runs code {here}, the campaign {expected}")
    if payload.get("plan_hash") is not None and plan_hash(trajectory) != payload["plan_hash"]:
        raise RuntimeError(f"worker {os.uname().nodename}:{os.getpid()} holds another plan")
    return [run_one(payload, i, trajectory) for i in run_ids]


_VERSION_CACHE: dict = {}


def code_version() -> str:
    """What the runs' numbers depend on besides the inputs: the source of the five packages (every .py file)
    and the versions of Python, numpy and CasADi, as 'tsr-sil-<16 hex>' (cached per process)."""
    if "v" not in _VERSION_CACHE:
        import hashlib
        import platform

        import casadi
        import tsr_controller
        import tsr_msgs_py
        import tsr_planner
        import tsr_plant
        import tsr_sil

        h = hashlib.sha256(f"python {platform.python_version()} numpy {np.__version__} casadi {casadi.__version__}"
                           .encode())
        for pkg in (tsr_msgs_py, tsr_plant, tsr_planner, tsr_controller, tsr_sil):
            root = Path(pkg.__file__).parent
            for path in sorted(root.rglob("*.py")):
                h.update(str(path.relative_to(root.parent)).encode())
                h.update(path.read_bytes())
        _VERSION_CACHE["v"] = "tsr-sil-" + h.hexdigest()[:16]
    return _VERSION_CACHE["v"]


def plan_hash(trajectory) -> str:
    """SHA-256 (16 hex) of a plan's arrays as flown (times, states, inputs, rates, start time): two plans with
    the same hash are the same numbers."""
    import hashlib

    h = hashlib.sha256()
    for a in (trajectory.t, trajectory.x, trajectory.u, trajectory.xdot, np.array(trajectory.start_time)):
        if a is not None:
            a = np.ascontiguousarray(np.asarray(a, dtype=float))
            h.update(str(a.shape).encode())
            h.update(a.tobytes())
    return h.hexdigest()[:16]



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


def recorded_row(out: Path, run_id: int) -> dict | None:
    """The results row of `run_id` in a campaign's output directory, or None (no results, run not flown)."""
    from .campaign_store import RESULTS_DIR, read_results

    try:
        table = read_results(Path(out) / RESULTS_DIR)
    except CampaignError:
        return None
    rows = [r for r in table.to_pylist() if r.get("run_id") == run_id]
    return rows[-1] if rows else None


# what a replay through the ROS graph must reproduce of its row, bit for bit (the core loop equals the graph)
REPLAY_COMPARED = (("final_error_C_m", "final_error_C_m"), ("fuel_total", ("fuel", "total")),
                   ("J", ("fuel", "J")))


def replay_verdict(row: dict | None, summary: dict) -> tuple[bool | None, str]:
    """(PASS?, one line): the replay's numbers against its campaign row (None: nothing to compare)."""
    if row is None:
        return None, "no results row for this run: nothing to compare"
    if row.get("status") != "ok":
        return None, f"the row's status is {row.get('status')!r}: nothing to compare"
    diffs = []
    for col, key in REPLAY_COMPARED:
        got = summary
        for k in (key if isinstance(key, tuple) else (key,)):
            got = got.get(k) if isinstance(got, dict) else None
        want = row.get(col)
        if got != want:
            diffs.append(f"{col} {want!r} in the row, {got!r} replayed")
    if diffs:
        return False, "; ".join(diffs)
    return True, ", ".join(f"{col} {row[col]!r}" for col, _ in REPLAY_COMPARED) + " equal to the row, bit for bit"


def replay(c: Campaign, out: Path, run_id: int, bag: Path | None, as_json: bool) -> int:
    """Re-fly run `run_id` through the ROS graph and compare it with its row: PASS (exit 0) when the final error,
    fuel and J are the row's bit for bit, FAIL (exit 1) otherwise; the summary is printed as tsr-sil prints it."""
    import json

    from . import sil
    from .summary import format_summary
    from tsr_msgs_py.metrics import json_safe

    if not 0 <= run_id < c.runs:
        raise CampaignError(f"run id {run_id} outside 0..{c.runs - 1}")
    plan_path = out / "plans" / plan_file_name(c)
    if not plan_path.exists():
        traj = campaign_plan(c)
        plan_path.parent.mkdir(parents=True, exist_ok=True)
        traj.save(plan_path)
    argv = replay_argv(c, run_id, plan_path, bag, as_json)
    print(f"[tsr-campaign] replay run {run_id}: tsr-sil {' '.join(argv)}", file=sys.stderr, flush=True)
    try:
        spec, options = sil.validate(sil.build_parser().parse_args(argv))
    except sil.UsageError as exc:
        raise CampaignError(f"replay: {exc}") from None
    try:
        summary = sil.run(spec, options)
    except sil.Interrupted:
        print("tsr-campaign: replay interrupted; the bag (if any) is finalized", file=sys.stderr)
        return 130
    except (sil.UsageError, RuntimeError, TimeoutError) as exc:
        print(f"tsr-campaign: replay of run {run_id} failed: {exc}", file=sys.stderr)
        return 1
    summary = json_safe(summary)
    print(json.dumps(summary, allow_nan=False) if as_json else format_summary(summary))
    ok, why = replay_verdict(recorded_row(out, run_id), summary)
    verdict = {True: "PASS", False: "FAIL", None: "NO ROW"}[ok]
    print(f"tsr-campaign: replay of run {run_id}: {verdict}: {why}", file=sys.stderr)
    return 1 if ok is False else 0
