"""What physics allows on random roads, beside what each controller reaches (issue 20 item 5).

Per random road of the chosen set of the road suite (hil_sim.suite.load_suite: family
``random``, ISO 8608 classes A-E and the synthetic "measured" class C file road, docs/suite.md),
for the quarter car of config/sts.yaml:

* Lyapunov (analysis.ride_bound, exact H2 with the Wk states, on the w = 2 road of Eq 2.27 of
  the road's class and speed; the suite's roads are spectral with the two slopes of Eq 2.24, so
  the absolute Lyapunov figures are of a slightly different road): the linear passive front, the
  fully active full-state LQR bound and, by a simulation of the linear car, the ideal clipped
  LQR (no lag) and the clipped LQR with a 10 ms lag on the yield force -- as comfort gains at
  equal RMS tire force against the passive front at the thesis's compromise, c = 1500, 2000,
  2500 N s/m. For a w = 2 road these gains do not depend on the class or the speed;
* in the simulator (the campaign engine, as bench/ride.py): the passive front (constant
  currents and linear emulations), the clipped-optimal reference -- the LQR matched to the
  c = 2000 N s/m tire force, on the TRUE states, through the inverse map, the amplifier and the
  coil lag (hil_sim.reference) -- and each controller, with its comfort and tire-force gains
  against the front and the fraction of the reference's comfort gain it reaches.

    nice -n 10 .venv/bin/python bench/ride_bound.py [--set tune|check] [--seeds N] [--quick]
        [--controllers a,b] [--workers N] [--store DIR] [--json]

Exit 0 whatever the figures (a finding, not a test).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from semiactive.analysis import ride_bound as rb
from semiactive.campaign.engine import run_specs
from semiactive.config import builtin_config_path, load_config
from semiactive.hil_sim import front
from semiactive.hil_sim.evaluate import (
    CONTROLLER_PRESETS,
    PASSIVE_PRESETS,
    REFERENCE_PRESET,
    RunSpec,
)
from semiactive.hil_sim.suite import load_suite
from semiactive.hil_sim.suite_report import FULL_CAR_ONLY_SUFFIX

QUICK_DURATION_S = 6.0
"""Simulated time of each road in a --quick run [s] (the suite's roads last 20 s)."""
REFERENCE_DAMPING = 2000.0
"""The reference LQR is matched to this passive damper's tire force [N s/m] (the compromise)."""
LYAPUNOV_DAMPINGS = (1000.0, 1500.0, 2000.0, 2500.0, 3000.0, 4000.0)
NOT_CONTROLLERS = (*PASSIVE_PRESETS, "passive", REFERENCE_PRESET)


@dataclass
class Physics:
    """The road-independent Lyapunov figures at one compromise damping [%]."""

    damping: float
    active_wk: float
    active_plain: float
    clipped_ideal_wk: float
    clipped_ideal_plain: float
    clipped_lag_plain: float


def physics(car: rb.LinearQuarterCar, quick: bool) -> tuple[list[Physics], float]:
    """Gains of the bounds at each compromise damping; and the reference's tire weight."""
    q = rb.class_intensity("C", 15.0)  # any road: gains scale
    run = rb.ClippedRun(5.0, paths=16, dt=5e-4) if quick else rb.ClippedRun(20.0, paths=64)
    front_ = rb.pareto(rb.passive_sweep(car, q))
    out = []
    for c in rb.COMPROMISE_DAMPINGS:
        p = rb.passive_rms(car, c, q)
        gains: dict[str, float] = {}
        for weighting in ("wk", "plain"):
            r = rb.matched_tire_weight(car, p.tire_force, q, weighting=weighting)
            g = rb.lqr_gain_wk(car, r) if weighting == "wk" else rb.lqr_gain_plain(car, r)
            gains[f"active_{weighting}"] = rb.comfort_gain(front_, rb.closed_loop_rms(car, g, q))
            ideal = rb.simulate_clipped(car, g, q, run)
            gains[f"clipped_ideal_{weighting}"] = rb.comfort_gain(front_, ideal.rms)
            if weighting == "plain":
                lag = rb.simulate_clipped(car, g, q, run, lag=rb.YieldLag())
                gains["clipped_lag_plain"] = rb.comfort_gain(front_, lag.rms)
        out.append(Physics(c, **gains))
    p_ref = rb.passive_rms(car, REFERENCE_DAMPING, q)
    return out, rb.matched_tire_weight(car, p_ref.tire_force, q, weighting="plain")


@dataclass(frozen=True)
class RandomRoad:
    """A random road of the suite: its scenario file, ISO 8608 class and speed [m/s]."""

    name: str
    scenario: str
    road_class: str
    speed: float


def random_roads(road_set: str, quick: bool, directory: Path) -> tuple[list[RandomRoad], list[int]]:
    """The suite's random roads (family ``random``, quarter car) and the set's seeds.

    The class is the case kind's last letter (``iso8608-C``, ``measured-C``). ``quick`` keeps
    the ISO 8608 roads only, copied into ``directory`` with ``duration`` cut to
    :data:`QUICK_DURATION_S`."""
    import yaml

    suite = load_suite(road_set)
    out = []
    for road in suite.roads:
        kind = road.case[0]
        if road.family != "random" or "quarter" not in road.vehicles:
            continue
        if quick and not kind.startswith("iso8608-"):
            continue
        path = road.path
        if quick:
            data = yaml.safe_load(road.path.read_text())
            data["duration"] = QUICK_DURATION_S
            directory.mkdir(parents=True, exist_ok=True)
            path = directory / f"{road_set}-{road.path.stem}-quick.yaml"
            text = yaml.safe_dump(data, sort_keys=False)
            if not path.exists() or path.read_text() != text:
                path.write_text(text)
        out.append(RandomRoad(road.name, str(path), kind.rsplit("-", 1)[-1], road.case[1]))
    return out, list(suite.seeds)


def default_controllers() -> list[str]:
    """Every non-passive preset that runs on the quarter car (not the full-car-only ones)."""
    return [
        k
        for k in CONTROLLER_PRESETS
        if k not in NOT_CONTROLLERS
        and k != "current_schedule"
        and not k.endswith(FULL_CAR_ONLY_SUFFIX)
    ]


def all_specs(
    roads: list[RandomRoad], seeds: list[int], controllers: list[str], ref_w: float
) -> list[RunSpec]:
    specs: list[RunSpec] = []
    for road in roads:
        path = road.scenario
        specs += front.front_specs(path, "quarter", "default", seeds, controllers)
        specs += [RunSpec(path, "quarter", "default", REFERENCE_PRESET, ref_w, s) for s in seeds]
    return specs


def lyapunov_front(car: rb.LinearQuarterCar, cls: str, speed: float) -> list[dict[str, float]]:
    q = rb.class_intensity(cls, speed)
    out = []
    for c in LYAPUNOV_DAMPINGS:
        r = rb.passive_rms(car, c, q)
        out.append({"damping": c, **asdict(r)})
    return out


def road_rows(rep: front.FrontReport) -> list[dict[str, Any]]:
    ref = rep.controllers.get(REFERENCE_PRESET)
    ref_gain = ref.comfort_gain.mean if ref is not None else math.nan
    rows = []
    for name, d in rep.controllers.items():
        frac = d.comfort_gain.mean / ref_gain if ref_gain > 0.0 else math.nan
        rows.append(
            {
                "controller": name,
                "comfort_wk": d.comfort.mean,
                "tire_force": d.handling.mean,
                "comfort_gain": d.comfort_gain.mean,
                "comfort_gain_std": d.comfort_gain.std,
                "tire_force_gain": d.handling_gain.mean,
                "tire_force_gain_std": d.handling_gain.std,
                "fraction_of_reference": frac,
                "at_end": d.comfort_gain_at_end + d.handling_gain_at_end,
            }
        )
    rows.sort(key=lambda r: (r["controller"] != REFERENCE_PRESET, -r["comfort_gain"]))
    return rows


def format_report(result: dict[str, Any]) -> str:
    lines = [
        "What physics allows (Lyapunov / linear car, w = 2 road; the same % on every road):",
        f"{'passive c':>10s} {'active Wk-LQR':>14s} {'active LQR':>11s} {'clipped Wk-LQR':>15s}"
        f" {'clipped LQR':>12s} {'LQR 10 ms lag':>14s}   (comfort gain at equal tire force, %)",
    ]
    for p in result["physics"]:
        lines.append(
            f"{p['damping']:10.0f} {p['active_wk']:14.1f} {p['active_plain']:11.1f} "
            f"{p['clipped_ideal_wk']:15.1f} {p['clipped_ideal_plain']:12.1f} "
            f"{p['clipped_lag_plain']:14.1f}"
        )
    lines.append(
        f"reference in the simulator: LQR tire weight {result['reference_tire_weight']:.3g} 1/N^2 "
        f"(active tire force of c = {REFERENCE_DAMPING:g} N s/m), travel weight "
        f"{rb.DEFAULT_TRAVEL_WEIGHT:.4g} 1/m^2, true states, coil inverse"
    )
    for road in result["roads"]:
        lines.append("")
        lines.append(f"== {road['road']}  (seeds {', '.join(map(str, result['seeds']))})")
        lines.append(
            "Lyapunov passive front: "
            + ", ".join(
                f"{p['damping']:g} ({p['comfort_wk']:.3f} m/s^2, {p['tire_force']:.0f} N, "
                f"{1000 * p['travel']:.1f} mm)"
                for p in road["lyapunov_front"]
            )
        )
        lines.append("simulated passive front: " + ", ".join(road["simulated_front"]))
        lines.append(
            f"{'controller':26s} {'Wk m/s^2':>9s} {'Ftire N':>8s} {'comfort gain %':>16s} "
            f"{'Ftire gain %':>15s} {'of reference':>12s}"
        )
        for r in road["controllers"]:
            mark = "*" if r["at_end"] else " "
            frac = r["fraction_of_reference"]
            lines.append(
                f"{r['controller']:26s} {r['comfort_wk']:9.3f} {r['tire_force']:8.0f} "
                f"{r['comfort_gain']:+8.1f} ± {r['comfort_gain_std']:4.1f} "
                f"{r['tire_force_gain']:+7.1f} ± {r['tire_force_gain_std']:4.1f}{mark}"
                f"{'' if not math.isfinite(frac) else f'{100 * frac:11.0f} %'}"
            )
    lines.append("")
    lines.append(
        "gains: mean ± std over seeds against each seed's simulated passive front (+ = beyond "
        "it); * = outside the front's range on some seed; 'of reference' = comfort gain / the "
        "reference's comfort gain"
    )
    return "\n".join(lines)


def _clean(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_clean(x) for x in v]
    return v


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--set", dest="road_set", choices=("tune", "check"), default="tune")
    p.add_argument("--seeds", type=int, default=None, help="seeds of the set to use (default 6)")
    p.add_argument("--controllers", default=None,
                   help="comma-separated presets (default: every non-passive preset)")  # fmt: skip
    quick = f"ISO 8608 roads cut to {QUICK_DURATION_S:g} s, 2 seeds (a smoke run)"
    p.add_argument("--quick", action="store_true", help=quick)
    p.add_argument("--workers", type=int, default=None, help="Dask worker processes")
    p.add_argument("--store", type=Path, default=Path("bench-out/ride-bound-store"),
                   help="campaign table of the runs (resumes)")  # fmt: skip
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = p.parse_args(argv)
    roads, set_seeds = random_roads(
        args.road_set, args.quick, args.store.parent / "ride-bound-quick-roads"
    )
    n_seeds = args.seeds if args.seeds is not None else (2 if args.quick else len(set_seeds))
    if not 1 <= n_seeds <= len(set_seeds):
        p.error(f"--seeds must be 1..{len(set_seeds)} (got {n_seeds})")
    controllers = (
        default_controllers()
        if args.controllers is None
        else [c for c in args.controllers.split(",") if c]
    )
    unknown = [c for c in controllers if c not in CONTROLLER_PRESETS or c in NOT_CONTROLLERS]
    if unknown:
        p.error(
            f"not a controller preset: {', '.join(unknown)} (choose from "
            f"{', '.join(default_controllers())})"
        )
    seeds = set_seeds[:n_seeds]
    car = rb.LinearQuarterCar.of_corner(load_config(builtin_config_path()).vehicle.corner("fl"))

    t0 = time.monotonic()
    phys, ref_w = physics(car, args.quick)
    specs = all_specs(roads, seeds, controllers, ref_w)
    progress = not args.json and sys.stderr.isatty()
    rows = run_specs(specs, out=args.store, workers=args.workers, progress=progress)
    failed = [r for r in rows if r.get("status") != "ok"]
    reports = {r.scenario: r for r in front.analyse(rows, parts=[""])}
    result: dict[str, Any] = {
        "set": args.road_set,
        "seeds": seeds,
        "quick": args.quick,
        "physics": [asdict(x) for x in phys],
        "reference_tire_weight": ref_w,
        "roads": [],
        "runs": len(rows),
        "failed": len(failed),
    }
    for road in roads:
        rep = reports.get(road.scenario)
        if rep is None:
            continue
        result["roads"].append(
            {
                "road": f"{road.name} (class {road.road_class} at {road.speed:g} m/s)",
                "scenario": road.scenario,
                "lyapunov_front": lyapunov_front(car, road.road_class, road.speed),
                "simulated_front": [
                    f"{pt.label} ({pt.comfort.mean:.3f}, {pt.handling.mean:.0f} N)"
                    for pt in rep.front_points()
                ],
                "controllers": road_rows(rep),
            }
        )
    result["wall_s"] = round(time.monotonic() - t0, 1)
    if args.json:
        json.dump(_clean(result), sys.stdout, indent=2)
        print()
    else:
        print(format_report(result))
        print(f"{len(rows)} runs ({len(failed)} failed) in {result['wall_s']:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
