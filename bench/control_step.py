"""Time one full control cycle: ``VehicleController.step`` (4 corners: estimator, controller,
inverse damper map) on realistic inputs, at 20 m/s.

    .venv/bin/python bench/control_step.py [--calls N] [--kind KIND] [--preview]
        [--estimator E] [--json]

``--estimator fig45|kalman`` picks ``estimator.kind`` (default fig45).

Prints median, p90, p99 and max [us] per call (target: median <= 50 us); ``--json`` prints the
same figures as one JSON object. The inputs (heave, roll/pitch rates, four travels) are
precomputed so only the controller is timed; a rough-road-like excitation keeps the adaptive
branch and the inverse-map bisection busy.
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import random
import statistics
import sys
import time

from semiactive.config import ControllerConfig, builtin_config_path, load_config
from semiactive.control.pipeline import MODEL_BASED, VehicleController
from semiactive.damper_file import default_damper_map

TARGET_MEDIAN_US = 50.0


def _inputs(n: int, dt: float) -> list[tuple[float, float, float, list[float], float]]:
    rng = random.Random(1)
    out = []
    for k in range(n):
        t = k * dt
        heave = 2.5 * math.sin(2 * math.pi * 1.2 * t) + 1.5 * math.sin(2 * math.pi * 9.0 * t)
        heave += rng.gauss(0.0, 0.5)
        roll = 0.08 * math.sin(2 * math.pi * 0.9 * t) + rng.gauss(0.0, 0.005)
        pitch = 0.05 * math.sin(2 * math.pi * 1.4 * t) + rng.gauss(0.0, 0.005)
        travel = [
            0.015 * math.sin(2 * math.pi * (1.3 + 0.2 * c) * t + c)
            + 0.004 * math.sin(2 * math.pi * 11.0 * t + 2 * c)
            + rng.gauss(0.0, 2e-4)
            for c in range(4)
        ]
        out.append((heave, roll, pitch, travel, t))
    return out


def run(
    calls: int, kind: str, estimator: str = "fig45", preview: bool = False
) -> dict[str, float | int | str]:
    base = load_config(builtin_config_path())
    est = base.controller.estimator.model_copy(update={"kind": estimator})
    co = base.controller.clipped_optimal.model_copy(update={"preview": preview})
    ctl = base.controller.model_copy(update={"kind": kind, "estimator": est, "clipped_optimal": co})
    ControllerConfig.model_validate(ctl.model_dump())  # the kind must exist
    cfg = base.model_copy(update={"controller": ctl})
    vc = VehicleController(cfg, default_damper_map())
    inputs = _inputs(calls, vc.dt)
    step = vc.step
    perf = time.perf_counter_ns
    speed = 20.0  # m/s: VEHICLE_SPEED for the preview (ignored without it)
    for h, r, p, tr, t in inputs[:2000]:  # warm-up
        step(h, r, p, tr, t, speed)
    vc.reset()
    times = []
    gc.collect()
    gc.disable()  # the daemon freezes/collects outside the cycle; time the cycle itself
    try:
        for h, r, p, tr, t in inputs:
            t0 = perf()
            step(h, r, p, tr, t, speed)
            times.append(perf() - t0)
    finally:
        gc.enable()
    us = sorted(x / 1000.0 for x in times)

    def pct(q: float) -> float:
        return us[min(len(us) - 1, int(q * len(us)))]

    return {
        "benchmark": "VehicleController.step",
        "controller": kind + (" + preview" if preview else ""),
        # the model-based laws always run on the Kalman filter (pipeline.MODEL_BASED)
        "estimator": "kalman" if kind in MODEL_BASED else estimator,
        "calls": calls,
        "median_us": round(statistics.median(us), 2),
        "p90_us": round(pct(0.90), 2),
        "p99_us": round(pct(0.99), 2),
        "max_us": round(us[-1], 2),
        "target_median_us": TARGET_MEDIAN_US,
        "python": sys.version.split()[0],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=20000, help="timed calls (default 20000)")
    parser.add_argument(
        "--kind",
        default="clipped_optimal",
        help="controller kind of ControllerConfig (default clipped_optimal, the default law; "
        "the other settings are config/sts.yaml's)",
    )
    parser.add_argument(
        "--preview", action="store_true", help="clipped_optimal with the wheelbase preview"
    )
    parser.add_argument(
        "--estimator", default="fig45", choices=("fig45", "kalman"), help="estimator.kind"
    )
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = parser.parse_args(argv)
    if args.calls < 100:
        parser.error("--calls must be at least 100")
    res = run(args.calls, args.kind, args.estimator, args.preview)
    if args.json:
        print(json.dumps(res))
    else:
        head = f"{res['benchmark']} ({res['controller']}, {res['estimator']}, {res['calls']} calls"
        print(f"{head}, Python {res['python']})")
        print(f"{'median':>8} {'p90':>8} {'p99':>8} {'max':>8}   [us per call]")
        print(" ".join(f"{res[k]:8.2f}" for k in ("median_us", "p90_us", "p99_us", "max_us")))
        ok = float(res["median_us"]) <= TARGET_MEDIAN_US
        print(f"target median <= {TARGET_MEDIAN_US:g} us: {'met' if ok else 'NOT met'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
