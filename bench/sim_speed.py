"""How many times faster than real time the offline closed loop runs (semiactive.hil_sim).

Runs ``simulate()`` -- sensors, controller of the control core, amplifier contract, plant and
recording, everything of one control cycle at 1 kHz -- on the rough scenario for
--seconds of simulated time and prints simulated time / elapsed time for

  quarter   the quarter car with one CornerPipeline (targets: >= 100x),
  full      the 7-DOF full car with the VehicleController, four corners (target >= 25x),

for the passive (constant current), the adaptive, the linear and the default
(``clipped_optimal``) controller, with the share of one cycle
spent in the parts (plant, sensors, amplifier, controller) measured separately, ``other`` =
what the loop spends besides them (recording, glue, and the parts running slower inside the
full loop than alone: caches), and ``setup`` = the fixed cost of a run (road tracks, arrays;
included in the speed). Speeds are the median of --repeats runs, from CPU time of this
process (``time.process_time``) so that other load on a shared machine does not count;
wall-clock figures are printed too.

    .venv/bin/python bench/sim_speed.py [--json] [--seconds S] [--repeats N] [--strict]

``--strict`` exits 1 when a target is missed (default: report only).

Batched simulator (``semiactive.hil_sim.batch``, issue 21; needs the ``sim`` extra): N runs of
the same road length (different settings of ``linear`` and ``constant_current``, and the
default controller ``clipped_optimal`` with the shipped settings; 8 different seeds) in one
``simulate_batch`` call recording what a campaign records, everything counted (roads, noise,
packing, the kernel, the result arrays): throughput = runs x simulated seconds
per CPU second, for N = 1, 64, 256 (``--batch-sizes``). Beside it, in the same process, the
single-run reference figures above and a ``solve_ivp`` peer: ``scipy.integrate.solve_ivp``
(RK45, rtol 1e-6, atol 1e-9, max_step 1 ms so that it follows the road samples) on the Table
4.1 quarter car with a clipped skyhook (``-sky_damping zs'`` where it is dissipative, else 0,
limited to the MR damper's 3 kN) in the right-hand side, on the same road. Issue 21's targets
(reported, not asserted): quarter car batch >= 2000x real time per core, full car >= 500x, the
batch >= 100x the peer, a single batched run no slower than the reference.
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
BATCH_TARGETS = {"quarter": 2000.0, "full": 500.0}
"""Issue 21: runs x simulated s per CPU s of a batch of >= 256."""
PEER_RATIO_TARGET = 100.0
PEER_FORCE_LIMIT_N = 3000.0
"""|Fd| limit of the peer's skyhook: the MR damper's force at 4.2 A, 1.5 m/s (Fig 5.5)."""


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


def _batch_runs(vehicle: str, controller: str, seconds: float, n: int) -> list[Any]:
    from semiactive.hil_sim.batch import BatchRun

    cfg = load_config(builtin_config_path())
    base = load_scenario("rough").model_copy(update={"duration": seconds})
    roads = [base.model_copy(update={"seed": 1 + k}) for k in range(8)]
    runs = []
    for k in range(n):
        if controller == "linear":
            c = with_controller(cfg, "linear", linear_damping=500.0 + 7500.0 * (k % 15) / 14)
        elif controller == "clipped_optimal":  # the default law as shipped (Kalman estimator)
            c = with_controller(cfg, "clipped_optimal")
        else:
            c = with_controller(cfg, "constant_current", constant_current=0.1 * (k % 43))
        runs.append(BatchRun(c, roads[k % len(roads)], vehicle))  # type: ignore[arg-type]
    return runs


def measure_batch(vehicle: str, controller: str, seconds: float, n: int) -> dict[str, Any]:
    """Throughput of one ``simulate_batch`` call of ``n`` runs (see the module doc)."""
    from semiactive.hil_sim.batch import METRIC_CHANNELS, simulate_batch

    # untimed warm-up: numba's cached machine code is loaded on the first call
    simulate_batch(_batch_runs(vehicle, controller, 0.05, 1), channels=METRIC_CHANNELS)
    runs = _batch_runs(vehicle, controller, seconds, n)
    t0, w0 = time.process_time(), time.perf_counter()
    simulate_batch(runs, channels=METRIC_CHANNELS, use_kernel=True)
    cpu, wall = time.process_time() - t0, time.perf_counter() - w0
    throughput = n * seconds / cpu
    return {
        "vehicle": vehicle,
        "controller": controller,
        "runs": n,
        "simulated_s": seconds,
        "cpu_s": cpu,
        "wall_s": wall,
        "throughput": throughput,
        "cpu_ms_per_run": 1e3 * cpu / n,
        "cycle_us": 1e6 * cpu / (n * seconds * 1000.0),
        "target": BATCH_TARGETS[vehicle] if n >= 256 else None,
    }


def measure_peer(seconds: float) -> dict[str, Any]:
    """The solve_ivp peer on the quarter car (see the module doc): x real time per CPU s."""
    import numpy as np
    from scipy.integrate import solve_ivp

    from semiactive.hil_sim.simulate import road_heights

    cfg = load_config(builtin_config_path())
    scenario = load_scenario("rough").model_copy(update={"duration": seconds})
    corner = cfg.vehicle.corner("fl")
    ms, mu = corner.sprung_mass, corner.unsprung_mass
    kp, kt = corner.spring_stiffness, corner.tire_stiffness
    c_sky = cfg.controller.sky_damping
    t_road = np.arange(round(seconds * 1000) + 1) * 1e-3
    road = road_heights(cfg, ["fl"], scenario, t_road)[:, 0]
    interp = np.interp

    def rhs(t: float, y: Any) -> list[float]:
        zs, vs, zu, vu = y
        zr = float(interp(t, t_road, road))
        fd = -c_sky * vs if vs * (vs - vu) > 0.0 else 0.0  # clipped skyhook (Eq 2.29)
        fd = max(-PEER_FORCE_LIMIT_N, min(PEER_FORCE_LIMIT_N, fd))
        fs = -kp * (zs - zu) + fd
        return [vs, fs / ms, vu, (-fs - kt * (zu - zr)) / mu]

    t0 = time.process_time()
    sol = solve_ivp(
        rhs, (0.0, seconds), [0.0, 0.0, 0.0, 0.0], method="RK45", max_step=1e-3, rtol=1e-6,
        atol=1e-9,
    )  # fmt: skip
    cpu = time.process_time() - t0
    if not sol.success:
        raise RuntimeError(f"solve_ivp failed: {sol.message}")
    return {"simulated_s": seconds, "cpu_s": cpu, "realtime_factor": seconds / cpu,
            "rhs_calls": int(sol.nfev)}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    ap.add_argument(
        "--seconds", type=float, default=40.0, help="simulated time per run [s] (rough: 40)"
    )
    ap.add_argument("--repeats", type=int, default=2, help="runs per figure (median)")
    ap.add_argument("--strict", action="store_true", help="exit 1 if a target is missed")
    ap.add_argument(
        "--batch-sizes",
        type=lambda text: [int(x) for x in text.split(",")],
        default=[1, 64, 256],
        help="runs per batch of the batched simulator, comma-separated (default 1,64,256)",
    )
    ap.add_argument(
        "--batch-seconds", type=float, default=10.0, help="simulated time per batched run [s] "
        "(default 10: the histories of a batch are held, 0.5 GB for 256 full cars)"
    )  # fmt: skip
    ap.add_argument("--no-batch", action="store_true", help="only the single-run reference")
    args = ap.parse_args(argv)
    rows = [
        measure(v, c, args.seconds, args.repeats)
        for v in ("quarter", "full")
        for c in ("passive", "adaptive", "linear", "clipped_optimal")
    ]
    batch_rows: list[dict[str, Any]] = []
    peer: dict[str, Any] | None = None
    ratios: dict[str, Any] = {}
    if not args.no_batch:
        from semiactive.hil_sim.batch import numba_available

        if not numba_available():
            print("batched simulator: numba not installed (pip install '.[sim]')", file=sys.stderr)
        else:
            bsec = args.batch_seconds
            batch_rows = [
                measure_batch(v, c, bsec, n)
                for v in ("quarter", "full")
                for c in ("linear", "constant_current", "clipped_optimal")
                for n in args.batch_sizes
            ]
            peer = measure_peer(min(bsec, 10.0))
            ref = {(r["vehicle"], r["controller"]): r["realtime_factor"] for r in rows}
            for b in batch_rows:
                key = f"{b['vehicle']}/{b['controller']}/N={b['runs']}"
                # the reference's constant current is `passive` (2 A), the same law
                same = "passive" if b["controller"] == "constant_current" else b["controller"]
                ratios[key] = {
                    "vs_reference": b["throughput"] / ref[(b["vehicle"], same)],
                    "vs_solve_ivp": b["throughput"] / peer["realtime_factor"],
                }
    if args.json:
        print(
            json.dumps(
                {"results": rows, "batch": batch_rows, "solve_ivp_peer": peer, "ratios": ratios},
                indent=2,
            )
        )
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
        if batch_rows and peer is not None:
            print()
            print(
                f"{'batched':8s} {'controller':16s} {'N':>4s} {'x real time':>12s} "
                f"{'ms/run':>8s} {'us/cycle':>9s} {'x reference':>12s} {'x solve_ivp':>12s} target"
            )
            for b in batch_rows:
                q = ratios[f"{b['vehicle']}/{b['controller']}/N={b['runs']}"]
                vs_ref = q["vs_reference"]
                target = (
                    f">= {b['target']:g}x {'ok' if b['throughput'] >= b['target'] else 'MISSED'}"
                    if b["target"]
                    else ""
                )
                print(
                    f"{b['vehicle']:8s} {b['controller']:16s} {b['runs']:4d} "
                    f"{b['throughput']:12.0f} {b['cpu_ms_per_run']:8.2f} {b['cycle_us']:9.3f} "
                    f"{'' if vs_ref is None else f'{vs_ref:.1f}':>12s} "
                    f"{q['vs_solve_ivp']:12.1f} {target}"
                )
            print(
                f"solve_ivp peer (RK45, quarter car, clipped skyhook): "
                f"{peer['realtime_factor']:.1f}x real time, {peer['rhs_calls']} rhs calls for "
                f"{peer['simulated_s']:g} s; target batch >= {PEER_RATIO_TARGET:g}x the peer"
            )
    missed = [r for r in rows if not r["meets_target"]]
    return 1 if args.strict and missed else 0


if __name__ == "__main__":
    sys.exit(main())
