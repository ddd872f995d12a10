"""Ride and handling on the road suite (issue 20): the targets of the default controller,
measured on a suite set, never asserted in a test.

For the chosen set (docs/suite.md: ``--set check`` is the held-out exam, ``--set tune`` the set
parameters were chosen on), every damper variant and both vehicles, it runs each road's passive
front and the controllers (``semiactive sim suite`` through the campaign engine; ``--store``
keeps the runs so an interrupted benchmark resumes) and reports for the shipped default:

  never behind   on every road both gains >= -1 % (comfort at equal RMS tire force, tire force
                 at equal Wk comfort; means over the set's seeds)
  random         comfort gain >= 80 % of the clipped-optimal reference's (the full-state
                 oracle of bench/ride_bound.py, same runs), tire-force gain >= 0
  events         family mean >= +10 % comfort and >= +15 % tire force; no more end-stop time
                 than the road's best passive front point (cost J of suite_report)
  preview        full car, rear corners, random roads: >= +15 % comfort at equal tire force
  one setting    no single passive setting better than the default on both suite-mean axes
  robust         (controller not told) 5 ms latency, noise x10, 200 Hz sensors, sprung mass
                 x0.8 / x1.2, damper x0.9 / x1.1 off its map: never behind relaxes to -3 %

    .venv/bin/python bench/ride.py [--set check|tune] [--json] [--seeds N] [--dampers a,b]
        [--vehicles quarter,full] [--robust-vehicles quarter] [--no-robust] [--workers N]
        [--store DIR] [--out DIR]

Prints one table (and the same figures as JSON with --json); writes figures to --out.
Exit 0 whether or not the targets are met (a missed target is a finding, reported).
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from semiactive.campaign.engine import run_specs
from semiactive.campaign.suite_cli import default_controller, default_controllers
from semiactive.control import damper_model
from semiactive.hil_sim import suite_report
from semiactive.hil_sim.evaluate import CONTROLLER_PRESETS, Perturbation
from semiactive.hil_sim.suite import load_suite

ROBUSTNESS: tuple[tuple[str, Perturbation], ...] = (
    ("latency 5 ms", Perturbation(latency=0.005)),
    ("noise x10", Perturbation(noise_scale=10.0)),
    ("sensors 200 Hz", Perturbation(sensor_rate_hz=200.0)),
    ("mass x0.8", Perturbation(sprung_mass_scale=0.8)),
    ("mass x1.2", Perturbation(sprung_mass_scale=1.2)),
    ("map x0.9", Perturbation(map_scale=0.9)),
    ("map x1.1", Perturbation(map_scale=1.1)),
)
REFERENCE = "clipped_optimal_reference"
NEVER_BEHIND = -1.0
NEVER_BEHIND_ROBUST = -3.0


@dataclass
class Target:
    group: str
    target: str
    value: str
    met: bool | None
    """None: could not be measured (said in ``value``)."""


def _fmt(x: float) -> str:
    return f"{x:+.1f}" if math.isfinite(x) else "nan"


def group_targets(g: suite_report.GroupSummary, subject: str, robust: bool) -> list[Target]:
    label = suite_report.group_label(g)
    out: list[Target] = []
    bound = NEVER_BEHIND_ROBUST if robust else NEVER_BEHIND
    gains = [(r.road, *r.gains(subject)) for r in g.roads]
    gains = [x for x in gains if math.isfinite(x[1]) and math.isfinite(x[2])]
    if not gains:
        return [Target(label, "subject measured", f"no rows of {subject}", None)]
    worst = min(gains, key=lambda x: min(x[1], x[2]))
    behind = [x[0].split("/")[-1] for x in gains if min(x[1], x[2]) < bound]
    out.append(
        Target(
            label,
            f"never behind: both gains >= {bound:g} % on every road",
            f"worst {worst[0].split('/')[-1]} {_fmt(worst[1])}/{_fmt(worst[2])}; "
            f"{len(behind)} of {len(gains)} roads behind"
            + (f" ({', '.join(behind[:6])})" if behind else ""),
            not behind,
        )
    )
    if robust:
        return out
    rand = [r for r in g.roads if r.family == "random"]
    if rand:
        sub = [r.gains(subject) for r in rand]
        ref = [r.gains(REFERENCE) for r in rand]
        c = statistics.fmean(x[0] for x in sub)
        h = statistics.fmean(x[1] for x in sub)
        if all(math.isfinite(x[0]) for x in ref):
            rc = statistics.fmean(x[0] for x in ref)
            frac = c / rc if rc > 0 else math.nan
            out.append(
                Target(
                    label,
                    "random: comfort >= 80 % of the clipped-optimal reference, Ftire >= 0",
                    f"comfort {_fmt(c)} % vs reference {_fmt(rc)} % ({frac:.0%}), "
                    f"Ftire {_fmt(h)} %",
                    bool(frac >= 0.8 and h >= 0.0),
                )
            )
        else:
            out.append(
                Target(
                    label,
                    "random: comfort >= 80 % of the clipped-optimal reference, Ftire >= 0",
                    f"comfort {_fmt(c)} %, Ftire {_fmt(h)} %; reference not run",
                    None,
                )
            )
    ev = [r for r in g.roads if r.family == "event"]
    if ev:
        sub = [r.gains(subject) for r in ev]
        c = statistics.fmean(x[0] for x in sub)
        h = statistics.fmean(x[1] for x in sub)
        more_stop = [
            r.road.split("/")[-1]
            for r in ev
            if subject in r.report.controllers
            and r.report.controllers[subject].end_stop_time.mean
            > (r.best_passive_end_stop if math.isfinite(r.best_passive_end_stop) else 0.0) + 1e-9
        ]
        out.append(
            Target(
                label,
                "events: mean >= +10 % comfort, >= +15 % Ftire, no more end stop than the front",
                f"{_fmt(c)} % / {_fmt(h)} %; more end-stop time on {len(more_stop)} roads"
                + (f" ({', '.join(more_stop[:4])})" if more_stop else ""),
                bool(c >= 10.0 and h >= 15.0 and not more_stop),
            )
        )
    if g.vehicle == "full":
        pv = subject + suite_report.FULL_CAR_ONLY_SUFFIX
        vals = [
            r.rear.controllers[pv].comfort_gain.mean
            for r in rand
            if r.rear is not None and pv in r.rear.controllers
        ]
        out.append(
            Target(
                label,
                "preview: rear corners >= +15 % comfort at equal Ftire on random roads",
                f"{_fmt(statistics.fmean(vals))} % ({pv})" if vals else f"{pv} not run",
                bool(statistics.fmean(vals) >= 15.0) if vals else None,
            )
        )
    dom = g.dominating.get(subject)
    if dom is not None:
        ax = g.controllers_axes[subject]
        best = g.best_passive
        out.append(
            Target(
                label,
                "no single passive setting better on both suite-mean axes",
                f"default Wk/Wk_min {ax.comfort:.3f} F/F_min {ax.handling:.3f}; best single "
                f"setting {best.label if best else '-'} "
                f"({best.comfort:.3f}, {best.handling:.3f}); {len(dom)} dominate"
                if best
                else "no passive settings",
                not dom,
            )
        )
    return out


def format_targets(targets: list[Target]) -> str:
    lines = [f"{'group':34s} {'target':78s} verdict  value", "-" * 150]
    for t in targets:
        verdict = "n/a" if t.met is None else ("MET" if t.met else "MISSED")
        lines.append(f"{t.group:34s} {t.target:78s} {verdict:7s}  {t.value}")
    met = sum(1 for t in targets if t.met)
    measured = sum(1 for t in targets if t.met is not None)
    lines.append(f"targets met: {met} of {measured} measured ({len(targets) - measured} n/a)")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    fitting = [k for k, v in damper_model.DAMPER_VARIANTS.items() if v.fits_thesis]
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--set", dest="suite_set", choices=("tune", "check"), default="check")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.add_argument("--seeds", type=int, default=None, help="first N seeds of the set (default all)")
    p.add_argument(
        "--dampers",
        default=",".join(fitting),
        help=f"damper variants (default: the fits of thesis 5.3: {', '.join(fitting)})",
    )
    p.add_argument("--vehicles", default="quarter,full")
    p.add_argument("--roads", default="", help="only these road stems (comma-separated)")
    p.add_argument("--controllers", default="", help="presets (default: sim suite's default)")
    p.add_argument(
        "--robust-vehicles",
        default="quarter",
        help="vehicles of the robustness runs (default quarter)",
    )
    p.add_argument("--robust-dampers", default=damper_model.DEFAULT_DAMPER_VARIANT)
    p.add_argument("--no-robust", action="store_true", help="skip the robustness runs")
    p.add_argument("--workers", type=int, default=None, help="Dask worker processes")
    p.add_argument(
        "--store",
        type=Path,
        default=None,
        help="campaign table (resumes; default bench-out/ride-SET/store)",
    )
    p.add_argument("--out", type=Path, default=None, help="figures (default bench-out/ride-SET)")
    args = p.parse_args(argv)
    store = args.store or Path(f"bench-out/ride-{args.suite_set}/store")
    out = args.out or Path(f"bench-out/ride-{args.suite_set}")
    suite = load_suite(args.suite_set)
    roads = list(suite.roads)
    if args.roads:
        want = set(args.roads.split(","))
        roads = [r for r in roads if r.name.split("/")[-1] in want]
    seeds = list(suite.seeds)[: args.seeds] if args.seeds else list(suite.seeds)
    subject = default_controller()
    controllers = [c for c in args.controllers.split(",") if c] or default_controllers()
    for c in (subject, REFERENCE):
        if c in CONTROLLER_PRESETS and c not in controllers:
            controllers.append(c)
    dampers = [d for d in args.dampers.split(",") if d]
    vehicles = [v for v in args.vehicles.split(",") if v]
    specs = suite_report.suite_specs(
        roads, seeds, vehicles=vehicles, dampers=dampers, controllers=controllers
    )
    if not args.no_robust:
        rv = [v for v in args.robust_vehicles.split(",") if v]
        rd = [d for d in args.robust_dampers.split(",") if d]
        for _, pert in ROBUSTNESS:
            specs += suite_report.suite_specs(
                roads, seeds, vehicles=rv, dampers=rd, controllers=[subject], perturbation=pert
            )
    specs = list({s.key(): s for s in specs}.values())
    print(
        f"{args.suite_set} set: {len(roads)} roads, {len(seeds)} seeds, {len(specs)} runs",
        file=sys.stderr,
    )
    t0 = time.monotonic()
    c0 = time.process_time()
    progress = not args.json and sys.stderr.isatty()
    rows = run_specs(specs, out=store, workers=args.workers, progress=progress)
    wall = time.monotonic() - t0
    failed = [r for r in rows if r.get("status") != "ok"]
    groups = suite_report.analyse_suite(rows, roads)
    labels = {p.label(): name for name, p in ROBUSTNESS}
    targets: list[Target] = []
    for g in groups:
        robust = g.perturbation != "nominal"
        for t in group_targets(g, subject, robust):
            if robust:
                t.group = f"{t.group} ({labels.get(g.perturbation, g.perturbation)})"
            targets.append(t)
        if not robust:
            label = suite_report.group_label(g)
            suite_report.plot_gains(g, controllers, out / f"suite-gains-{label}.png")
    cpu = sum(float(r.get("cpu_s", 0.0) or 0.0) for r in rows)
    result: dict[str, Any] = {
        "set": args.suite_set,
        "subject": subject,
        "controllers": controllers,
        "roads": [r.name for r in roads],
        "seeds": seeds,
        "runs": len(rows),
        "failed": len(failed),
        "errors": sorted({str(r.get("error")) for r in failed})[:10],
        "wall_s": round(wall, 1),
        "run_cpu_s": round(cpu, 1),
        "client_cpu_s": round(time.process_time() - c0, 1),
        "targets": [asdict(t) for t in targets],
        "groups": suite_report.suite_json(groups),
    }
    if args.json:
        json.dump(result, sys.stdout, indent=2)
        print()
    else:
        nominal = [g for g in groups if g.perturbation == "nominal"]
        print(suite_report.format_suite(nominal, controllers))
        print(format_targets(targets))
        print(
            f"{len(rows)} runs ({len(failed)} failed) in {wall:.0f} s wall, {cpu:.0f} s run CPU; "
            f"figures in {out}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
