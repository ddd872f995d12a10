"""``semiactive hil``: the daemon driving the simulated vehicle over a CAN bus (run, demo)."""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path
from typing import Any

from semiactive.atomic import write_text_atomic
from semiactive.cli_args import output_dir, positive_float
from semiactive.errors import UserError

_RUN_DESCRIPTION = """\
Hardware-in-the-loop run of one scenario: start the simulated vehicle node and the controller
daemon on one bus, drive the scenario, stop both, read the daemon's MCAP log back and print the
comfort/handling table (as `semiactive sim compare`, one run per controller in turn), the mode
transitions, the frames the daemon rejected by reason and the node's fault counters.

Buses: `virtual` runs both in this process on python-can's virtual bus (works everywhere);
`socketcan:vcan0` runs `semiactive run` and `semiactive sim node` as two processes, exactly as
you would by hand. --lockstep makes the node send SYNC each period and wait for the daemon's
command of that cycle (deterministic, as fast as the CPUs allow); without it both run on their
own real-time clocks at controller.rate_hz.
"""

_RUN_EPILOG = """\
examples:
  semiactive hil run --scenario bump --lockstep
  semiactive hil run --scenario rough --lockstep --controllers passive,adaptive --offline-check
  semiactive hil run --scenario scenarios/faults/dropout.yaml --controllers adaptive --lockstep
  semiactive hil run --scenario bump --bus socketcan:vcan0 --lockstep --out hil-out
"""

_DEMO_DESCRIPTION = """\
The newcomer's tour: the controller daemon drives the simulated vehicle over a CAN bus (vcan0
if this machine has it, else python-can's virtual bus) through the rough-road (ISO 8608 class A
then C) and speed-bump scenarios of the thesis, once with the passive damper (2 A) and once
with the shipped controller, in lockstep. Prints the comfort/handling tables against passive,
then each run's distance to the passive front of that road (every constant current 0-4.2 A
and linear emulation 500-8000 N s/m, simulated offline on the same road: the best passive
setting a user could pick, beside the 2 A column), and leaves the MCAP logs and PNG plots in
--out, saying how to open them.
"""


def register(sub: Any) -> None:
    """Add ``hil run`` and ``hil demo`` to the top-level parser."""
    hil = sub.add_parser(
        "hil",
        help="HIL: the daemon and the simulated vehicle on one CAN bus (run, demo)",
        description="Run the controller daemon against the simulated vehicle node over CAN.",
    )
    hil_sub = hil.add_subparsers(dest="hil_command", metavar="ACTION", required=True)

    run = hil_sub.add_parser(
        "run",
        help="one scenario, each controller in turn: metrics, transitions, fault counters",
        description=_RUN_DESCRIPTION,
        epilog=_RUN_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    run.add_argument(
        "--scenario",
        required=True,
        metavar="NAME|FILE",
        help="rough, bump, another name in scenarios/, or a scenario YAML file "
        "(e.g. scenarios/faults/dropout.yaml)",
    )
    _common(run)
    run.add_argument(
        "--controllers",
        default="passive,skyhook,groundhook,adaptive",
        metavar="LIST",
        help="comma-separated controller kinds, one run each (default "
        "passive,skyhook,groundhook,adaptive; the table needs passive)",
    )
    run.add_argument(
        "--duration", type=positive_float, metavar="SECONDS", help="only the first SECONDS of it"
    )
    run.add_argument(
        "--offline-check",
        action="store_true",
        help="also run the offline simulation of the same scenario and print the %% difference",
    )
    run.add_argument(
        "--out",
        type=Path,
        default=Path("hil-out"),
        metavar="DIR",
        help="MCAP logs (DIR/<scenario>/<controller>/) and plots (default ./hil-out)",
    )
    run.add_argument("--no-plots", action="store_true", help="do not write PNG plots")
    run.add_argument("--json", action="store_true", help="print JSON for scripts")
    run.set_defaults(handler=_cmd_run)

    demo = hil_sub.add_parser(
        "demo",
        help="rough road and bump, passive vs adaptive over CAN: tables, logs and plots",
        description=_DEMO_DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    demo.add_argument(
        "--out",
        type=Path,
        default=Path("demo-out"),
        metavar="DIR",
        help="where the logs and plots go (default ./demo-out)",
    )
    demo.add_argument(
        "--bus",
        default="auto",
        metavar="auto|virtual|socketcan:CH",
        help="auto (default): socketcan:vcan0 if it works here, else virtual",
    )
    demo.add_argument(
        "--controllers",
        default="passive,clipped_optimal",
        metavar="LIST",
        help="default passive,clipped_optimal (2 A and the shipped default law); "
        "passive,skyhook,groundhook,adaptive for the thesis set",
    )
    demo.add_argument("--config", default=None, metavar="FILE", help="default config/sts.yaml")
    demo.add_argument(
        "--no-front",
        action="store_true",
        help="skip the distances to the passive front of each road (58 offline runs per road: "
        "every constant current 0-4.2 A and linear emulation 500-8000 N s/m)",
    )
    demo.set_defaults(handler=_cmd_demo)


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--config",
        default=None,
        metavar="FILE",
        help="vehicle/controller config (default: the shipped config/sts.yaml)",
    )
    p.add_argument(
        "--bus",
        default="virtual",
        metavar="virtual|socketcan:CH",
        help="virtual (default: one process) or socketcan:vcan0 (two processes)",
    )
    p.add_argument(
        "--lockstep",
        action="store_true",
        help="node sends SYNC, daemon answers each cycle (deterministic); default real time",
    )


def _check_bus(bus: str) -> str:
    if bus == "virtual":
        return bus
    interface, sep, channel = bus.partition(":")
    if interface != "socketcan" or not sep or not channel:
        raise UserError(
            f"--bus {bus!r}: expected virtual or socketcan:CHANNEL (e.g. socketcan:vcan0)"
        )
    from semiactive.hil.vcan import socketcan_status

    status = socketcan_status(channel)
    if not status.ok:
        raise UserError(f"--bus {bus}: {status.reason}; use --bus virtual")
    return bus


def _progress(enabled: bool) -> Any:
    if not enabled:
        return None
    last = [0.0]

    def show(text: str) -> None:
        now = time.monotonic()
        if now - last[0] >= 2.0 or "done" in text or "starting" in text:
            last[0] = now
            print(f"  {text}", file=sys.stderr, flush=True)

    return show


def _quiet_logging() -> None:
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    # the daemon logs every mode change at WARNING; the report lists them afterwards
    logging.getLogger("semiactive.daemon").setLevel(logging.ERROR)


def _cmd_run(args: argparse.Namespace) -> int:
    from semiactive.config import builtin_config_path, load_config
    from semiactive.hil.session import check_controllers, run_scenario
    from semiactive.hil_sim.node_cli import shortened
    from semiactive.hil_sim.scenario import load_scenario, resolve_scenario_path

    _quiet_logging()
    bus = _check_bus(args.bus)
    cfg = load_config(args.config or builtin_config_path())
    path = resolve_scenario_path(args.scenario)
    scenario = shortened(load_scenario(path), args.duration)
    controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    check_controllers(cfg, controllers)  # every input checked before anything is created
    output_dir(args.out)
    if not args.json:
        print(
            f"hil run: {scenario.name} ({scenario.total_duration:g} s, {scenario.vehicle} car, "
            f"{len(scenario.faults)} faults) x {', '.join(controllers)} on {bus}"
            + (" in lockstep" if args.lockstep else " in real time"),
            file=sys.stderr,
        )
    cmp = run_scenario(
        cfg,
        scenario,
        path,
        args.out,
        bus=bus,
        lockstep=args.lockstep,
        controllers=controllers,
        duration=args.duration,
        offline=args.offline_check,
        plots=not args.no_plots,
        progress=_progress(not args.json),
    )
    if args.json:
        print(json.dumps(cmp.as_json(), indent=2))
    else:
        print(cmp.format())
    return _coverage_status(cmp, scenario.total_duration)


def _coverage_status(cmp: Any, total_s: float) -> int:
    """Exit 1 (and say so) when a log does not cover the scenario: its figures are not the
    run's (issue 25 item 7)."""
    short = cmp.short_logs()
    if not short:
        return 0
    parts = ", ".join(f"{n} {s:.1f} s" for n, s in short.items())
    print(
        f"semiactive hil: the daemon's log does not cover the {total_s:g} s scenario ({parts}; "
        "a full log disk?): the figures are of that part only",
        file=sys.stderr,
    )
    return 1


def _cmd_demo(args: argparse.Namespace) -> int:
    from semiactive.config import builtin_config_path, load_config
    from semiactive.hil.session import check_controllers, run_scenario
    from semiactive.hil.vcan import socketcan_status
    from semiactive.hil_sim.compare import format_front_distances, front_report
    from semiactive.hil_sim.front import front_json
    from semiactive.hil_sim.scenario import load_scenario, resolve_scenario_path

    _quiet_logging()
    if args.bus == "auto":
        status = socketcan_status("vcan0")
        bus = "socketcan:vcan0" if status.ok else "virtual"
        why = (
            "vcan0 is up: the daemon and the vehicle node run as two processes on it"
            if status.ok
            else f"{status.reason}; using python-can's virtual bus in one process "
            "(create vcan0 to see two processes: sudo ip link add dev vcan0 type vcan && "
            "sudo ip link set up vcan0)"
        )
    else:
        bus = _check_bus(args.bus)
        why = f"bus {bus} as asked"
    cfg = load_config(args.config or builtin_config_path())
    controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    check_controllers(cfg, controllers)
    out: Path = output_dir(args.out)
    print(f"semiactive hil demo: {why}", file=sys.stderr)
    reports = []
    exit_status = 0
    t0 = time.monotonic()
    for name in ("rough", "bump"):
        path = resolve_scenario_path(name)
        scenario = load_scenario(path)
        print(
            f"\n== {name}: {scenario.description} ({scenario.total_duration:g} s simulated, "
            f"{', '.join(controllers)}, lockstep) ==",
            file=sys.stderr,
            flush=True,
        )
        cmp = run_scenario(
            cfg,
            scenario,
            path,
            out,
            bus=bus,
            lockstep=True,
            controllers=controllers,
            progress=_progress(True),
        )
        print(cmp.format())
        entry = cmp.as_json()
        view = cmp.comparison()
        if view is not None and not args.no_front:
            # the yardstick of issue 20: the best passive setting for this road, not only 2 A
            report = front_report(view, str(path), args.config, progress=sys.stderr.isatty())
            print(format_front_distances(report))
            entry["front"] = front_json([report])[0]
        print(flush=True)
        reports.append(entry)
        exit_status = max(exit_status, _coverage_status(cmp, scenario.total_duration))
    summary = out / "summary.json"
    write_text_atomic(summary, json.dumps(reports, indent=2))
    logs = sorted(out.glob("*/*/*.mcap"))
    print(f"Done in {time.monotonic() - t0:.0f} s. Everything is in {out.resolve()}/:")
    print(f"  PNG plots:  {', '.join(str(p) for p in sorted(out.glob('*.png')))}")
    print(f"  MCAP logs:  {len(logs)} files, {out}/<scenario>/<controller>/*.mcap")
    print(f"  figures:    {summary}")
    print("Open a log:")
    print("  Foxglove:   https://app.foxglove.dev -> Open local file -> pick a .mcap; plot")
    print("              /control/cycle fields (current, alpha, sprung_accel) and /events")
    if logs:
        example = logs[-1]
        print(f"  mcap CLI:   mcap info {example}   (github.com/foxglove/mcap releases)")
        print(f"              mcap cat --json --topics /events {example}")
    print(
        "  Python:     from semiactive.recording import read_cycles; next(read_cycles('FILE.mcap'))"
    )
    return exit_status
