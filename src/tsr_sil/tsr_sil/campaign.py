"""`tsr-campaign`: Monte Carlo dispersion campaigns on the fast core loop, run on Dask.

    tsr-campaign run FILE.yaml [--runs N] [--workers N] [--scheduler ADDR] [--out DIR] [--resume] [--json]
    tsr-campaign replay RUN_ID [--out DIR | --campaign FILE.yaml] --bag run.mcap [--json]
    tsr-campaign report results.parquet [--out DIR] [--tolerance M] [--json]
    tsr-campaign FILE.yaml ...        (the same as `run FILE.yaml ...`)

A campaign file (YAML, schema in docs/campaign.md) names the scenario, the plant model, the controller, N
runs, a master seed and the dispersions. Run i draws its values from numpy SeedSequence(master seed,
spawn_key=(i,)) (one stream per dispersion name), so any run can be replayed alone. Planning is done once
in the client on the nominal configuration (the planner never sees the dispersions) and the plan is
broadcast to the workers. Results: one Parquet row per run in DIR/results.parquet/ (a directory of parts
written as runs finish; a killed campaign loses only the runs in flight; --resume skips finished run ids).
Exit status: 0 done, 1 runs outstanding (infrastructure lost: continue with --resume) or planning failed,
2 bad input (one-line reason, nothing written), 130 interrupted (finished runs kept).

The modules: campaign_dispersions (quantities, distributions, draws), campaign_file (the YAML file),
campaign_runs (a row to a run: loop_config, plan_spec, replay_argv, run_one), campaign_store (journal and
Parquet), campaign_exec (Dask), campaign_report / campaign_figures (statistics, figures); this one is the CLI.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from tsr_msgs_py.cli_checks import OneLineParser, number  # errors: one stderr line, exit 2

# the names other code and tests use, re-exported from the modules that own them
from .campaign_dispersions import QUANTITIES, CampaignError, Dispersion, parse_dispersion, run_seed, sample_run  # noqa: F401
from .campaign_exec import execute  # noqa: F401
from .campaign_file import MAX_RUNS, Campaign  # noqa: F401
from .campaign_progress import MIN_RUNS_TO_STOP
from .campaign_runs import (_format_param, campaign_plan, code_version, plan_file_name, plan_hash, load_campaign, loop_config, parse_campaign, plan_spec, replay,  # noqa: F401
                            replay_argv, run_one, sil_has_plant_param)
from .campaign_store import (METRIC_COLUMNS, NONIDENTITY_COLUMNS, RESULTS_DIR, ResultStore, arrow_schema,  # noqa: F401
                             read_results, read_trace)

DEFAULT_OUT_ROOT = Path("build/campaign")
SUBCOMMANDS = ("run", "replay", "report")


def _run_ids(text: str) -> list[int]:
    """--ids 3,17,855 (and ranges 10-19)."""
    ids: list[int] = []
    for part in text.split(","):
        part = part.strip()
        lo, sep, hi = part.partition("-")
        try:
            a = int(lo)
            b = int(hi) if sep else a
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r}: expected run ids like 3,17,855 or 10-19") from None
        if a < 0 or b < a or b - a > MAX_RUNS:
            raise argparse.ArgumentTypeError(f"{part!r}: run ids are >= 0, ranges low-high")
        ids.extend(range(a, b + 1))
        if len(ids) > MAX_RUNS:
            raise argparse.ArgumentTypeError(f"more than {MAX_RUNS:.0e} run ids")
    return sorted(set(ids))


def _add_run_arguments(p) -> None:
    p.add_argument("file", type=Path, help="campaign file (YAML)")
    g = p.add_argument_group("what to fly")
    g.add_argument("--runs", type=number(int, 1, MAX_RUNS), default=None,
                   help=f"number of runs (overrides the file; at most {MAX_RUNS:.0e})")
    g.add_argument("--ids", type=_run_ids, default=None, metavar="3,17,855",
                   help="fly only these run ids (ranges: 10-19); their rows go to --out as any other")
    g.add_argument("--resume", action="store_true", help="continue the campaign in --out, skipping finished run ids")
    g.add_argument("--retry-failed", action="store_true",
                   help="with the campaign in --out: fly again the runs whose row is 'failed' (implies --resume)")
    g.add_argument("--stop-when-ci", type=number(float, 0.0, 1.0, lo_open=True), default=None, metavar="W",
                   help="stop once the Wilson 95 %% interval of the capture rate (over the finished prefix of "
                        f"run ids, >= {MIN_RUNS_TO_STOP} runs) is narrower than W (a fraction: 0.02 = 2 points)")
    g = p.add_argument_group("where")
    g.add_argument("--workers", type=number(int, 0, 1024), default=None,
                   help="embedded LocalCluster worker processes (default: one per core; 0: in this process)")
    g.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler, tcp://HOST:PORT")
    g.add_argument("--no-dashboard", action="store_true", help="no Dask dashboard for the embedded cluster")
    g.add_argument("--out", type=Path, default=None, help=f"output directory (default {DEFAULT_OUT_ROOT}/NAME)")
    g = p.add_argument_group("output")
    g.add_argument("--json", action="store_true", help="print one JSON summary on stdout (progress stays on stderr)")
    g.add_argument("--quiet", action="store_true", help="no progress lines")
    g.add_argument("--save-traces", type=number(int, 1, 100000), nargs="?", const=10, default=0, metavar="EVERY",
                   help="store each run's time series (states, commands, applied inputs, tension; float32) in "
                        "DIR/traces.parquet, every EVERY-th control period (default 10: 1 s at 10 Hz)")


def _add_replay_arguments(p) -> None:
    p.add_argument("run_id", type=int)
    p.add_argument("--out", type=Path, default=None, help="the campaign's output directory (holds campaign.yaml)")
    p.add_argument("--campaign", type=Path, default=None, help="the campaign file (instead of --out)")
    p.add_argument("--bag", type=Path, default=None, help="record the replay to this MCAP file")
    p.add_argument("--json", action="store_true", help="tsr-sil --json summary")
    p.add_argument("--print-argv", action="store_true", help="only print the tsr-sil arguments")


def build_parser() -> argparse.ArgumentParser:
    from . import campaign_report

    p = OneLineParser(prog="tsr-campaign", description=__doc__.splitlines()[0],
                      formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__.split("\n\n", 2)[2])
    sub = p.add_subparsers(dest="command", metavar="{run,replay,report}", parser_class=OneLineParser)
    sub.required = True
    _add_run_arguments(sub.add_parser("run", help="fly a campaign (Monte Carlo on the core loop)"))
    _add_replay_arguments(sub.add_parser("replay", help="re-fly one run through the ROS lockstep SIL (tsr-sil)"))
    campaign_report.add_arguments(sub.add_parser("report", help="statistics and figures of a campaign's results"))
    return p


def _fail(msg: str) -> int:
    print(f"tsr-campaign: {msg}", file=sys.stderr)
    return 2


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] not in SUBCOMMANDS and not argv[0].startswith("-"):
        argv.insert(0, "run")  # `tsr-campaign FILE.yaml ...`
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # --help, or a bad argument (one line already printed): the exit status
        return exc.code if isinstance(exc.code, int) else 2
    if args.command == "report":
        from . import campaign_report
        return campaign_report.command(args)
    if args.command == "replay":
        return _replay_command(args)
    return _run_command(args)


def _run_command(args) -> int:
    try:
        workers = (os.cpu_count() or 1) if args.workers is None else args.workers
        c = load_campaign(args.file, args.runs)
        if args.ids is not None and args.ids[-1] >= c.runs:
            raise CampaignError(f"--ids: run id {args.ids[-1]} outside 0..{c.runs - 1}")
        out = args.out or DEFAULT_OUT_ROOT / c.name
        resume = args.resume or args.retry_failed or (args.ids is not None and (out / "campaign.json").exists())
        summary = execute(c, out, workers=workers, scheduler=args.scheduler, resume=resume, quiet=args.quiet,
                          retry_failed=args.retry_failed, ids=args.ids, stop_when_ci=args.stop_when_ci,
                          dashboard=not args.no_dashboard, trace_every=args.save_traces)
    except CampaignError as exc:
        return _fail(str(exc))
    except RuntimeError as exc:  # planning failed: nothing to fly
        print(f"tsr-campaign: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1
    s = summary
    e = s["estimate"]
    if args.json:
        print(json.dumps(s, default=str))
    else:
        print(f"campaign {s['campaign']}: {s['ran']} runs in {s['wall_s']:.1f} s (set-up {s['setup_wall_s']:.1f} s, "
              f"runs {s['runs_per_s'] or 0:.2f}/s on {s['workers']}), {s['skipped_finished']} already finished; "
              f"{e['captured']} captured, {e['missed']} missed, {e['failed']} failed; status {s['status_counts']}; "
              f"results in {s['results']}" + (" (interrupted)" if s["interrupted"] else ""))
    if s["stopped_by_ci"]:
        lo, hi = e["prefix_wilson95"]
        print(f"tsr-campaign: stopped: the capture rate's Wilson 95 % interval over runs 0..{e['prefix_runs'] - 1} "
              f"is {lo * 100:.2f}-{hi * 100:.2f} % (narrower than {args.stop_when_ci * 100:g} points); "
              f"{s['outstanding']} runs not flown (--resume flies them)", file=sys.stderr)
    elif s["outstanding"] and not s["interrupted"]:
        print(f"tsr-campaign: {s['outstanding']} run(s) outstanding (infrastructure: "
              f"{s['outstanding_reason'] or 'tasks lost'}): none written as a result; continue with --resume",
              file=sys.stderr)
        return 1
    return 130 if s["interrupted"] else 0


def _replay_command(args) -> int:
    from tsr_msgs_py.cli_checks import UsageError, check_out_file

    try:
        if args.bag is not None:
            try:
                check_out_file(args.bag, "--bag")
            except UsageError as exc:
                raise CampaignError(str(exc)) from None
        if args.campaign is not None:
            c = load_campaign(args.campaign)
            out = args.out or DEFAULT_OUT_ROOT / c.name
        else:
            out = args.out
            if out is None:
                raise CampaignError("replay needs --out DIR (a campaign's output directory) or --campaign FILE.yaml")
            if not (out / "campaign.yaml").is_file():
                raise CampaignError(f"{out}: no campaign.yaml (not a campaign output directory)")
            try:
                meta = json.loads((out / "campaign.json").read_text())
                runs = meta.get("runs_given", meta["runs"])
            except OSError as exc:
                raise CampaignError(f"{out}/campaign.json: cannot read it ({exc.strerror or exc})") from None
            except (ValueError, TypeError, KeyError):
                raise CampaignError(f"{out}/campaign.json: not a campaign record (corrupt)") from None
            if isinstance(runs, bool) or not isinstance(runs, int):
                raise CampaignError(f"{out}/campaign.json: runs={str(runs)[:20]!r} is not a number of runs")
            plan = meta.get("plan")
            c = load_campaign(out / "campaign.yaml", runs,
                              pinned_plan=out / "plans" / plan if isinstance(plan, str) and meta.get("pinned_plan")
                              else None)
        if not 0 <= args.run_id < c.runs:
            raise CampaignError(f"run id {args.run_id} outside 0..{c.runs - 1}")
        if args.print_argv:
            print(json.dumps(replay_argv(c, args.run_id, out / "plans" / plan_file_name(c), args.bag, args.json)))
            return 0
        return replay(c, out, args.run_id, args.bag, args.json)
    except CampaignError as exc:
        return _fail(str(exc))


if __name__ == "__main__":
    sys.exit(main())
