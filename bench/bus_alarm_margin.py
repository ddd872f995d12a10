"""How close the shipped scenarios come to the bus alarm: heave plausibility margin and evidence.

Runs each scenario in the in-process HIL (daemon + vehicle node on python-can's virtual bus,
lockstep unless --realtime) and prints, per scenario and controller: cycles, IMU frames checked
by the heave plausibility, the largest ``|a_imu - a_springs| / bound`` seen (the alarm needs
> 1 for 10 frames in a row: docs/daemon.md "Bus alarm"), bus alarms raised and their evidence.
Every scenario but ``spoof`` must show 0 alarms.

``--cost`` instead prints what the monitor adds per 1 kHz cycle (one IMU and one TRAVEL frame
through ``FrameReceiver`` alone, then also through ``BusMonitor.frame``): the median wall-clock
and the median CPU time of this thread over --repeats runs of 2000 cycles, with the load
average (other processes on a shared machine inflate the wall clock, not the CPU time).

    .venv/bin/python bench/bus_alarm_margin.py [--json] [--controllers passive,adaptive]
        [--scenarios bump,rough,pitching,faults/crc_counter,...] [--realtime]
    .venv/bin/python bench/bus_alarm_margin.py --cost [--json] [--repeats N]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from semiactive.config import load_config
from semiactive.hil.inprocess import run_virtual
from semiactive.hil_sim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"


def _all_scenarios() -> list[str]:
    roads = sorted(p.stem for p in SCENARIOS.glob("*.yaml"))
    faults = sorted(f"faults/{p.stem}" for p in (SCENARIOS / "faults").glob("*.yaml"))
    return roads + faults


def _scenario(name: str) -> Any:
    path = SCENARIOS / f"{name}.yaml"
    return load_scenario(path if path.exists() else name)


def cost(repeats: int, as_json: bool) -> int:
    from semiactive.daemon.busmon import BusMonitor
    from semiactive.damper_file import damper_map_for
    from semiactive.firmware_interface.codec import FrameEncoder, FrameReceiver, database_for
    from semiactive.firmware_interface.frames import ImuSample, TravelSample

    cfg = load_config(ROOT / "config" / "sts.yaml")
    db = database_for(cfg)
    enc = FrameEncoder(db)
    n = 2000
    frames = []
    for k in range(n):
        x = 0.01 * math.sin(2 * math.pi * 1.5 * k * 1e-3)
        frames.append(enc.encode(ImuSample(-4 * 35600 * x / 1972, 0.0, 0.0)))
        frames.append(enc.encode(TravelSample((x, x, x, x))))

    def once(with_monitor: bool) -> tuple[float, float]:
        rx = FrameReceiver(db, cfg.safety)
        mon = BusMonitor(db, cfg, damper_map_for(cfg), frame_timestamps=False)
        t0, c0 = time.perf_counter_ns(), time.thread_time_ns()
        for i, msg in enumerate(frames):
            now = (i // 2) * 1e-3
            sample = rx.receive(msg, now)
            if with_monitor:
                mon.frame(msg, now, sample, rx.last_rejection, rx.last_missed > 0)
        return (time.perf_counter_ns() - t0) / 1e3 / n, (time.thread_time_ns() - c0) / 1e3 / n

    out: dict[str, dict[str, float]] = {}
    for name, with_monitor in (("receiver", False), ("receiver+busmon", True)):
        runs = [once(with_monitor) for _ in range(repeats)]
        out[name] = {
            "median_us": round(statistics.median(r[0] for r in runs), 2),
            "cpu_us": round(statistics.median(r[1] for r in runs), 2),
        }
    out["busmon alone"] = {
        k: round(out["receiver+busmon"][k] - out["receiver"][k], 2) for k in ("median_us", "cpu_us")
    }
    load = os.getloadavg()[0]
    if as_json:
        print(json.dumps({"per_cycle": out, "loadavg_1min": load}))
    else:
        print(f"per 1 kHz cycle (IMU + TRAVEL), load average {load:.1f}")
        for name, v in out.items():
            print(f"  {name:16} median {v['median_us']:7.2f} us  cpu {v['cpu_us']:7.2f} us")
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--json", action="store_true", help="one JSON line per run")
    p.add_argument("--controllers", default="passive,adaptive")
    p.add_argument("--scenarios", default=",".join(_all_scenarios()))
    p.add_argument("--realtime", action="store_true", help="real-time node clock, not lockstep")
    p.add_argument("--cost", action="store_true", help="the monitor's cost per cycle instead")
    p.add_argument("--repeats", type=int, default=7)
    args = p.parse_args(argv)
    if args.cost:
        return cost(args.repeats, args.json)
    cfg = load_config(ROOT / "config" / "sts.yaml")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.scenarios.split(","):
            scenario = _scenario(name)
            for controller in args.controllers.split(","):
                t0 = time.monotonic()
                run = run_virtual(
                    cfg,
                    scenario,
                    controller,
                    Path(tmp) / name.replace("/", "-") / controller,
                    lockstep=not args.realtime,
                )
                d = run.daemon
                row = {
                    "scenario": name,
                    "controller": controller,
                    "clock": "realtime" if args.realtime else "lockstep",
                    "cycles": d.get("cycles", 0),
                    "heave_residual_ratio_max": d.get("heave_residual_ratio_max", 0.0),
                    "bus_alarms": d.get("bus_alarms", 0),
                    "bus_evidence": d.get("bus_evidence", {}),
                    "foreign_frames": d.get("foreign_frames", 0),
                    "frames_missed": sum(d.get("frames_missed", {}).values()),
                    "wall_s": round(time.monotonic() - t0, 1),
                }
                rows.append(row)
                if args.json:
                    print(json.dumps(row), flush=True)
    if not args.json:
        print(
            f"{'scenario':24} {'controller':10} {'cycles':>7} {'ratio max':>9} {'alarms':>6}  "
            "evidence"
        )
        for r in rows:
            ev = ", ".join(f"{k} {n}" for k, n in sorted(r["bus_evidence"].items())) or "-"
            print(
                f"{r['scenario']:24} {r['controller']:10} {r['cycles']:>7} "
                f"{r['heave_residual_ratio_max']:>9.3f} {r['bus_alarms']:>6}  {ev}"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
