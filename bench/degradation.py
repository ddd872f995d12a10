"""Mode flapping in real time: the daemon against the simulated vehicle, both on their clocks.

The daemon (timer trigger, MCAP log on) and the vehicle node (its real-time clock) run in this
process on python-can's virtual bus (tier virtual, :func:`semiactive.hil.inprocess.run_virtual`
with ``lockstep=False``, as ``make soak`` does) over a class B road at 10 m/s, with no fault
injected: every mode change is the product reacting to scheduling jitter alone. Prints

  transitions   whole-vehicle mode changes after start-up (ACTIVE <-> FAILSAFE / DEGRADED);
  per minute    the same per 60 s of run;
  failsafe      share of the cycles not controlled (FAILSAFE, DEGRADED corners excluded);
  reasons       the reason text of the transitions into FAILSAFE, counted;
  max step      the largest change of one corner's current [A] from one cycle to the next
                in the 5 cycles from a mode change (the change-over; 0 = no step);
  lateness      the node's late ticks and the daemon's missed deadlines and p99 lateness;

and the 1-minute load average (other processes on a shared machine make the jitter). Nothing
is asserted: the figures compare builds on one machine (docs/daemon.md, "Degradation").

    .venv/bin/python bench/degradation.py [--seconds 60] [--json]
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import re
import sys
import tempfile
from collections import Counter
from pathlib import Path
from typing import Any

from semiactive.config import builtin_config_path, load_config
from semiactive.firmware_interface.codec import database_for
from semiactive.hil import logread
from semiactive.hil.inprocess import run_virtual
from semiactive.hil_sim.scenario import parse_scenario

_NUMBERS = re.compile(r"\d+(\.\d+)?")
"""Reasons are grouped with their figures (ages, counts) replaced by N."""

STEP_WINDOW = 5
"""Cycles from a mode change over which the largest current step is taken."""


def _road(seconds: float) -> Any:
    return parse_scenario(
        {
            "name": "bench-degradation",
            "description": f"class B road at 10 m/s for {seconds:g} s, real time, no fault",
            "vehicle": "full",
            "speed": 10.0,
            "duration": seconds,
            "seed": 21,
            "road": {
                "dx": 0.05,
                "segments": [{"kind": "iso8608", "class": "B", "duration": seconds}],
            },
        },
        source="bench/degradation.py",
    )


def measure(seconds: float, controller: str = "adaptive") -> dict[str, Any]:
    """One real-time run of ``seconds``; the figures of the module docstring."""
    cfg = load_config(builtin_config_path())
    logging.getLogger("semiactive.daemon").setLevel(logging.ERROR)
    with tempfile.TemporaryDirectory() as tmp:
        run = run_virtual(cfg, _road(seconds), controller, Path(tmp), lockstep=False)
        data = logread.read_run(run.log_files, database_for(cfg))
    dt = 1.0 / cfg.controller.rate_hz
    changes = [
        t
        for t in logread.transitions(data, dt)
        if t["corner"] is None and t["old"] not in ("INIT", "WAIT_SENSORS")
    ]
    into_failsafe = Counter(
        _NUMBERS.sub("N", str(t["reason"])) for t in changes if t["new"] == "FAILSAFE"
    )
    modes = [str(c.get("mode")) for c in data.cycles]
    started = next((i for i, m in enumerate(modes) if m not in ("INIT", "WAIT_SENSORS")), None)
    after = modes[started:] if started is not None else []
    max_step = 0.0
    cyc = data.cycles
    for k in range(1, len(cyc)):
        if cyc[k].get("mode") == cyc[k - 1].get("mode") or cyc[k - 1].get("mode") == "INIT":
            continue
        for j in range(k, min(k + STEP_WINDOW, len(cyc))):
            a, b = cyc[j - 1]["current"], cyc[j]["current"]
            step = max(abs(float(x) - float(y)) for x, y in zip(a, b, strict=True))
            max_step = max(max_step, step)
    node, daemon = run.node, run.daemon
    wall = float(node.get("wall_time") or seconds)
    return {
        "seconds": seconds,
        "controller": controller,
        "load_1min": os.getloadavg()[0],
        "cycles": len(data.cycles),
        "transitions": len(changes),
        "transitions_per_minute": len(changes) * 60.0 / wall,
        "active_failsafe_transitions": sum(
            1 for t in changes if {t["old"], t["new"]} == {"ACTIVE", "FAILSAFE"}
        ),
        "failsafe_share": (after.count("FAILSAFE") / len(after)) if after else None,
        "failsafe_reasons": dict(into_failsafe.most_common()),
        "max_current_step_at_mode_change_a": max_step,
        "node_late_ticks": node.get("late_ticks"),
        "node_missed_periods": node.get("missed_periods"),
        "daemon_missed_deadlines": daemon.get("missed_deadlines"),
        "daemon_lateness_p99_us": (daemon.get("lateness") or {}).get("p99_us"),
        "wall_time_s": wall,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="real-time run length [s]")
    ap.add_argument("--controller", default="adaptive", help="controller kind (default adaptive)")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = ap.parse_args(argv)
    if not args.seconds > 0:
        ap.error("--seconds must be > 0")
    r = measure(args.seconds, args.controller)
    if args.json:
        print(json.dumps(r, indent=2))
        return 0
    share = r["failsafe_share"]
    print(
        f"degradation in real time: {r['controller']}, {r['seconds']:g} s "
        f"(load average {r['load_1min']:.1f})"
    )
    rows = [
        ("cycles", f"{r['cycles']}"),
        ("mode transitions", f"{r['transitions']}"),
        ("  of them ACTIVE<->FAILSAFE", f"{r['active_failsafe_transitions']}"),
        ("transitions per minute", f"{r['transitions_per_minute']:.1f}"),
        ("cycles in FAILSAFE", "-" if share is None else f"{100 * share:.2f} %"),
        ("max current step at a mode change", f"{r['max_current_step_at_mode_change_a']:.3f} A"),
        (
            "node late ticks / missed periods",
            f"{r['node_late_ticks']} / {r['node_missed_periods']}",
        ),
        ("daemon missed deadlines", f"{r['daemon_missed_deadlines']}"),
        ("daemon lateness p99", f"{r['daemon_lateness_p99_us'] or 0:.0f} us"),
    ]
    for name, value in rows:
        print(f"  {name:36s}{value:>14s}")
    for reason, n in r["failsafe_reasons"].items():
        print(f"  into FAILSAFE {n:5d} x  {reason}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
