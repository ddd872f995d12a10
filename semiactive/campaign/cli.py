"""``semiactive sim campaign plan|run|report`` (and the hook for the lead's ``sim front``).

Registered into the ``sim`` subcommands by :func:`extend` (called from the top-level
``semiactive/cli.py``, so hil_sim never imports this layer). Only argparse-level imports here:
Dask, pyarrow and matplotlib load inside the handlers, so building the parser (which
``semiactive run`` does) never imports them.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import os
import sys
from pathlib import Path
from typing import Any

from semiactive.cli_args import count
from semiactive.errors import UserError

FRONT_CLI = "semiactive.campaign.front_cli"
"""The lead's ``sim front`` module: ``add_front_command(sim_sub)`` is called when it exists."""


def extend(sim_sub: Any) -> None:
    """Add ``campaign`` (and ``front``, when its module exists) to the ``sim`` subcommands."""
    add_campaign_command(sim_sub)
    if importlib.util.find_spec(FRONT_CLI) is not None:
        importlib.import_module(FRONT_CLI).add_front_command(sim_sub)
    from semiactive.campaign.suite_cli import add_suite_command

    add_suite_command(sim_sub)


def add_campaign_command(sim_sub: Any) -> None:
    camp = sim_sub.add_parser(
        "campaign",
        help="evaluation campaigns: thousands of runs on Dask (local or a cluster), Parquet out",
        description="Expand a campaign file (axes of scenario, vehicle, damper, controller, "
        "seed and perturbation; or the passive front) into runs, run each as a pure task on "
        "Dask distributed, stream one row per run into a Parquet table, and report on it. "
        "docs/campaign.md has the file format and the table's columns.",
    )
    sub = camp.add_subparsers(dest="campaign_command", metavar="ACTION", required=True)

    p = sub.add_parser("plan", help="run count and CPU-time estimate of a campaign file")
    p.add_argument("file", type=Path, help="campaign YAML file")
    p.add_argument(
        "--workers",
        type=count,
        default=None,
        metavar="N",
        help="worker processes for the wall-time estimate (default: this machine's cores)",
    )
    p.add_argument("--json", action="store_true", help="print JSON for scripts")
    p.set_defaults(handler=_cmd_plan)

    r = sub.add_parser(
        "run",
        help="run a campaign (resumes: runs already in --out are skipped)",
        description="Run every run of FILE not yet in DIR on a Dask LocalCluster (N worker "
        "processes of one thread, started and closed here) or on the cluster of --scheduler. "
        "Rows are written to DIR as they end; Ctrl-C or a crash loses only the runs in flight, "
        "and running the same command again resumes.",
    )
    r.add_argument("file", type=Path, help="campaign YAML file")
    r.add_argument("--out", type=Path, required=True, metavar="DIR", help="results directory")
    r.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="a running Dask scheduler (tcp://host:8786), whose workers have this package "
        "at the same version; default: a local cluster",
    )
    r.add_argument(
        "--workers",
        type=count,
        default=None,
        metavar="N",
        help="local cluster worker processes (default: the machine's cores; not with --scheduler)",
    )
    r.add_argument(
        "--retry-failed",
        action="store_true",
        help="run again the runs whose row in DIR is failed (default: skip every stored key)",
    )
    r.add_argument("--json", action="store_true", help="print a JSON summary (no progress bar)")
    r.set_defaults(handler=_cmd_run)

    rep = sub.add_parser(
        "report",
        help="grouped means and spreads, plots, and the front analysis of front jobs",
    )
    rep.add_argument("dir", type=Path, metavar="DIR", help="results directory of a campaign")
    rep.add_argument(
        "--out", type=Path, default=None, metavar="PLOTDIR", help="write PNG plots here"
    )
    rep.add_argument(
        "--metric",
        action="append",
        default=None,
        metavar="NAME",
        help="metric column to tabulate (repeatable; default accel_wk_rms, accel_rms, "
        "tire_force_rms, and end_stop_time when present)",
    )
    rep.add_argument("--json", action="store_true", help="print JSON for scripts")
    rep.set_defaults(handler=_cmd_report)


def _progress_enabled(args: argparse.Namespace) -> bool:
    return not args.json and sys.stderr.isatty()


def _cmd_plan(args: argparse.Namespace) -> int:
    from semiactive.campaign.plan import format_plan, plan
    from semiactive.campaign.spec_file import load_campaign

    p = plan(load_campaign(args.file))
    workers = args.workers or os.cpu_count() or 1
    if args.json:
        data = p.as_dict()
        data["workers"] = workers
        data["wall_s"] = p.cpu_s / workers
        print(json.dumps(data, indent=2))
    else:
        print(format_plan(p, workers))
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from semiactive.campaign.spec_file import load_campaign

    if args.scheduler is not None and args.workers is not None:
        raise UserError("--workers is for the local cluster; a --scheduler has its own workers")
    if args.out.exists() and not args.out.is_dir():
        raise UserError(f"{args.out}: exists and is not a directory")
    campaign = load_campaign(args.file)  # every error before anything is written
    total = campaign.count()

    from semiactive.campaign.engine import open_client, stream_runs

    summary = None
    try:
        with open_client(workers=args.workers, scheduler=args.scheduler) as client:
            summary = stream_runs(
                campaign.runs(),
                args.out,
                client=client,
                total=total,
                progress=_progress_enabled(args),
                retry_failed=args.retry_failed,
            )
    except KeyboardInterrupt:
        print(
            f"semiactive: interrupted: the runs that ended are in {args.out}; run the same "
            "command again to resume",
            file=sys.stderr,
        )
        return 130
    data = summary.as_dict()
    data["campaign"] = campaign.name
    if args.json:
        print(json.dumps(data, indent=2))
    else:
        print(
            f"campaign {campaign.name}: {summary.total} runs, {summary.ran} ran "
            f"({summary.ok} ok, {summary.failed} failed), {summary.skipped} already in "
            f"{args.out}; {summary.wall_s:.1f} s wall, {summary.cpu_s:.1f} s CPU on "
            f"{summary.workers} workers"
        )
        for e in summary.errors:
            print(f"  failed: {e}")
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from semiactive.campaign.report import build_report, format_report, report_json

    rep = build_report(args.dir, metrics=args.metric, plot_dir=args.out)
    if args.json:
        print(json.dumps(report_json(rep), indent=2))
    else:
        print(format_report(rep))
    return 0
