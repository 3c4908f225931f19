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

from tsr_msgs_py.cli_checks import OneLineParser  # errors: one stderr line, exit 2

# the names other code and tests use, re-exported from the modules that own them
from .campaign_dispersions import QUANTITIES, CampaignError, Dispersion, parse_dispersion, run_seed, sample_run  # noqa: F401
from .campaign_exec import execute  # noqa: F401
from .campaign_file import Campaign  # noqa: F401
from .campaign_runs import (_format_param, load_campaign, loop_config, parse_campaign, plan_spec, replay,  # noqa: F401
                            replay_argv, run_one, sil_has_plant_param)
from .campaign_store import (METRIC_COLUMNS, NONIDENTITY_COLUMNS, RESULTS_DIR, ResultStore, arrow_schema,  # noqa: F401
                             read_results)

DEFAULT_OUT_ROOT = Path("build/campaign")
SUBCOMMANDS = ("run", "replay", "report")


def _add_run_arguments(p) -> None:
    p.add_argument("file", type=Path, help="campaign file (YAML)")
    p.add_argument("--runs", type=int, default=None, help="number of runs (overrides the file)")
    p.add_argument("--workers", type=int, default=None,
                   help="embedded LocalCluster worker processes (default: one per core; 0: in this process)")
    p.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler, tcp://HOST:PORT")
    p.add_argument("--out", type=Path, default=None, help=f"output directory (default {DEFAULT_OUT_ROOT}/NAME)")
    p.add_argument("--resume", action="store_true", help="continue the campaign in --out, skipping finished run ids")
    p.add_argument("--json", action="store_true", help="print one JSON summary on stdout (progress stays on stderr)")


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
    args = build_parser().parse_args(argv)
    if args.command == "report":
        from . import campaign_report
        return campaign_report.command(args)
    if args.command == "replay":
        return _replay_command(args)
    return _run_command(args)


def _run_command(args) -> int:
    try:
        if args.runs is not None and args.runs < 1:
            raise CampaignError(f"--runs {args.runs}: N must be >= 1")
        workers = (os.cpu_count() or 1) if args.workers is None else args.workers
        if workers < 0:
            raise CampaignError(f"--workers {workers} must be >= 0")
        c = load_campaign(args.file, args.runs)
        out = args.out or DEFAULT_OUT_ROOT / c.name
        summary = execute(c, out, workers=workers, scheduler=args.scheduler, resume=args.resume, quiet=args.json)
    except CampaignError as exc:
        return _fail(str(exc))
    except RuntimeError as exc:  # planning failed: nothing to fly
        print(f"tsr-campaign: {exc}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(summary))
    else:
        s = summary
        print(f"campaign {s['campaign']}: {s['ran']} runs in {s['wall_s']:.1f} s (set-up {s['setup_wall_s']:.1f} s, "
              f"runs {s['runs_per_s'] or 0:.1f}/s on {s['workers']}), {s['skipped_finished']} already finished; "
              f"status {s['status_counts']}; "
              f"results in {s['results']}" + (" (interrupted)" if s["interrupted"] else ""))
    return 130 if summary["interrupted"] else 0


def _replay_command(args) -> int:
    try:
        if args.campaign is not None:
            c = load_campaign(args.campaign)
            out = args.out or DEFAULT_OUT_ROOT / c.name
        else:
            out = args.out
            if out is None:
                raise CampaignError("replay needs --out DIR (a campaign's output directory) or --campaign FILE.yaml")
            if not (out / "campaign.yaml").exists():
                raise CampaignError(f"{out}: no campaign.yaml (not a campaign output directory)")
            meta = json.loads((out / "campaign.json").read_text())
            c = load_campaign(out / "campaign.yaml", meta.get("runs"))
        if args.print_argv:
            key = plan_spec(c).key()
            print(json.dumps(replay_argv(c, args.run_id, out / "plans" / f"plan-{key}.npz", args.bag, args.json)))
            return 0
        return replay(c, out, args.run_id, args.bag, args.json)
    except CampaignError as exc:
        return _fail(str(exc))


if __name__ == "__main__":
    sys.exit(main())
