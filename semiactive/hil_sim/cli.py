"""``semiactive sim``: the simulated vehicle and offline evaluation (semiactive.hil_sim).

Subcommands are added in :func:`add_sim_commands` (one place; later issues add theirs there,
e.g. ``sim node``). Heavy modules are imported inside the handlers.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from semiactive.errors import UserError

VEHICLES = ("quarter", "full")


def register(sub: Any) -> Any:
    """Add ``sim`` and its subcommands to the top-level parser; returns the ``sim``
    subparsers action, so that layers above (campaign) add theirs without hil_sim importing
    them."""
    sim = sub.add_parser(
        "sim",
        help="simulated vehicle: offline controller runs and comparisons",
        description="Simulate the car (quarter car of Eq 4.1-4.2 or 7-DOF full car) with the "
        "control core's controllers in the loop, on ISO 8608 roads and bumps (thesis 2.6, 4.5).",
    )
    sim_sub = sim.add_subparsers(dest="sim_command", metavar="ACTION", required=True)
    add_sim_commands(sim_sub)
    return sim_sub


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--scenario",
        required=True,
        metavar="NAME|FILE",
        help="rough (class A 20 s then C 20 s at 15 m/s), bump (6 cm x 1.5 m at 10 m/s), "
        "another name in scenarios/, or a scenario YAML file",
    )
    p.add_argument(
        "--vehicle",
        choices=VEHICLES,
        default=None,
        help="quarter car (one corner, IMU on its sprung mass) or full car (four corners, "
        "CoG IMU); default: the scenario's",
    )
    p.add_argument(
        "--config",
        default=None,
        metavar="FILE",
        help="vehicle/controller config (default: the shipped config/sts.yaml)",
    )
    p.add_argument(
        "--corner",
        default="fl",
        choices=("fl", "fr", "rl", "rr"),
        help="corner simulated by the quarter car / reported for the full car (default fl)",
    )
    p.add_argument("--json", action="store_true", help="print JSON for scripts (no progress)")


def add_sim_commands(sim_sub: Any) -> None:
    """Every ``semiactive sim ...`` subcommand (extend here)."""
    cmp = sim_sub.add_parser(
        "compare",
        help="passive (2 A), skyhook, groundhook and adaptive on the same road (Table 5.1)",
        description="Run passive (constant controller.passive_current, 2 A as in the thesis "
        "experiments), skyhook, groundhook and adaptive on the same road and sensor noise; "
        "print a table like thesis Table 5.1 and write PNG plots like Fig 4.9 (random road) or "
        "Fig 4.10 (bump).",
    )
    _common(cmp)
    cmp.add_argument(
        "--out",
        type=Path,
        default=Path("sim-out"),
        metavar="DIR",
        help="directory for the PNG plots (default ./sim-out)",
    )
    cmp.add_argument("--no-plots", action="store_true", help="do not write plots")
    cmp.add_argument(
        "--no-front",
        action="store_true",
        help="skip the distances to the passive front (58 more runs on the same road)",
    )
    cmp.set_defaults(handler=_cmd_compare)

    run = sim_sub.add_parser(
        "run",
        help="one controller on one scenario: print its metrics",
        description="Simulate one controller (default: the config's controller.kind) and print "
        "the Table 5.1 metrics of the corner.",
    )
    _common(run)
    run.add_argument(
        "--controller",
        default=None,
        metavar="KIND",
        help="passive, constant_current, skyhook, skyhook_onoff, groundhook, rakheja_sankar, "
        "rakheja_sankar_onoff, adaptive, linear, skyhook_groundhook, skyhook_add, lqr "
        "(default: the config's)",
    )
    run.set_defaults(handler=_cmd_run)

    from semiactive.hil_sim.node_cli import add_node_command

    add_node_command(sim_sub)


def _load(args: argparse.Namespace) -> tuple[Any, Any]:
    from semiactive.config import builtin_config_path, load_config
    from semiactive.hil_sim.scenario import load_scenario

    cfg = load_config(args.config or builtin_config_path())
    return cfg, load_scenario(args.scenario)


def _show_progress(args: argparse.Namespace) -> bool:
    return not args.json and sys.stderr.isatty()


def _cmd_compare(args: argparse.Namespace) -> int:
    from semiactive.hil_sim.compare import (
        COMPARE_CONTROLLERS,
        comparison_json,
        format_front_distances,
        format_table,
        front_report,
        run_comparison,
        write_plots,
    )
    from semiactive.hil_sim.front import front_json

    cfg, scenario = _load(args)
    progress = _show_progress(args)
    cmp = run_comparison(
        cfg,
        scenario,
        args.vehicle,
        controllers=COMPARE_CONTROLLERS,
        corner=args.corner,
        progress=progress,
    )
    report = None
    if not args.no_front:
        report = front_report(cmp, args.scenario, args.config, progress=progress)
    plots: list[Path] = []
    if not args.no_plots:
        try:
            plots = write_plots(cmp, args.out)
        except OSError as exc:
            raise UserError(f"{args.out}: cannot write plots: {exc}") from None
    if args.json:
        data = comparison_json(cmp)
        data["plots"] = [str(p) for p in plots]
        if report is not None:
            data["front"] = front_json([report])[0]
        print(json.dumps(data, indent=2))
    else:
        print(format_table(cmp))
        if report is not None:
            print(format_front_distances(report))
        for p in plots:
            print(f"wrote {p}")
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from semiactive.hil_sim.simulate import simulate

    cfg, scenario = _load(args)
    kind = args.controller or cfg.controller.kind
    known = type(cfg.controller).model_fields["kind"].annotation.__args__  # the Literal values
    if kind not in known or kind == "current_schedule":
        raise UserError(
            f"unknown controller {kind!r}: expected one of "
            + ", ".join(k for k in known if k != "current_schedule")
        )
    res = simulate(
        cfg,
        scenario,
        args.vehicle,
        controller=kind,
        corner=args.corner,
        progress=_show_progress(args),
    )
    m = res.metrics(args.corner if res.vehicle == "full" else 0).as_dict()
    if args.json:
        print(
            json.dumps(
                {
                    "scenario": scenario.name,
                    "vehicle": res.vehicle,
                    "controller": kind,
                    "corner": args.corner,
                    "metrics": m,
                },
                indent=2,
            )
        )
    else:
        print(f"{scenario.name}, {res.vehicle} car, corner {args.corner}, controller {kind}")
        for key, value in m.items():
            print(f"  {key:16s} {value:.4g}")
    return 0
