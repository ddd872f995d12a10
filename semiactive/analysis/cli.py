"""``semiactive analyze``: frequency-domain evaluation and optimisation of suspension struts.

Subcommands (thesis chapter 3): ``optimize`` (one strut, one objective), ``sweep`` (optima over
kp, Fig 3.6-3.8 / 3.13-3.14), ``pareto`` (comfort vs tire-force fronts, Fig 3.9 / 3.15-3.16) and
``fallback`` (the passive failsafe damping and current of a configured vehicle).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from semiactive.cli_args import output_dir, positive_float
from semiactive.errors import UserError

if TYPE_CHECKING:
    from semiactive.analysis.costs import CostModel, Costs
    from semiactive.analysis.optimize import Optimum
    from semiactive.analysis.quarter_car import QuarterCar, Road
    from semiactive.analysis.struts import StrutDesign

STRUT_NAMES = ("Y1", "Y2", "Y3", "Y4", "Y5", "YS1", "YS2")
_UNIT = {"comfort": "m/s^2", "tire": "N"}


MAX_FRONT_POINTS = 10_000
"""Most points of one Pareto front (each is an optimisation; more only exhausts memory)."""
MAX_KPS = 1000
"""Most ``--kp`` values one command takes (issue 25 item 5: 5000 gave a 9-hour progress bar)."""
MAX_PARETO_OPTIMISATIONS = 50_000
"""Most optimisations one ``analyze pareto`` runs (~0.08 s each here: about an hour)."""


def _add_car_road(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("quarter car and road (defaults: thesis Table 3.1)")
    g.add_argument("--ms", type=positive_float, default=400.0, help="sprung mass [kg] (400)")
    g.add_argument("--mu", type=positive_float, default=40.0, help="unsprung mass [kg] (40)")
    g.add_argument(
        "--kt", type=positive_float, default=180_000.0, help="tire stiffness [N/m] (180000)"
    )
    _add_road(g)


def _add_road(g: Any) -> None:
    g.add_argument("--speed", type=positive_float, default=25.0, help="speed V [m/s] (25)")
    road = g.add_mutually_exclusive_group()
    road.add_argument("--road", metavar="A..H", help="ISO 8608 road class (default B)")
    road.add_argument(
        "--sg0",
        type=positive_float,
        metavar="M3",
        help="road roughness Sg(Omega0) at 1/(2 pi) cycles/m [m^3] instead of a "
        "class (class B is 16e-6)",
    )


def _add_json(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--json", action="store_true", help="print the result as JSON on stdout (no progress bar)"
    )


def _parse_struts(text: str) -> list[StrutDesign]:
    from semiactive.analysis.struts import strut

    names = [t for t in (s.strip() for s in text.split(",")) if t]
    if not names:
        raise UserError("--struts needs at least one strut name")
    return [strut(n) for n in names]


def _parse_kps(text: str) -> list[float]:
    out = []
    for t in (s.strip() for s in text.split(",")):
        try:
            k = float(t)
        except ValueError:
            raise UserError(f"--kp: not a number: {t!r}") from None
        if not (math.isfinite(k) and k > 0.0):
            raise UserError(f"--kp values must be positive N/m, got {t!r}")
        out.append(k)
    if len(out) > MAX_KPS:
        raise UserError(f"--kp: {len(out)} values, more than {MAX_KPS}")
    return out


def _check_ranges(args: argparse.Namespace) -> None:
    """The quarter car and road numbers a vehicle engineer would accept (issue 25 item 8:
    ``--ms 1e-30`` ran): semiactive.config.PHYSICAL_RANGES."""
    from semiactive.config import range_problem

    for flag in ("ms", "mu", "kt", "speed"):
        value = getattr(args, flag, None)
        problem = None if value is None else range_problem(f"analyze --{flag}", value)
        if problem is not None:
            raise UserError(f"--{flag}: {problem}")


def _road(args: argparse.Namespace) -> Road:
    from semiactive.analysis.quarter_car import Road

    _check_ranges(args)

    if args.sg0 is not None:
        return Road(speed=args.speed, gd0=args.sg0)
    return Road.of_class(args.road if args.road is not None else "B", speed=args.speed)


def _car(args: argparse.Namespace) -> QuarterCar:
    from semiactive.analysis.quarter_car import QuarterCar

    _check_ranges(args)
    return QuarterCar(args.ms, args.mu, args.kt)


def _model(args: argparse.Namespace) -> CostModel:
    from semiactive.analysis.costs import CostModel

    return CostModel(_car(args), _road(args))


def _progress(total: int, desc: str, quiet: bool) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, file=sys.stderr, disable=quiet, leave=False)


def _costs_json(c: Costs) -> dict[str, float]:
    return {
        "comfort_rms_m_s2": c.comfort,
        "tire_rms_N": c.tire,
        "comfort_quadrature_rel_error": c.comfort_rel_error,
        "tire_quadrature_rel_error": c.tire_rel_error,
    }


def _optimum_json(o: Optimum) -> dict[str, Any]:
    return {
        "strut": o.strut,
        "objective": o.objective,
        "kp_N_per_m": o.kp,
        "value": o.value,
        "unit": _UNIT[o.objective],
        "parameters": o.parameters(),
        "at_search_bound": dict(zip(o.names, o.at_bound, strict=True)),
        **_costs_json(o.costs),
    }


def _setup_json(args: argparse.Namespace, road: Road) -> dict[str, Any]:
    return {
        "ms_kg": args.ms,
        "mu_kg": args.mu,
        "kt_N_per_m": args.kt,
        "speed_m_s": road.speed,
        "sg0_m3": road.gd0,
    }


def _quadrature_warning(c: Costs) -> None:
    if max(c.comfort_rel_error, c.tire_rel_error) > 1e-4:
        print(
            "warning: this design is so lightly damped that the frequency grid may not "
            "resolve its resonance (estimated relative error "
            f"{max(c.comfort_rel_error, c.tire_rel_error):.1e})",
            file=sys.stderr,
        )


def _cmd_optimize(args: argparse.Namespace) -> int:
    from semiactive.analysis.optimize import minimize, objective_of
    from semiactive.analysis.struts import strut

    design = strut(args.strut)
    objective_of(args.objective)
    model = _model(args)
    o = minimize(model, design, args.kp, args.objective)
    _quadrature_warning(o.costs)
    if args.json:
        print(json.dumps({**_optimum_json(o), "setup": _setup_json(args, model.road)}, indent=2))
        return 0
    print(
        f"{design.name} ({design.summary}, {design.equation}) at kp = {o.kp:g} N/m, "
        f"optimised for {o.objective}:"
    )
    print(
        f"  {o.objective} = {o.value:.4g} {_UNIT[o.objective]}   "
        f"(a_comf,RMS = {o.costs.comfort:.4g} m/s^2, F_tire,RMS = {o.costs.tire:.4g} N)"
    )
    for p, v, b in zip(design.parameters, o.values, o.at_bound, strict=True):
        note = "  (at search bound: optimum lies beyond)" if b else ""
        print(f"  {p.name} = {v:.4g} {p.unit}{note}")
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from semiactive.analysis.optimize import OBJECTIVES
    from semiactive.analysis.plots import plot_sweep, plot_sweep_parameters
    from semiactive.analysis.sweep import sweep, write_sweep_csv

    designs = _parse_struts(args.struts)
    kps = _parse_kps(args.kp)
    objectives = list(OBJECTIVES) if args.objective == "both" else [args.objective]
    model = _model(args)
    out = output_dir(Path(args.out))
    total = len(designs) * len(objectives) * len(kps)
    with _progress(total, "sweep", args.json) as bar:
        result = sweep(model, designs, objectives, kps, progress=lambda: bar.update(1))
    files = [out / "sweep.csv"]
    write_sweep_csv(result, files[0])
    for objective in objectives:
        files.append(plot_sweep(result, objective, out / f"sweep_{objective}.png"))
        files.append(
            plot_sweep_parameters(result, objective, out / f"sweep_{objective}_params.png")
        )
    if args.json:
        print(
            json.dumps(
                {
                    "setup": _setup_json(args, model.road),
                    "files": [str(f) for f in files],
                    "optima": [_optimum_json(o) for row in result.optima.values() for o in row],
                },
                indent=2,
            )
        )
        return 0
    for (name, objective), row in result.optima.items():
        values = ", ".join(f"{o.value:.4g}" for o in row)
        print(f"{name:4s} {objective:7s} {values}")
    print("kp [N/m]: " + ", ".join(f"{k:g}" for k in result.kps))
    for f in files:
        print(f"wrote {f}")
    return 0


def _cmd_pareto(args: argparse.Namespace) -> int:
    from semiactive.analysis.pareto import pareto_front, write_pareto_csv
    from semiactive.analysis.plots import plot_pareto

    designs = _parse_struts(args.struts)
    kps = _parse_kps(args.kp)
    if args.points < 2:
        raise UserError(f"--points must be at least 2, got {args.points}")
    if args.points > MAX_FRONT_POINTS:
        raise UserError(f"--points must be at most {MAX_FRONT_POINTS}, got {args.points}")
    cost = len(designs) * len(kps) * (args.points + 2)
    how = f"{len(designs)} struts x {len(kps)} kp x ({args.points} points + 2 optima)"
    if cost > MAX_PARETO_OPTIMISATIONS:
        raise UserError(
            f"{cost} optimisations ({how}), more than {MAX_PARETO_OPTIMISATIONS}: fewer --kp "
            f"values, struts or --points"
        )
    model = _model(args)
    out = output_dir(Path(args.out))
    if not args.json:
        print(f"analyze pareto: {cost} optimisations ({how})", file=sys.stderr)
    fronts = []
    with _progress(len(designs) * len(kps) * args.points, "pareto", args.json) as bar:
        for kp in kps:
            for d in designs:
                fr = pareto_front(model, d, kp, args.points, progress=lambda: bar.update(1))
                fronts.append(fr)
                bar.update(2)  # the two single-objective optima at the ends
    files = [out / "pareto.csv"]
    write_pareto_csv(fronts, files[0])
    for kp in kps:
        files.append(
            plot_pareto([fr for fr in fronts if fr.kp == kp], out / f"pareto_kp{kp:g}.png")
        )
    if args.json:
        print(
            json.dumps(
                {
                    "setup": _setup_json(args, model.road),
                    "files": [str(f) for f in files],
                    "fronts": [
                        {
                            "strut": fr.strut,
                            "kp_N_per_m": fr.kp,
                            "names": list(fr.names),
                            "points": [
                                {
                                    "comfort_rms_m_s2": p.comfort,
                                    "tire_rms_N": p.tire,
                                    "parameters": dict(zip(fr.names, p.values, strict=True)),
                                }
                                for p in fr.points
                            ],
                        }
                        for fr in fronts
                    ],
                },
                indent=2,
            )
        )
        return 0
    for fr in fronts:
        print(
            f"{fr.strut:4s} kp={fr.kp:g}: {len(fr.points)} points, comfort "
            f"{fr.points[0].comfort:.4g}..{fr.points[-1].comfort:.4g} m/s^2, tire "
            f"{fr.points[-1].tire:.4g}..{fr.points[0].tire:.4g} N"
        )
    for f in files:
        print(f"wrote {f}")
    return 0


def _cmd_fallback(args: argparse.Namespace) -> int:
    from semiactive.analysis.fallback import vehicle_fallback
    from semiactive.config import load_config
    from semiactive.damper_file import damper_map_for

    cfg = load_config(args.config)
    road = _road(args)
    damper_map = damper_map_for(cfg)
    res = vehicle_fallback(cfg, damper_map, road, args.velocity_limit)
    configured = cfg.safety.failsafe_current
    if args.json:
        print(
            json.dumps(
                {
                    "vehicle": cfg.vehicle.name,
                    "road": {"speed_m_s": road.speed, "sg0_m3": road.gd0},
                    "velocity_limit_m_s": res.velocity_limit,
                    "balance": "minimise a/a* + F/F* (each over its single-objective optimum)",
                    "corners": [
                        {
                            "corners": list(g.corners),
                            "ms_kg": g.car.sprung_mass,
                            "mu_kg": g.car.unsprung_mass,
                            "kt_N_per_m": g.car.tire_stiffness,
                            "kp_N_per_m": g.kp,
                            "comfort_optimum": {
                                "dp": g.comfort_optimum.values[0],
                                **_costs_json(g.comfort_optimum.costs),
                            },
                            "tire_optimum": {
                                "dp": g.tire_optimum.values[0],
                                **_costs_json(g.tire_optimum.costs),
                            },
                            "balanced_damping_N_s_per_m": g.damping,
                            "balance_J": g.balance,
                            **_costs_json(g.costs),
                            "current_A": g.fit.current,
                            "fit_rms_error_N": g.fit.rms_error,
                            "map_equivalent_damping_N_s_per_m": g.fit.equivalent_damping,
                        }
                        for g in res.groups
                    ],
                    "suggested_failsafe_current_A": res.suggested.current,
                    "suggested_fit_rms_error_N": res.suggested.rms_error,
                    "configured_failsafe_current_A": configured,
                },
                indent=2,
            )
        )
        return 0
    print(
        f"{cfg.vehicle.name}: passive fallback (Y1) on road Sg0 = {road.gd0:g} m^3 at "
        f"{road.speed:g} m/s; balance = min a/a* + F/F*"
    )
    for g in res.groups:
        print(
            f"  corners {','.join(g.corners)} (ms {g.car.sprung_mass:g} kg, mu "
            f"{g.car.unsprung_mass:g} kg, kt {g.car.tire_stiffness:g} N/m, kp {g.kp:g} N/m):"
        )
        print(
            f"    comfort optimum dp = {g.comfort_optimum.values[0]:.4g} N s/m "
            f"(a* = {g.comfort_optimum.costs.comfort:.4g} m/s^2)"
        )
        print(
            f"    tire optimum    dp = {g.tire_optimum.values[0]:.4g} N s/m "
            f"(F* = {g.tire_optimum.costs.tire:.4g} N)"
        )
        print(
            f"    balanced        dp = {g.damping:.4g} N s/m: a = {g.costs.comfort:.4g} m/s^2 "
            f"(+{100 * (g.costs.comfort / g.comfort_optimum.costs.comfort - 1):.1f} %), "
            f"F = {g.costs.tire:.4g} N "
            f"(+{100 * (g.costs.tire / g.tire_optimum.costs.tire - 1):.1f} %)"
        )
        print(
            f"    damper map: {g.fit.current:.3f} A (map slope {g.fit.equivalent_damping:.4g} "
            f"N s/m, RMS misfit {g.fit.rms_error:.4g} N over |v| <= {res.velocity_limit:g} m/s)"
        )
    print(
        f"suggested failsafe current: {res.suggested.current:.3f} A "
        f"(config safety.failsafe_current: {configured:g} A)"
    )
    return 0


def register(sub: Any) -> None:
    """Add ``analyze`` and its subcommands to the top-level parser."""
    p = sub.add_parser(
        "analyze",
        help="frequency-domain strut analysis: optimise, sweep kp, Pareto fronts, fallback",
        description="Evaluate and optimise passive and mechatronic struts on a quarter car in "
        "the frequency domain (thesis chapter 3). Costs: Wk-weighted RMS sprung acceleration "
        "(comfort, Eq 3.13) and RMS dynamic tire force (tire, Eq 3.7) over an ISO 8608 road, "
        "0.001-100 Hz. Struts: Y1 spring|damper, Y2 spring|damper|inerter, Y3 spring|(damper + "
        "inerter), Y4 spring|(k2 + (inerter|damper)), Y5 spring|(k2 + damper + inerter), YS1/YS2 "
        "spring|motor+ball screw shunted by R|C or R+C (Table 3.3 motor).",
    )
    a = p.add_subparsers(dest="analyze_command", metavar="ACTION", required=True)

    o = a.add_parser(
        "optimize",
        help="optimum of one strut for one objective",
        description="Bounded multi-start search (log parameter space) for the "
        "parameters of one strut minimising one cost; prints the optimum.",
    )
    o.add_argument("--strut", required=True, metavar="|".join(STRUT_NAMES), help="strut design")
    o.add_argument(
        "--objective",
        required=True,
        choices=("comfort", "tire"),
        help="comfort: a_comf,RMS [m/s^2]; tire: F_tire,RMS [N]",
    )
    o.add_argument(
        "--kp",
        type=positive_float,
        default=40_000.0,
        help="main (static) spring stiffness [N/m] (40000)",
    )
    _add_car_road(o)
    _add_json(o)
    o.set_defaults(handler=_cmd_optimize)

    s = a.add_parser(
        "sweep",
        help="optima over a range of kp: CSV table and PNG plots",
        description="Single-objective optima of each strut at each kp, like thesis "
        "Fig 3.6-3.8 and 3.13-3.14. Writes sweep.csv and sweep_<objective>.png, "
        "sweep_<objective>_params.png into --out.",
    )
    s.add_argument(
        "--struts",
        default="Y1,Y2,Y3,Y4,Y5",
        help="comma-separated strut names (default Y1,Y2,Y3,Y4,Y5)",
    )
    s.add_argument("--objective", default="both", choices=("comfort", "tire", "both"))
    s.add_argument(
        "--kp",
        default=",".join(str(k) for k in range(10_000, 100_001, 10_000)),
        help="comma-separated kp values [N/m] (default 10000,20000,...,100000)",
    )
    s.add_argument("--out", required=True, metavar="DIR", help="output directory")
    _add_car_road(s)
    _add_json(s)
    s.set_defaults(handler=_cmd_sweep)

    q = a.add_parser(
        "pareto",
        help="comfort vs tire-force Pareto fronts: CSV and PNG",
        description="Pareto fronts (epsilon-constraint) of each strut at each kp, "
        "like thesis Fig 3.9, 3.15, 3.16. Writes pareto.csv and pareto_kp<kp>.png "
        "into --out.",
    )
    q.add_argument("--struts", default="Y1,Y2,Y3,Y4,Y5", help="comma-separated strut names")
    q.add_argument("--kp", default="40000", help="comma-separated kp values [N/m] (40000)")
    q.add_argument("--points", type=int, default=15, help="points per front (15)")
    q.add_argument("--out", required=True, metavar="DIR", help="output directory")
    _add_car_road(q)
    _add_json(q)
    q.set_defaults(handler=_cmd_pareto)

    f = a.add_parser(
        "fallback",
        help="passive failsafe damping and current of a vehicle",
        description="For each corner of the config, the constant damping that "
        "minimises a/a* + F/F* (each cost over its own optimum), and the coil "
        "current whose damper-map force best matches it (least squares over "
        "|v| <= --velocity-limit); prints the suggested failsafe current.",
    )
    f.add_argument("--config", required=True, help="vehicle config YAML, e.g. config/sts.yaml")
    g = f.add_argument_group("road (default: class B at 25 m/s)")
    _add_road(g)
    f.add_argument(
        "--velocity-limit",
        type=positive_float,
        default=0.5,
        help="rattle-velocity range |v| of the current fit [m/s] (0.5)",
    )
    _add_json(f)
    f.set_defaults(handler=_cmd_fallback)
