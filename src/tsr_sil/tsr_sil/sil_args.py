"""`tsr-sil`'s command line: the parser (argument groups) and its conversion to a RunSpec and RunnerOptions
(`spec_from_args`, `options_from_args`). Every refusal is a UsageError naming the option; node parameters are
checked by the nodes' own tables (through RunSpec), so a value a node refuses, tsr-sil refuses. ROS-free."""
from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

from tsr_msgs_py.cli_checks import OneLineParser  # errors: one stderr line, exit 2
from tsr_plant import model, scenario
from tsr_plant.plant_core import PLANT_VARIANTS

from .approaches import APPROACHES
from .spec import CONTROLLER_KINDS, Replanning, RunnerOptions, RunSpec, SpecError

MODELS = model.VARIANTS
PLANT_MODELS = PLANT_VARIANTS
CONTROLLERS = CONTROLLER_KINDS
GRAPH_CHECK_S = 1.0  # wall time spent looking for a TSR graph already running on the domain
# spec field -> the option that sets it (refusals name the option)
FIELD_OPTIONS = {
    "deviation": "--deviation", "deviation_length_m": "--deviation-length", "deviation_angle_deg": "--deviation-angle",
    "plan_model": "--model", "plant_model": "--plant-model", "beads": "--beads", "params": "--param",
    "plant_params": "--plant-param", "controller_params": "--controller-param", "planner_params": "--planner-param",
    "sensors": "--plant-param", "actuators": "--plant-param", "sensor_seed": "--plant-param",
    "actuator_seed": "--plant-param", "end_time_s": "--plant-param", "controller": "--controller",
    "schedule": "--schedule", "rate_hz": "--rate", "cost": "--cost", "tf_s": "--tf", "min_tension_N": "--min-tension",
    "replanning.period_s": "--replan-period", "replanning.latency_s": "--replan-latency",
    "replanning.min_horizon_s": "--replan-min-horizon", "replanning.wait_s": "--replan-wait", "plan_file": "--plan",
    "scenario": "--scenario", "timeout_s": "--timeout", "graph_check_s": "--graph-check",
    "visualization_period_s": "--vis-period", "capture_tolerance_m": "--capture-tolerance",
    "hold_command_after_s": "--hold-command-after", "foxglove_port": "--foxglove", "approach": "--approach",
}


class UsageError(ValueError):
    """A command-line input is not acceptable; the message names it and says why."""


class _Formatter(argparse.HelpFormatter):
    """Defaults printed once: appended unless the help already states one, or there is none to state."""

    def _get_help_string(self, action):
        text = action.help or ""
        if "default" in text or action.default in (None, False, [], argparse.SUPPRESS):
            return text
        return f"{text} (default: %(default)s)"


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="tsr-sil", formatter_class=_Formatter,
                      description="plan through the planner node, then run plant and controller in lockstep to t_f "
                                  "(docs/design.md)")
    g = p.add_argument_group("scenario")
    g.add_argument("--scenario", default="chapter", choices=["chapter"], help="scenario (section 5.3)")
    g.add_argument("--deviation", action="store_true", help="chapter's initial deviations: +0.1 m, +5 deg")
    g.add_argument("--deviation-length", type=float, default=scenario.DEVIATION_LENGTH_M, metavar="M",
                   help="initial length deviation with --deviation [m]")
    g.add_argument("--deviation-angle", type=float, default=math.degrees(scenario.DEVIATION_ANGLE_RAD), metavar="DEG",
                   help="initial theta deviation with --deviation [deg]")
    g = p.add_argument_group("models and parameters (NAME=VALUE in YAML syntax; names as the nodes declare them)")
    g.add_argument("--model", default="coupled", choices=MODELS, help="model the planner transcribes")
    g.add_argument("--plant-model", default="coupled", choices=PLANT_MODELS,
                   help="model the plant integrates (beads: the lumped-mass elastic tether, the truth plant)")
    g.add_argument("--beads", type=int, default=None, metavar="N",
                   help="with --plant-model beads: number of beads on the reference length (default: the plant's, 20)")
    g.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="set a parameter on every node that declares it (repeatable; e.g. mu=0.0054)")
    g.add_argument("--plant-param", action="append", default=[], metavar="NAME=VALUE",
                   help="set a plant-node parameter: the truth only (repeatable; sensors, actuator errors, faults, "
                        "seeds, end_time_s too)")
    g.add_argument("--controller-param", action="append", default=[], metavar="NAME=VALUE",
                   help="set a controller-node parameter (repeatable)")
    g.add_argument("--planner-param", action="append", default=[], metavar="NAME=VALUE",
                   help="set a planner-node parameter (repeatable)")
    g = p.add_argument_group("control")
    g.add_argument("--controller", default="coordinated", choices=CONTROLLERS,
                   help="tracking law; open-loop applies u* only, attitude-only closes only the phi loop")
    g.add_argument("--schedule", default="scheduled", choices=["scheduled", "constant"], help="theta gain schedule")
    g.add_argument("--rate", type=float, default=scenario.CONTROL_RATE_HZ, metavar="HZ", help="control rate [Hz]")
    g.add_argument("--approach", default="chapter", choices=sorted(APPROACHES), metavar="NAME",
                   help=f"guidance and control: {', '.join(sorted(APPROACHES))} (docs/approach.md; tether-aware and "
                        "free-flyer close the loop through the line-force estimator, tether-aware-loadcell reads a "
                        "perfect load cell at C, an idealization). Not chapter: its own guidance to t_f = --tf "
                        "(default 230 s) plus a 20 s capture hold, no chapter plan; tether-aware-loadcell flies the core loop only")
    g = p.add_argument_group("plan")
    g.add_argument("--plan", type=Path, default=None, help="use this saved plan (tsr-plan --out) instead of planning")
    g.add_argument("--tf", type=float, default=None, metavar="S",
                   help="fixed final time for the plan [s] (default: the planner's)")
    g.add_argument("--cost", default="energy", choices=["energy", "fuel"],
                   help="plan objective: energy (the chapter's int 1/2 sum F^2 dt) or fuel (int sum |F| dt; "
                        "a fuel plan takes 0.5-2 min)")
    g.add_argument("--min-tension", type=float, default=None, metavar="N",
                   help="plan with tether tension >= this at every node [N] (default: unconstrained, as the chapter)")
    g = p.add_argument_group("replanning (receding horizon; docs/replanning.md)")
    g.add_argument("--replan-period", type=float, default=0.0, metavar="S",
                   help="the planner replans every S s of simulated time from the measured state to the same capture "
                        "time (default: 0, plan once)")
    g.add_argument("--replan-latency", type=float, default=0.0, metavar="S",
                   help="a replan triggered at t applies from t + S (the compute delay; 0 <= S < --replan-period)")
    g.add_argument("--replan-min-horizon", type=float, default=Replanning.min_horizon_s, metavar="S",
                   help="replanning ends at the first replan whose remaining horizon t_f - (t + latency) is below S")
    g.add_argument("--replan-wait", type=float, default=Replanning.wait_s, metavar="S",
                   help="wall time the controller defers its answer at a version's start waiting for it, then "
                        "keeps the current one (late replan)")
    g = p.add_argument_group("runner")
    g.add_argument("--processes", action="store_true", help="one OS process per node (ros2 run executables)")
    g.add_argument("--timeout", type=float, default=RunnerOptions.timeout_s, metavar="S",
                   help="wall-time limit of the whole run [s]")
    g.add_argument("--graph-check", type=float, default=GRAPH_CHECK_S, metavar="S",
                   help="wall time to look for TSR nodes already running on the domain before starting (0: skip) [s]")
    g.add_argument("--vis-period", type=float, default=RunnerOptions.visualization_period_s, metavar="S",
                   help="simulated time between robot pose / tether marker messages (0: every period) [s]")
    g.add_argument("--hold-command-after", type=float, default=None, metavar="S",
                   help="fault injection: when no command arrives within S s of wall time the plant steps with the "
                        "last one held (then thrusters off) instead of failing the run; the result then depends on "
                        "the machine's load. Off by default: the plant waits for every command and a wait over "
                        "120 s fails the run as stalled")
    g = p.add_argument_group("verdict")
    g.add_argument("--capture-tolerance", type=float, default=RunSpec.capture_tolerance_m, metavar="M",
                   help="a completed run is captured when C ends within M of the capture point [m]")
    g.add_argument("--require-capture", action="store_true",
                   help="exit 3 when the run completed but did not capture")
    g = p.add_argument_group("output")
    g.add_argument("--bag", type=Path, default=None, help="record the run to this MCAP file")
    g.add_argument("--bag-topics", nargs="+", default=None, metavar="TOPIC",
                   help="topics to record (default: all TSR topics; 'all': every topic on the graph)")
    g.add_argument("--foxglove", type=int, nargs="?", const=8765, default=None, metavar="PORT",
                   help="serve the run live over the Foxglove WebSocket protocol on 127.0.0.1:PORT (default port "
                        "8765; 0: any free port); layout: docs/foxglove/tsr_layout.json")
    g.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    g.add_argument("--quiet", action="store_true", help="no progress lines on stderr, child nodes' stderr discarded")
    return p


def parse_assignments(items: list[str], option: str) -> dict:
    """NAME=VALUE pairs, values in YAML syntax (numbers, true/false, [lists], strings)."""
    import yaml

    out = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or not name.strip():
            raise UsageError(f"{option} {item!r}: expected NAME=VALUE")
        try:
            value = yaml.safe_load(text) if text.strip() else ""
        except yaml.YAMLError as exc:
            raise UsageError(f"{option} {item!r}: value is not valid YAML ({str(exc).splitlines()[0]})") from None
        value = _numbers(value)
        if any(isinstance(v, float) and not math.isfinite(v) for v in (value if isinstance(value, list) else [value])):
            raise UsageError(f"{option} {item!r}: value must be finite")
        out[name.strip()] = value
    return out


def _numbers(value):
    """YAML 1.1 reads 2e-5 (no dot) as a string: take such strings as the floats they spell."""
    if isinstance(value, list):
        items = [_numbers(v) for v in value]
        if any(isinstance(v, float) for v in items):  # [0.5, 0] is a double array, not a mixed one
            items = [float(v) if isinstance(v, int) and not isinstance(v, bool) else v for v in items]
        return items
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return value
    return value


def spec_from_args(args) -> RunSpec:
    """The RunSpec of parsed tsr-sil arguments; UsageError naming the option and the reason."""
    fields = RunSpec.fields_of_plant_values(parse_assignments(args.plant_param, "--plant-param"))
    if args.beads is not None:
        fields["beads"] = args.beads
    if getattr(args, "plan", None) is not None:
        _check_plan(args.plan)
    try:
        return RunSpec(
            scenario=args.scenario, deviation=bool(args.deviation), deviation_length_m=args.deviation_length,
            deviation_angle_deg=args.deviation_angle, plan_model=args.model, plant_model=args.plant_model,
            params=parse_assignments(args.param, "--param"),
            controller_params=parse_assignments(args.controller_param, "--controller-param"),
            planner_params=parse_assignments(args.planner_param, "--planner-param"),
            controller=args.controller, schedule=args.schedule, rate_hz=args.rate, cost=args.cost, tf_s=args.tf,
            min_tension_N=args.min_tension,
            replanning=Replanning(period_s=args.replan_period, latency_s=args.replan_latency,
                                  min_horizon_s=args.replan_min_horizon, wait_s=args.replan_wait),
            plan_file=None if args.plan is None else str(args.plan),
            capture_tolerance_m=args.capture_tolerance, approach=getattr(args, "approach", "chapter"), **fields)
    except SpecError as exc:
        raise _usage(exc) from None


def _usage(exc: SpecError) -> UsageError:
    option = FIELD_OPTIONS.get(exc.field, exc.field)
    return UsageError(f"{option}: {exc.reason}")


def options_from_args(args) -> RunnerOptions:
    """The RunnerOptions of parsed tsr-sil arguments; UsageError naming the option."""
    if args.bag is not None:
        check_writable(args.bag, "--bag")
        from tsr_msgs_py import cli_checks
        try:  # a real write probe: permission bits say nothing under /proc or on a read-only mount
            cli_checks.check_out_file(args.bag, "--bag")
        except cli_checks.UsageError as exc:
            raise UsageError(str(exc)) from None
    if args.bag_topics:
        from tsr_msgs_py import topics  # (imports rclpy's QoS: tsr-sil's recorder is ROS anyway)
        unknown = [t for t in args.bag_topics if t not in topics.TOPIC_TYPES and t != "all"]
        if unknown:
            raise UsageError(f"--bag-topics {' '.join(unknown)}: not a topic of the TSR graph (known: "
                             f"{', '.join(sorted(topics.TOPIC_TYPES))}, or all)")
    try:
        return RunnerOptions(processes=bool(args.processes), bag=None if args.bag is None else str(args.bag),
                             bag_topics=args.bag_topics, quiet=bool(args.quiet), timeout_s=args.timeout,
                             graph_check_s=args.graph_check, visualization_period_s=args.vis_period,
                             hold_command_after_s=args.hold_command_after, foxglove_port=args.foxglove)
    except SpecError as exc:
        raise _usage(exc) from None


def _check_plan(path: Path) -> None:
    from tsr_msgs_py.views import Trajectory
    if not path.is_file():
        raise UsageError(f"--plan {path}: no such file")
    try:
        Trajectory.load(path)
    except Exception as exc:
        raise UsageError(f"--plan {path}: not a readable trajectory ({exc})") from None


def check_writable(path: Path, option: str) -> None:
    path = Path(path)
    if path.is_dir():
        raise UsageError(f"{option} {path}: is a directory")
    parent = path.parent if str(path.parent) else Path(".")
    existing = parent
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise UsageError(f"{option} {path}: {existing} is not a directory")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise UsageError(f"{option} {path}: directory {existing} is not writable")
    if path.exists() and not os.access(path, os.W_OK):
        raise UsageError(f"{option} {path}: file is not writable")


def validate(args) -> tuple[RunSpec, RunnerOptions]:
    """Refuse bad options before any work starts (UsageError naming the option); the run's spec and options."""
    spec = spec_from_args(args)
    options = options_from_args(args)
    from .approaches import APPROACHES, node_approach
    if node_approach(spec.approach) is None and (options.processes or options.bag is not None):
        graph = ", ".join(name for name in APPROACHES if node_approach(name) == name)
        raise UsageError(f"--approach {spec.approach}: the core loop only, not the ROS graph (--processes, --bag): "
                         f"the controller node runs {graph} (a variant's settings or a perfect load cell at C are "
                         "not node parameters); without those options tsr-sil flies it on the core loop")
    return spec, options
