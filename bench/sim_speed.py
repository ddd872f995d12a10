"""How many times faster than real time the offline closed loop runs (semiactive.hil_sim).

Runs ``simulate()`` -- sensors, controller of the control core, amplifier contract, plant and
recording, everything of one control cycle at 1 kHz -- on the rough scenario for
--seconds of simulated time and prints simulated time / elapsed time for

  quarter   the quarter car with one CornerPipeline (targets: >= 100x),
  full      the 7-DOF full car with the VehicleController, four corners (target >= 25x),

for the passive (constant current) and the adaptive controller, with the share of one cycle
spent in the parts (plant, sensors, amplifier, controller) measured separately, ``other`` =
what the loop spends besides them (recording, glue, and the parts running slower inside the
full loop than alone: caches), and ``setup`` = the fixed cost of a run (road tracks, arrays;
included in the speed). Speeds are the median of --repeats runs, from CPU time of this
process (``time.process_time``) so that other load on a shared machine does not count;
wall-clock figures are printed too.

    .venv/bin/python bench/sim_speed.py [--json] [--seconds S] [--repeats N] [--strict]

``--strict`` exits 1 when a target is missed (default: report only).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections.abc import Callable
from typing import Any

from semiactive.config import builtin_config_path, load_config
from semiactive.control.damper_model import MRDamperCharacteristic
from semiactive.control.pipeline import CornerPipeline, VehicleController
from semiactive.damper_file import default_damper_map
from semiactive.hil_sim.amplifier import SimAmplifier
from semiactive.hil_sim.plant import FullCar, QuarterCar
from semiactive.hil_sim.scenario import load_scenario
from semiactive.hil_sim.sensors import SensorConfig, SensorSuite
from semiactive.hil_sim.simulate import simulate, with_controller

TARGETS = {"quarter": 100.0, "full": 25.0}


def _per_call_us(fn: Callable[[int], None], n: int) -> float:
    t0 = time.process_time()
    fn(n)
    return (time.process_time() - t0) / n * 1e6


def _parts(vehicle: str, controller: str, n: int = 5000) -> dict[str, float]:
    """Cost of each part of one control cycle [us of CPU]."""
    cfg = with_controller(load_config(builtin_config_path()), controller)
    dmap = default_damper_map()
    damper = MRDamperCharacteristic()
    dt = 1e-3
    corners = ["fl"] if vehicle == "quarter" else ["fl", "fr", "rl", "rr"]
    nc = len(corners)
    plant: QuarterCar | FullCar = (
        QuarterCar(cfg.vehicle.corner("fl"), damper)
        if vehicle == "quarter"
        else FullCar(cfg.vehicle, damper)
    )
    suite = SensorSuite(SensorConfig(), nc)
    amp = SimAmplifier(cfg.amplifier, corners)
    road, cur = [0.001] * nc, [1.3] * nc

    def plant_run(m: int) -> None:
        for _ in range(m):
            plant.step(dt, road, cur)

    def sensor_run(m: int) -> None:
        for k in range(m):
            suite.update(k * dt, plant)

    def amp_run(m: int) -> None:
        drive = amp.drive  # command and output at the same time: what simulate() does
        for k in range(m):
            drive(k * dt, [1.0 + 0.001 * (k % 7)] * nc)

    if vehicle == "quarter":
        pipe = CornerPipeline(cfg.vehicle.corner("fl"), cfg.controller, dmap, dt)

        def ctl_run(m: int) -> None:
            for k in range(m):
                pipe.step(0.1 * (k % 5), 0.001 * (k % 3), k * dt)

    else:
        vc = VehicleController(cfg, dmap, dt)

        def ctl_run(m: int) -> None:
            tr = [0.001, -0.001, 0.002, 0.0]
            for k in range(m):
                vc.step(0.1 * (k % 5), 0.01, -0.01, tr, k * dt)

    return {
        "plant_us": _per_call_us(plant_run, n),
        "sensors_us": _per_call_us(sensor_run, n),
        "amplifier_us": _per_call_us(amp_run, n),
        "controller_us": _per_call_us(ctl_run, n),
    }


def measure(vehicle: str, controller: str, seconds: float, repeats: int) -> dict[str, Any]:
    cfg = load_config(builtin_config_path())
    scenario = load_scenario("rough").model_copy(update={"duration": seconds})
    cpu, wall = [], []
    # untimed warm-up: imports and the damper map's first load are not the loop's speed
    simulate(cfg, scenario.model_copy(update={"duration": 0.5}), vehicle, controller=controller)  # type: ignore[arg-type]
    for _ in range(repeats):
        t0, w0 = time.process_time(), time.perf_counter()
        simulate(cfg, scenario, vehicle, controller=controller)  # type: ignore[arg-type]
        cpu.append(time.process_time() - t0)
        wall.append(time.perf_counter() - w0)
    speed = seconds / statistics.median(cpu)
    parts = _parts(vehicle, controller)
    # the fixed cost of a run (road tracks, arrays), whatever its length
    t0 = time.process_time()
    simulate(cfg, scenario.model_copy(update={"duration": 0.001}), vehicle, controller=controller)  # type: ignore[arg-type]
    setup = time.process_time() - t0
    cycles = seconds * cfg.controller.rate_hz
    cycle_us = 1e6 * statistics.median(cpu) / cycles
    return {
        "vehicle": vehicle,
        "controller": controller,
        "simulated_s": seconds,
        "realtime_factor": speed,
        "realtime_factor_wall": seconds / statistics.median(wall),
        "cycle_us": cycle_us,
        **parts,
        "setup_ms": 1e3 * setup,
        "other_us": cycle_us - sum(parts.values()) - 1e6 * setup / cycles,
        "target": TARGETS[vehicle],
        "meets_target": speed >= TARGETS[vehicle],
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    ap.add_argument(
        "--seconds", type=float, default=40.0, help="simulated time per run [s] (rough: 40)"
    )
    ap.add_argument("--repeats", type=int, default=2, help="runs per figure (median)")
    ap.add_argument("--strict", action="store_true", help="exit 1 if a target is missed")
    args = ap.parse_args(argv)
    rows = [
        measure(v, c, args.seconds, args.repeats)
        for v in ("quarter", "full")
        for c in ("passive", "adaptive")
    ]
    if args.json:
        print(json.dumps({"results": rows}, indent=2))
    else:
        print(
            f"{'vehicle':8s} {'controller':10s} {'x real time':>12s} {'(wall)':>8s} "
            f"{'cycle us':>9s} {'plant':>7s} {'sensors':>8s} {'amp':>6s} {'ctrl':>6s} "
            f"{'other':>6s} {'setup ms':>8s} target"
        )
        for r in rows:
            print(
                f"{r['vehicle']:8s} {r['controller']:10s} {r['realtime_factor']:12.1f} "
                f"{r['realtime_factor_wall']:8.1f} {r['cycle_us']:9.1f} {r['plant_us']:7.1f} "
                f"{r['sensors_us']:8.1f} {r['amplifier_us']:6.1f} {r['controller_us']:6.1f} "
                f"{r['other_us']:6.1f} {r['setup_ms']:8.1f} "
                f">= {r['target']:g}x {'ok' if r['meets_target'] else 'MISSED'}"
            )
    missed = [r for r in rows if not r["meets_target"]]
    return 1 if args.strict and missed else 0


if __name__ == "__main__":
    sys.exit(main())
