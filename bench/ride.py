"""Ride and handling against the passive front (issue "Ride and handling against the passive
front"): the targets of the adaptive controller, measured, never asserted in a test.

For every damper variant, vehicle (quarter car, full car) and scenario (rough: ISO class A then
C at 15 m/s; bump: 6 cm x 1.5 m at 10 m/s) it runs the passive front -- every constant current
0-4.2 A in 0.1 A steps and every linear emulation 500-8000 N s/m -- and the controllers on the
same --seeds road/noise seeds (default 6), through the campaign engine (Dask LocalCluster of
--workers processes; --store keeps the runs, so an interrupted benchmark resumes), and checks
(means over seeds, seed-by-seed distances to each seed's front):

  rough   adaptive comfort (Wk RMS) >= 10 % better than the front at equal RMS tire force,
          and its tire force not worse than the front at equal comfort (gain >= 0);
  bump    adaptive RMS tire force >= 15 % better than the front at equal Wk comfort, and no
          end-stop contact;
  robust  both margins keep their sign (> 0: beyond the front) with 5 ms latency, sensor noise
          x0 and x10, IMU/travel at 200 Hz, sprung mass x0.8 and x1.2 (controller not told) and
          the true damper 10 % off its map (x0.9, x1.1). Perturbations of the car itself
          (mass, damper) get their own front (a passive damper feels them too); the others
          are measured against the nominal front (constant currents do not see sensors).

    .venv/bin/python bench/ride.py [--json] [--seeds N] [--dampers a,b] [--vehicles quarter,full]
                                   [--robust-vehicles quarter] [--workers N] [--store DIR]

Prints one table (and the same figures as JSON with --json); writes the front figures to --out.
Exit 0 whether or not the targets are met (a missed target is a finding, reported).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from semiactive.campaign.engine import run_specs
from semiactive.control import damper_model
from semiactive.hil_sim import front
from semiactive.hil_sim.evaluate import CONTROLLER_PRESETS, Perturbation, RunSpec

SUBJECT = "adaptive"
"""The controller the targets are about (the shipped law)."""

ROBUSTNESS: tuple[tuple[str, Perturbation], ...] = (
    ("latency 5 ms", Perturbation(latency=0.005)),
    ("noise x0", Perturbation(noise_scale=0.0)),
    ("noise x10", Perturbation(noise_scale=10.0)),
    ("sensors 200 Hz", Perturbation(sensor_rate_hz=200.0)),
    ("mass x0.8", Perturbation(sprung_mass_scale=0.8)),
    ("mass x1.2", Perturbation(sprung_mass_scale=1.2)),
    ("map x0.9", Perturbation(map_scale=0.9)),
    ("map x1.1", Perturbation(map_scale=1.1)),
)

SCENARIOS = ("rough", "bump")


@dataclass
class Check:
    scenario: str
    vehicle: str
    damper: str
    condition: str
    controller: str
    comfort_gain: float
    comfort_std: float
    handling_gain: float
    handling_std: float
    end_stop_time: float
    target: str
    met: bool


def controllers() -> list[str]:
    names = ["adaptive", "adaptive_literal", "adaptive_kalman", "skyhook", "groundhook"]
    names += [k for k in ("skyhook_groundhook", "skyhook_add", "lqr") if k in CONTROLLER_PRESETS]
    return names


def all_specs(args: argparse.Namespace) -> list[RunSpec]:
    seeds = list(range(1, args.seeds + 1))
    specs: list[RunSpec] = []
    for damper in args.dampers:
        for vehicle in args.vehicles:
            for scenario in SCENARIOS:
                specs += front.front_specs(scenario, vehicle, damper, seeds, controllers())
                for _, p in ROBUSTNESS:
                    own_front = vehicle in args.robust_vehicles and damper in args.robust_dampers
                    if p.changes_plant() and not own_front:
                        continue  # a front of its own per perturbed car: CPU, see --help
                    if p.changes_plant():
                        specs += front.front_specs(
                            scenario, vehicle, damper, seeds, [SUBJECT], perturbation=p
                        )
                    else:  # the nominal front's passive runs are shared
                        specs += [
                            RunSpec(scenario, vehicle, damper, SUBJECT, None, s, p) for s in seeds
                        ]
    # one copy of each run (the nominal passive runs appear once per group)
    return list({s.key(): s for s in specs}.values())


def _gain_check(rep: front.FrontReport, condition: str, name: str, robust: bool) -> Check | None:
    d = rep.controllers.get(name)
    if d is None:
        return None
    c, h = d.comfort_gain.mean, d.handling_gain.mean
    if name != SUBJECT:
        target, met = "(reported)", True
    elif robust:
        target, met = "comfort > 0 and Ftire > 0", c > 0.0 and h > 0.0
    elif rep.scenario == "rough":
        target, met = "comfort >= 10 %, Ftire >= 0", c >= 10.0 and h >= 0.0
    else:
        target = "Ftire >= 15 %, no end stop"
        met = h >= 15.0 and not (d.end_stop_time.mean > 0.0)
    return Check(
        rep.scenario, rep.vehicle, rep.damper, condition, name, c, d.comfort_gain.std, h,
        d.handling_gain.std, d.end_stop_time.mean, target, met,
    )  # fmt: skip


def checks(reports: list[front.FrontReport]) -> list[Check]:
    labels = {p.label(): name for name, p in ROBUSTNESS}
    out: list[Check] = []
    for rep in reports:
        if rep.part:
            continue  # per-segment fronts are in the figures and the JSON
        robust = rep.perturbation != "nominal"
        condition = labels.get(rep.perturbation, rep.perturbation)
        for name in rep.controllers if not robust else [SUBJECT]:
            c = _gain_check(rep, condition, name, robust)
            if c is not None:
                out.append(c)
    return out


def format_table(rows: list[Check], seeds: int) -> str:
    head = (
        f"{'scenario':8s} {'vehicle':8s} {'damper':8s} {'condition':15s} {'controller':19s}"
        f" {'comfort gain %':>15s} {'Ftire gain %':>15s} {'end stop s':>10s}  target"
    )
    lines = [
        f"distance to the passive front, mean ± std over {seeds} seeds "
        "(+ = beyond the front; comfort at equal RMS tire force, tire force at equal Wk comfort)",
        head,
        "-" * len(head),
    ]
    for r in rows:
        verdict = "" if r.target == "(reported)" else ("MET" if r.met else "MISSED")
        lines.append(
            f"{r.scenario:8s} {r.vehicle:8s} {r.damper:8s} {r.condition:15s} {r.controller:19s}"
            f" {r.comfort_gain:+8.1f} ± {r.comfort_std:4.1f} {r.handling_gain:+8.1f} ± "
            f"{r.handling_std:4.1f} {r.end_stop_time:10.3f}  "
            f"{'' if r.target == '(reported)' else r.target + ': ' + verdict}"
        )
    subject = [r for r in rows if r.controller == SUBJECT]
    met = sum(r.met for r in subject)
    lines.append(f"targets met: {met} of {len(subject)}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    fitting = [k for k, v in damper_model.DAMPER_VARIANTS.items() if v.fits_thesis]
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.add_argument("--seeds", type=int, default=6, help="road/noise seeds (default 6)")
    p.add_argument("--dampers", default=",".join(fitting),
                   help="damper variants (default: every variant that fits thesis 5.3: "
                   f"{', '.join(fitting)})")  # fmt: skip
    p.add_argument("--vehicles", default="quarter,full")
    p.add_argument("--robust-vehicles", default="quarter",
                   help="vehicles whose mass/map perturbations get their own front (default "
                   "quarter; each is a whole front more); latency, noise and sensor-rate "
                   "perturbations run on every vehicle")  # fmt: skip
    p.add_argument("--robust-dampers", default=damper_model.DEFAULT_DAMPER_VARIANT,
                   help="damper variants whose mass/map perturbations get their own front "
                   "(default: the default variant)")  # fmt: skip
    p.add_argument("--workers", type=int, default=None, help="Dask worker processes")
    p.add_argument("--store", type=Path, default=Path("bench-out/ride-store"),
                   help="campaign table of the runs (resumes)")  # fmt: skip
    p.add_argument("--out", type=Path, default=Path("bench-out/ride"), help="figures")
    args = p.parse_args(argv)
    args.dampers = [d for d in args.dampers.split(",") if d]
    args.vehicles = [v for v in args.vehicles.split(",") if v]
    args.robust_vehicles = [v for v in args.robust_vehicles.split(",") if v]
    args.robust_dampers = [v for v in args.robust_dampers.split(",") if v]
    specs = all_specs(args)
    t0 = time.monotonic()
    progress = not args.json and sys.stderr.isatty()
    rows = run_specs(specs, out=args.store, workers=args.workers, progress=progress)
    wall = time.monotonic() - t0
    failed = [r for r in rows if r.get("status") != "ok"]
    reports = front.analyse(rows)
    for rep in reports:
        front.plot_front(rep, args.out / front.plot_name(rep))
    table = checks(reports)
    result: dict[str, Any] = {
        "runs": len(rows),
        "failed": len(failed),
        "wall_s": round(wall, 1),
        "seeds": args.seeds,
        "checks": [vars(c) for c in table],
        "targets_met": sum(c.met for c in table if c.controller == SUBJECT),
        "targets": sum(1 for c in table if c.controller == SUBJECT),
        "fronts": front.front_json(reports),
    }
    if args.json:
        json.dump(result, sys.stdout, indent=2)
        print()
    else:
        print(format_table(table, args.seeds))
        print(f"{len(rows)} runs ({len(failed)} failed) in {wall:.0f} s; figures in {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
