"""How close the shipped scenarios come to the bus alarm: heave plausibility margin and evidence.

Runs each scenario in the in-process HIL (daemon + vehicle node on python-can's virtual bus,
lockstep unless --realtime) and prints, per scenario and controller: cycles, IMU frames checked
by the heave plausibility, the largest ``|a_imu - a_springs| / bound`` seen (the alarm needs
> 1 for 10 frames in a row: docs/daemon.md "Bus alarm"), bus alarms raised and their evidence.
Every scenario but ``spoof`` must show 0 alarms.

    .venv/bin/python bench/bus_alarm_margin.py [--json] [--controllers passive,adaptive]
        [--scenarios bump,rough,pitching,faults/crc_counter,...] [--realtime]
"""

from __future__ import annotations

import argparse
import json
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


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--json", action="store_true", help="one JSON line per run")
    p.add_argument("--controllers", default="passive,adaptive")
    p.add_argument("--scenarios", default=",".join(_all_scenarios()))
    p.add_argument("--realtime", action="store_true", help="real-time node clock, not lockstep")
    args = p.parse_args(argv)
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
