"""``semiactive sim suite``: the road suite (docs/suite.md) against the passive front of every road.

For each road of the chosen set (``--set tune`` to choose parameters on, ``--set check`` to judge
on), each vehicle the road is made for, damper variant and car: the passive front (every
constant current 0-4.2 A in 0.1 A steps and every linear emulation 500-8000 N s/m) and the
controllers on the set's seeds, through the campaign engine (Dask; ``--store`` resumes). The
analysis is :mod:`semiactive.hil_sim.suite_report`. Heavy modules load inside the handler.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from semiactive.campaign.front_cli import _name_list, add_engine_arguments
from semiactive.cli_args import count, non_negative_float, output_dir, positive_float
from semiactive.errors import UserError

BASELINES: tuple[str, ...] = (
    "skyhook_add",
    "skyhook_groundhook",
    "lqr",
    "adaptive_thesis",
    "clipped_optimal_reference",
)
"""Controllers reported beside the default when they exist (the literature baselines, the
thesis law, the full-state reference of bench/ride_bound.py)."""


def default_controller() -> str:
    """The controller the shipped config runs (``config/sts.yaml``): the product's default."""
    from semiactive.config import builtin_config_path, load_config

    return str(load_config(builtin_config_path()).controller.kind)


def default_controllers() -> list[str]:
    """The default, its preview variant (full car only) and the baselines that exist."""
    from semiactive.hil_sim.evaluate import CONTROLLER_PRESETS
    from semiactive.hil_sim.suite_report import FULL_CAR_ONLY_SUFFIX

    main = default_controller()
    names = [main, main + FULL_CAR_ONLY_SUFFIX, *BASELINES]
    return [n for n in dict.fromkeys(names) if n in CONTROLLER_PRESETS]


def add_suite_arguments(p: argparse.ArgumentParser) -> None:
    """The options that define a suite run (shared with bench/ride.py)."""
    p.add_argument(
        "--set",
        dest="suite_set",
        choices=("tune", "check"),
        default="tune",
        help="tune: the roads, speeds, sizes and seeds parameters may be chosen on; "
        "check: the held-out set that only reports (docs/suite.md); "
        "default tune",
    )
    p.add_argument(
        "--roads",
        type=_name_list,
        default=None,
        metavar="A,B,...",
        help="only these roads of the set (file stems, e.g. random-B-20)",
    )
    p.add_argument(
        "--seeds",
        type=count,
        default=None,
        metavar="N",
        help="the first N seeds of the set (default: all of them, >= 6)",
    )
    p.add_argument(
        "--vehicles",
        type=_name_list,
        default=["quarter", "full"],
        metavar="V,..",
        help="quarter, full (default both; a road runs on the vehicles it is made for)",
    )
    p.add_argument(
        "--dampers",
        type=_name_list,
        default=["thesis"],
        metavar="D,..",
        help="true damper variants of the plant (default thesis)",
    )
    p.add_argument(
        "--cars",
        type=_name_list,
        default=None,
        metavar="FILE,..",
        help="vehicle configs (default: the shipped config/sts.yaml, the Table 4.1 car)",
    )
    p.add_argument(
        "--controllers",
        type=_name_list,
        default=None,
        metavar="A,B,..",
        help="controller presets (default: the shipped default, its _preview variant on "
        "the full car, and the baselines that exist)",
    )
    g = p.add_argument_group("perturbations (the controller is not told)")
    g.add_argument(
        "--latency",
        type=non_negative_float,
        default=0.0,
        metavar="S",
        help="delay between sampling and actuation [s]",
    )
    g.add_argument(
        "--noise-scale",
        type=non_negative_float,
        default=1.0,
        metavar="K",
        help="factor on every sensor's noise (0 = noise-free)",
    )
    g.add_argument(
        "--sensor-rate",
        type=positive_float,
        default=None,
        metavar="HZ",
        help="IMU and travel sample rate [Hz] (default 1000)",
    )
    g.add_argument(
        "--mass-scale",
        type=positive_float,
        default=1.0,
        metavar="K",
        help="factor on the plant's sprung mass (the front gets it too)",
    )
    g.add_argument(
        "--map-scale",
        type=positive_float,
        default=1.0,
        metavar="K",
        help="true damper force / the controller's map (front too)",
    )


def add_suite_command(sim_sub: Any) -> None:
    """Register ``sim suite``."""
    p = sim_sub.add_parser(
        "suite",
        help="the road suite (tune or check set) against the passive front of every road",
        description="Run the road suite of docs/suite.md: for every road of the set, the "
        "passive front (constant currents 0-4.2 A in 0.1 A steps, linear emulations 500-8000 "
        "N s/m) and each controller on the set's seeds; print per road each controller's "
        "comfort gain at equal tire force and tire-force gain at equal comfort, the means per "
        "family (random, event, manoeuvre, mixed), the worst road, the single best passive "
        "setting over the whole suite (cost J = 0.5 Wk/Wk_min + 0.5 F/F_min averaged over the "
        "roads) and whether any single passive setting beats each controller on both "
        "suite-mean axes. Runs go through the campaign engine (Dask; --store resumes).",
    )
    add_suite_arguments(p)
    add_engine_arguments(p)
    p.add_argument(
        "--out",
        type=Path,
        default=Path("sim-out/suite"),
        metavar="DIR",
        help="directory for the figures (default ./sim-out/suite)",
    )
    p.add_argument("--no-plots", action="store_true", help="do not write figures")
    p.add_argument("--json", action="store_true", help="print JSON (no progress bar)")
    p.set_defaults(handler=cmd_suite)


def perturbation_from_args(args: argparse.Namespace) -> Any:
    from semiactive.hil_sim.evaluate import Perturbation

    try:
        return Perturbation(
            latency=args.latency,
            noise_scale=args.noise_scale,
            sensor_rate_hz=args.sensor_rate,
            sprung_mass_scale=args.mass_scale,
            map_scale=args.map_scale,
        )
    except ValueError as exc:
        raise UserError(str(exc)) from None


def selected_roads(args: argparse.Namespace) -> tuple[Any, list[Any], list[int]]:
    """(suite set, its roads as chosen by --roads, the seeds as chosen by --seeds)."""
    from semiactive.hil_sim.suite import load_suite

    suite = load_suite(args.suite_set)
    roads = list(suite.roads)
    if args.roads:
        stems = {r.name.split("/")[-1]: r for r in roads}
        unknown = [n for n in args.roads if n not in stems]
        if unknown:
            raise UserError(
                f"--roads: no road {', '.join(unknown)} in the {args.suite_set} set "
                f"(have {', '.join(sorted(stems))})"
            )
        roads = [stems[n] for n in args.roads]
    seeds = list(suite.seeds)
    if args.seeds is not None:
        if args.seeds > len(seeds):
            raise UserError(
                f"--seeds {args.seeds}: the {args.suite_set} set has {len(seeds)} seeds"
            )
        seeds = seeds[: args.seeds]
    return suite, roads, seeds


def specs_from_args(args: argparse.Namespace) -> tuple[list[Any], list[Any], list[str]]:
    """(run specs, roads, controllers) of a suite run; errors as :class:`UserError`."""
    from semiactive.campaign.front_cli import _check_damper
    from semiactive.config import load_config
    from semiactive.hil_sim.evaluate import CONTROLLER_PRESETS, VEHICLES
    from semiactive.hil_sim.suite_report import suite_specs

    _, roads, seeds = selected_roads(args)
    controllers = args.controllers or default_controllers()
    unknown = [c for c in controllers if c not in CONTROLLER_PRESETS]
    if unknown:
        raise UserError(
            f"unknown controller {', '.join(unknown)}: expected one of "
            + ", ".join(sorted(CONTROLLER_PRESETS))
        )
    bad = [v for v in args.vehicles if v not in VEHICLES]
    if bad:
        raise UserError(f"--vehicles: unknown {', '.join(bad)} (expected quarter, full)")
    for d in args.dampers:
        _check_damper(d)
    cars = args.cars or [None]
    for car in cars:
        if car is not None:
            load_config(car)
    specs = suite_specs(
        roads,
        seeds,
        vehicles=args.vehicles,
        dampers=args.dampers,
        controllers=controllers,
        cars=cars,
        perturbation=perturbation_from_args(args),
    )
    if not specs:
        raise UserError("no runs: none of the chosen roads is made for the chosen vehicles")
    return specs, roads, controllers


def cmd_suite(args: argparse.Namespace) -> int:
    from semiactive.campaign.engine import run_specs
    from semiactive.hil_sim import suite_report

    specs, roads, controllers = specs_from_args(args)
    if not args.no_plots:
        output_dir(args.out)
    progress = not args.json and sys.stderr.isatty()
    if not args.json:
        print(
            f"{args.suite_set} set: {len(roads)} roads, {len(specs)} runs",
            file=sys.stderr,
        )
    rows = run_specs(
        specs, out=args.store, workers=args.workers, scheduler=args.scheduler, progress=progress
    )
    failed = [r for r in rows if r.get("status") != "ok"]
    groups = suite_report.analyse_suite(rows, roads)
    plots: list[Path] = []
    if not args.no_plots:
        from semiactive.hil_sim import front

        for g in groups:
            label = suite_report.group_label(g)
            plots.append(
                suite_report.plot_gains(g, controllers, args.out / f"suite-gains-{label}.png")
            )
            for rr in g.roads:
                name = f"front-{rr.road.replace('/', '-')}-{label}.png"
                plots.append(front.plot_front(rr.report, args.out / name))
    errors = sorted({str(r.get("error")) for r in failed})
    if args.json:
        print(
            json.dumps(
                {
                    "set": args.suite_set,
                    "runs": len(rows),
                    "failed": len(failed),
                    "errors": errors[:20],
                    "controllers": controllers,
                    "groups": suite_report.suite_json(groups),
                    "plots": [str(p) for p in plots],
                },
                indent=2,
            )
        )
    else:
        print(suite_report.format_suite(groups, controllers))
        print(f"{len(rows)} runs, {len(failed)} failed")
        for msg in errors[:5]:
            print(f"  failed: {msg}")
        if plots:
            print(f"wrote {len(plots)} figures to {args.out}")
    return 1 if failed else 0
