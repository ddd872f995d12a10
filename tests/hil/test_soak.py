"""Soak (``make soak``, marker ``slow``): tier virtual, real time at 1 kHz for 10 minutes.

The daemon (timer trigger, MCAP logging on) and the vehicle node (its real-time clock) run in
this process on the virtual bus over a class B road. Asserted: resident memory grows by less
than 10 MB between the end of the first minute (everything allocated, caches warm) and the end.
Reported (printed, not asserted: this is a shared machine): the node's late ticks and missed
periods, the daemon's missed deadlines, wake-up lateness percentiles and cycle execution time,
and log records dropped. ``SEMIACTIVE_SOAK_SECONDS`` shortens it for a quick look.
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Iterator
from pathlib import Path

import pytest
from hilkit import virtual_run

from semiactive.config import Config
from semiactive.hil_sim.scenario import parse_scenario

pytestmark = [pytest.mark.slow]

SOAK_S = float(os.environ.get("SEMIACTIVE_SOAK_SECONDS", "600"))
WARMUP_S = min(60.0, SOAK_S / 5)
GROWTH_LIMIT_MB = 10.0


def _rss_mb() -> float:
    with open("/proc/self/status", encoding="ascii") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS in /proc/self/status")


@pytest.fixture
def quiet_daemon_log() -> Iterator[None]:
    """The daemon logs each mode change; kept by pytest's log capture for the whole test, a
    ten-minute overload would grow this process's memory by the test harness, not the product."""
    logger = logging.getLogger("semiactive.daemon")
    level = logger.level
    logger.setLevel(logging.ERROR)
    yield
    logger.setLevel(level)


@pytest.mark.timeout(SOAK_S * 2 + 600)
@pytest.mark.usefixtures("quiet_daemon_log")
def test_soak_real_time_1khz_memory_and_lateness(cfg: Config, tmp_path: Path) -> None:
    scenario = parse_scenario(
        {
            "name": "soak",
            "description": f"class B road at 10 m/s for {SOAK_S:g} s, real time",
            "vehicle": "full",
            "speed": 10.0,
            "duration": SOAK_S,
            "seed": 21,
            # 5 cm steps keep the 6 km road small (still 100 Hz at 10 m/s)
            "road": {
                "dx": 0.05,
                "segments": [{"kind": "iso8608", "class": "B", "duration": SOAK_S}],
            },
        },
        source="soak",
    )
    samples: list[tuple[float, float]] = []

    def progress(text: str) -> None:
        t = float(text.split(":")[1].split("/")[0])
        samples.append((t, _rss_mb()))
        if len(samples) % 60 == 0:
            print(f"soak: {text}, RSS {samples[-1][1]:.1f} MB", flush=True)

    o = virtual_run(cfg, scenario, tmp_path, "adaptive", lockstep=False, progress=progress)
    base = next(m for t, m in samples if t >= WARMUP_S)
    end = samples[-1][1]
    growth = max(m for t, m in samples if t >= WARMUP_S) - base
    node, daemon = o.run.node, o.run.daemon
    report = {
        "soak_s": SOAK_S,
        "rss_mb_after_warmup": round(base, 1),
        "rss_mb_end": round(end, 1),
        "rss_growth_mb": round(growth, 2),
        "node_ticks": node["ticks"],
        "node_late_ticks": node["late_ticks"],
        "node_missed_periods": node["missed_periods"],
        "node_lateness_max_us": round(node["lateness_max_us"]),
        "daemon_cycles": daemon["cycles"],
        "daemon_missed_deadlines": daemon["missed_deadlines"],
        "daemon_lateness_us": {k: round(v, 1) for k, v in daemon["lateness"].items()},
        "daemon_cycle_time_us": {k: round(v, 1) for k, v in daemon["cycle_time"].items()},
        "log_records": daemon["log_records"],
        "log_dropped": daemon["log_dropped"],
        "mode_transitions": len(o.mode_changes()),
        "amplifier_fallbacks": node["fallbacks"],
    }
    print("soak report: " + json.dumps(report), flush=True)
    assert node["periods"] == round(SOAK_S / o.dt)
    assert growth < GROWTH_LIMIT_MB, report
