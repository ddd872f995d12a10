"""``semiactive sim front``: the passive front of a scenario and each controller's distance to it.

The runs go through the campaign engine (:func:`semiactive.campaign.engine.run_specs`: a Dask
``LocalCluster`` of ``--workers`` processes, or ``--scheduler`` for a cluster of machines); the
analysis is :mod:`semiactive.hil_sim.front`. Heavy modules are imported inside the handler.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from semiactive.cli_args import count, non_negative_float, positive_float
from semiactive.errors import UserError

MAX_CURRENT_STEP = 0.1
"""Coarsest current step of the front [A]: a coarser sweep could miss the best setting."""


def _float_list(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers, got {text!r}"
        ) from None
    if not values or any(not (v > 0.0 and v < 1e7) for v in values):
        raise argparse.ArgumentTypeError(f"expected positive numbers below 1e7, got {text!r}")
    return values


def _name_list(text: str) -> list[str]:
    names = [v.strip() for v in text.split(",") if v.strip()]
    if not names:
        raise argparse.ArgumentTypeError("expected comma-separated names")
    return names


def add_front_arguments(p: argparse.ArgumentParser) -> None:
    """The options that define one front (shared with the ride benchmark)."""
    p.add_argument(
        "--scenario",
        default="rough",
        metavar="NAME|FILE",
        help="scenario name in scenarios/ (rough, bump, ...) or a YAML file (default rough)",
    )
    p.add_argument(
        "--vehicle",
        choices=("quarter", "full"),
        default="quarter",
        help="quarter car or 7-DOF full car (metrics pooled over its corners); default quarter",
    )
    p.add_argument(
        "--damper",
        default="default",
        metavar="VARIANT",
        help="true damper variant of the plant (the controller uses its nominal map); "
        "'default' = the simulator's default damper and the config's map",
    )
    p.add_argument(
        "--seeds",
        type=count,
        default=6,
        metavar="N",
        help="road/noise seeds per setting (default 6): every setting and controller runs on "
        "the same N roads",
    )
    p.add_argument("--seed-base", type=int, default=1, metavar="S", help="first seed (default 1)")
    p.add_argument(
        "--controllers",
        type=_name_list,
        default=None,
        metavar="A,B,...",
        help="controller presets to place against the front (default: clipped_optimal, "
        "adaptive_thesis, adaptive_thesis_literal, skyhook, groundhook, and the baselines "
        "that exist)",
    )
    p.add_argument(
        "--current-step",
        type=positive_float,
        default=MAX_CURRENT_STEP,
        metavar="A",
        help=f"constant-current step of the front, at most {MAX_CURRENT_STEP} A (default)",
    )
    p.add_argument(
        "--dampings",
        type=_float_list,
        default=None,
        metavar="C1,C2,...",
        help="linear-damper emulations of the front [N s/m] (default 15 values, 500-8000)",
    )
    p.add_argument("--config", default=None, metavar="FILE", help="vehicle/controller config")
    g = p.add_argument_group("perturbations (the controller is not told)")
    g.add_argument("--latency", type=non_negative_float, default=0.0, metavar="S",
                   help="delay between sampling and actuation [s]")  # fmt: skip
    g.add_argument("--noise-scale", type=non_negative_float, default=1.0, metavar="K",
                   help="factor on every sensor's noise (0 = noise-free)")  # fmt: skip
    g.add_argument("--sensor-rate", type=positive_float, default=None, metavar="HZ",
                   help="IMU and travel sample rate [Hz] (default 1000)")  # fmt: skip
    g.add_argument("--mass-scale", type=positive_float, default=1.0, metavar="K",
                   help="factor on the plant's sprung mass")  # fmt: skip
    g.add_argument("--map-scale", type=positive_float, default=1.0, metavar="K",
                   help="true damper force / the controller's map")  # fmt: skip


def add_engine_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--workers",
        type=count,
        default=None,
        metavar="N",
        help="worker processes of the embedded Dask cluster (default: the machine's cores)",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="submit to a running Dask scheduler (tcp://host:8786) instead",
    )
    p.add_argument(
        "--store",
        type=Path,
        default=None,
        metavar="DIR",
        help="keep the runs in this campaign table (re-running skips the runs it has)",
    )


def add_front_command(sim_sub: Any) -> None:
    """Register ``sim front``."""
    p = sim_sub.add_parser(
        "front",
        help="the passive front (every constant current and linear emulation) and each "
        "controller's distance to it",
        description="Run every passive setting a user could pick -- the MR damper at constant "
        "currents 0-4.2 A in 0.1 A steps and emulating linear dampers 500-8000 N s/m -- and "
        "the controllers on the same N road/noise seeds; print the passive Pareto front in "
        "(Wk-weighted RMS acceleration, RMS tire force) and, for each controller, its comfort "
        "gain at equal tire force and tire-force gain at equal comfort (mean +- std over "
        "seeds; + = beyond the front), for the whole run and each road segment. Runs go "
        "through the campaign engine (Dask).",
    )
    add_front_arguments(p)
    add_engine_arguments(p)
    p.add_argument("--out", type=Path, default=Path("sim-out/front"), metavar="DIR",
                   help="directory for the PNG figures (default ./sim-out/front)")  # fmt: skip
    p.add_argument("--no-plots", action="store_true", help="do not write figures")
    p.add_argument("--json", action="store_true", help="print JSON (no progress bar)")
    p.set_defaults(handler=cmd_front)


def specs_from_args(args: argparse.Namespace) -> list[Any]:
    """The front's run specs from the parsed options (errors as :class:`UserError`)."""
    from semiactive.hil_sim import front
    from semiactive.hil_sim.evaluate import CONTROLLER_PRESETS, Perturbation

    if args.current_step > MAX_CURRENT_STEP + 1e-12:
        raise UserError(
            f"--current-step {args.current_step:g} A: the front needs steps of at most "
            f"{MAX_CURRENT_STEP:g} A (a coarser sweep can miss the best passive setting)"
        )
    i_max = _load_config(args).amplifier.max_current
    n = math.floor(i_max / args.current_step + 1e-9)
    currents = [round(k * args.current_step, 10) for k in range(n + 1)]
    if currents[-1] < i_max - 1e-9:
        currents.append(i_max)
    controllers = args.controllers or default_controllers(CONTROLLER_PRESETS)
    unknown = [c for c in controllers if c not in CONTROLLER_PRESETS]
    if unknown:
        raise UserError(
            f"unknown controller {', '.join(unknown)}: expected one of "
            + ", ".join(sorted(CONTROLLER_PRESETS))
        )
    _check_damper(args.damper)
    from semiactive.campaign.spec_file import MAX_RUNS

    if args.seeds > MAX_RUNS:
        raise UserError(f"--seeds {args.seeds}: more than {MAX_RUNS} seeds")
    try:
        pert = Perturbation(
            latency=args.latency,
            noise_scale=args.noise_scale,
            sensor_rate_hz=args.sensor_rate,
            sprung_mass_scale=args.mass_scale,
            map_scale=args.map_scale,
        )
        return front.front_specs(
            args.scenario,
            args.vehicle,
            args.damper,
            list(range(args.seed_base, args.seed_base + args.seeds)),
            controllers,
            currents=currents,
            dampings=args.dampings or front.DEFAULT_DAMPINGS,
            perturbation=pert,
            config=args.config,
        )
    except ValueError as exc:
        raise UserError(str(exc)) from None


def default_controllers(presets: Any) -> list[str]:
    from semiactive.hil_sim.front import DEFAULT_CONTROLLERS

    extra = [
        k for k in ("adaptive_kalman", "skyhook_groundhook", "skyhook_add", "lqr") if k in presets
    ]
    return [*DEFAULT_CONTROLLERS, *extra]


def _check_damper(name: str) -> None:
    if name == "default":
        return
    from semiactive.control import damper_model

    variants = getattr(damper_model, "DAMPER_VARIANTS", {})
    if name not in variants:
        known = ", ".join(["default", *sorted(variants)])
        raise UserError(f"unknown damper variant {name!r}: expected one of {known}")


def _load_config(args: argparse.Namespace) -> Any:
    from semiactive.config import builtin_config_path, load_config

    return load_config(args.config or builtin_config_path())


def _check_inputs(args: argparse.Namespace) -> None:
    """Fail before any run: scenario and config must load."""
    from semiactive.hil_sim.scenario import load_scenario

    load_scenario(args.scenario)
    _load_config(args)


def cmd_front(args: argparse.Namespace) -> int:
    from semiactive.campaign.engine import run_specs
    from semiactive.hil_sim import front

    _check_inputs(args)
    specs = specs_from_args(args)
    progress = not args.json and sys.stderr.isatty()
    rows = run_specs(
        specs, out=args.store, workers=args.workers, scheduler=args.scheduler, progress=progress
    )
    failed = [r for r in rows if r.get("status") != "ok"]
    reports = front.analyse(rows)
    plots: list[Path] = []
    if not args.no_plots:
        try:
            plots = [front.plot_front(r, args.out / front.plot_name(r)) for r in reports]
        except OSError as exc:
            raise UserError(f"{args.out}: cannot write figures: {exc}") from None
    if args.json:
        print(
            json.dumps(
                {
                    "runs": len(rows),
                    "failed": len(failed),
                    "errors": sorted({str(r.get("error")) for r in failed})[:20],
                    "reports": front.front_json(reports),
                    "plots": [str(p) for p in plots],
                },
                indent=2,
            )
        )
    else:
        print(front.format_front(reports))
        print(f"{len(rows)} runs, {len(failed)} failed")
        for msg in sorted({str(r.get("error")) for r in failed})[:5]:
            print(f"  failed: {msg}")
        for p in plots:
            print(f"wrote {p}")
    return 1 if failed else 0
