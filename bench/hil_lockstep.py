"""Cost of HIL: one vehicle-node period (pure core) and one in-process lockstep cycle.

Prints, per scenario vehicle (quarter car: bump; full car: a class B road),
  node period   VehicleNodeCore.step(): plant, sensors, frames, faults (no bus) [us];
  lockstep      one cycle of node + daemon on the virtual bus in one process, SYNC to command,
                with the daemon's MCAP log on and off [us];
and the resulting simulated-to-wall time ratio of a lockstep run. Wall-clock figures; the
1-minute load average is printed because other processes on a shared machine inflate them.
There is no target: the figures size the HIL suite and the demo (``make demo`` runs 2 x 43 s
of simulated time in lockstep).

    .venv/bin/python bench/hil_lockstep.py [--json] [--seconds S]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import sys
import tempfile
import time
from typing import Any

import can

from semiactive.config import builtin_config_path, load_config
from semiactive.hil.runner import run_config
from semiactive.hil_sim.node import LockstepClock, VehicleNodeCore
from semiactive.hil_sim.scenario import Scenario, load_scenario, parse_scenario


def _full_car(seconds: float) -> Scenario:
    return parse_scenario(
        {
            "name": "bench-full",
            "vehicle": "full",
            "speed": 10.0,
            "duration": seconds,
            "road": {"segments": [{"kind": "iso8608", "class": "B", "duration": seconds}]},
        }
    )


def _quarter(seconds: float) -> Scenario:
    sc = load_scenario("bump")
    return sc.model_copy(update={"duration": seconds})


def node_period_us(cfg: Any, scenario: Scenario) -> float:
    core = VehicleNodeCore(cfg, scenario)
    core.start()
    t0 = time.perf_counter()
    while not core.done:
        core.step()
    return (time.perf_counter() - t0) / core.k * 1e6


async def _lockstep(cfg: Any, scenario: Scenario, record: bool, log_dir: str) -> float:
    from semiactive.daemon.daemon import Daemon

    channel = f"bench-{os.getpid()}-{record}"
    rcfg = run_config(cfg, "adaptive", lockstep=True, bus=f"virtual:{channel}")
    daemon = Daemon(rcfg, log_dir=log_dir, record=record)
    stop, ready = asyncio.Event(), asyncio.Event()
    task = asyncio.get_running_loop().create_task(daemon.run(stop, ready=ready.set))
    await ready.wait()
    bus = can.Bus(channel=channel, interface="virtual")
    core = VehicleNodeCore(rcfg, scenario, db=daemon.loaded.database)
    t0 = time.perf_counter()
    await asyncio.to_thread(LockstepClock(core, bus).run)
    per = (time.perf_counter() - t0) / core.k * 1e6
    stop.set()
    await task
    bus.shutdown()
    return per


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    ap.add_argument("--seconds", type=float, default=1.0, help="simulated seconds per figure")
    args = ap.parse_args(argv)
    cfg = load_config(builtin_config_path())
    rows: dict[str, dict[str, float]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, make in (("quarter", _quarter), ("full", _full_car)):
            sc = make(args.seconds)
            logged = asyncio.run(_lockstep(cfg, sc, True, tmp))
            rows[name] = {
                "node_period_us": node_period_us(cfg, sc),
                "lockstep_logged_us": logged,
                "lockstep_unlogged_us": asyncio.run(_lockstep(cfg, sc, False, tmp)),
                "sim_to_wall_logged": 1e6 / cfg.controller.rate_hz / logged,
            }
    load = os.getloadavg()[0]
    if args.json:
        print(json.dumps({"load_1min": load, "vehicles": rows}, indent=2))
        return 0
    print(f"HIL cost per period at {cfg.controller.rate_hz:g} Hz (load average {load:.1f})")
    print(f"{'':10s}{'node [us]':>12s}{'lockstep [us]':>15s}{'no log [us]':>13s}{'sim/wall':>10s}")
    for name, r in rows.items():
        print(
            f"{name:10s}{r['node_period_us']:12.0f}{r['lockstep_logged_us']:15.0f}"
            f"{r['lockstep_unlogged_us']:13.0f}{r['sim_to_wall_logged']:10.2f}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
