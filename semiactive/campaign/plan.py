"""``sim campaign plan``: how many runs a campaign has and how much CPU time they will take.

The estimate is the simulated time of every run (its scenario's duration) divided by the
simulation speed of its vehicle model (simulated seconds per CPU second), measured here and now
on this machine: the shipped config's adaptive controller (the most expensive of the usual
presets) over a 2 s class C road, quarter car and full car, the faster of two repeats. Per-run
setup (loading the config, building the road) and Dask's overhead are not in it; for short runs
(a few seconds of simulated time) it is therefore a lower bound. Wall time is about the CPU
time divided by the number of worker processes.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import cache
from typing import Any

from semiactive.campaign.spec_file import Campaign, SimulateJob, axis_values, front_job_specs

CALIBRATION_SECONDS = 2.0
"""Simulated time of the speed measurement [s]."""

CALIBRATION_ROAD = {
    "name": "speed-calibration",
    "speed": 15.0,
    "duration": CALIBRATION_SECONDS,
    "road": {"segments": [{"kind": "iso8608", "class": "C", "duration": CALIBRATION_SECONDS}]},
}


@cache
def measure_sim_speed(vehicle: str) -> float:
    """Simulated seconds per CPU second of ``vehicle`` ("quarter" / "full") on this machine."""
    from semiactive.config import builtin_config_path, load_config
    from semiactive.hil_sim.scenario import parse_scenario
    from semiactive.hil_sim.simulate import simulate

    cfg = load_config(builtin_config_path())
    scenario = parse_scenario({**CALIBRATION_ROAD, "vehicle": vehicle}, "<speed calibration>")
    best = float("inf")
    for _ in range(2):  # the first run also warms caches and imports
        t0 = time.process_time()
        simulate(cfg, scenario, vehicle, controller="adaptive")  # type: ignore[arg-type]
        best = min(best, time.process_time() - t0)
    return CALIBRATION_SECONDS / max(best, 1e-9)


@cache
def scenario_duration(name: str) -> float:
    from semiactive.hil_sim.scenario import load_scenario

    return load_scenario(name).total_duration


@dataclass
class JobPlan:
    name: str
    kind: str
    runs: int
    sim_seconds: dict[str, float] = field(default_factory=dict)
    """simulated time per vehicle model [s]"""
    cpu_s: float = 0.0


@dataclass
class Plan:
    campaign: str
    runs: int
    cpu_s: float
    speeds: dict[str, float]
    """measured simulation speed per vehicle [simulated s / CPU s]"""
    jobs: list[JobPlan]
    method: str = __doc__.split("\n\n")[1].replace("\n", " ") if __doc__ else ""

    def as_dict(self) -> dict[str, Any]:
        return {
            "campaign": self.campaign,
            "runs": self.runs,
            "cpu_s": self.cpu_s,
            "speeds": self.speeds,
            "method": self.method,
            "jobs": [vars(j) for j in self.jobs],
        }


def _job_seconds(job: Any) -> tuple[int, dict[str, float]]:
    seconds: dict[str, float] = {}
    if isinstance(job, SimulateJob):
        runs = job.count()
        scenarios = axis_values(job.scenario)
        vehicles = axis_values(job.vehicle)
        per_pair = runs // (len(scenarios) * len(vehicles))
        for sc in scenarios:
            for v in vehicles:
                seconds[v] = seconds.get(v, 0.0) + per_pair * scenario_duration(sc)
        return runs, seconds
    specs = front_job_specs(job)
    for s in specs:
        seconds[s.vehicle] = seconds.get(s.vehicle, 0.0) + scenario_duration(s.scenario)
    return len(specs), seconds


def plan(campaign: Campaign, speeds: dict[str, float] | None = None) -> Plan:
    """Run count and CPU estimate of ``campaign``; ``speeds`` measured when not given."""
    jobs: list[JobPlan] = []
    used: dict[str, float] = dict(speeds or {})
    for job in campaign.jobs:
        runs, seconds = _job_seconds(job)
        jp = JobPlan(job.name, job.kind, runs, dict(seconds))
        for vehicle, sim_s in seconds.items():
            if vehicle not in used:
                used[vehicle] = measure_sim_speed(vehicle)
            jp.cpu_s += sim_s / used[vehicle]
        jobs.append(jp)
    return Plan(
        campaign.name,
        sum(j.runs for j in jobs),
        sum(j.cpu_s for j in jobs),
        used,
        jobs,
    )


def _hms(seconds: float) -> str:
    s = round(seconds)
    h, rem = divmod(s, 3600)
    m, sec = divmod(rem, 60)
    return f"{h}h{m:02d}m{sec:02d}s" if h else f"{m}m{sec:02d}s" if m else f"{seconds:.1f}s"


def format_plan(p: Plan, workers: int) -> str:
    lines = [f"campaign {p.campaign}: {p.runs} runs, CPU time about {_hms(p.cpu_s)}"]
    for j in p.jobs:
        sim = ", ".join(f"{v} car {s:.0f} s simulated" for v, s in sorted(j.sim_seconds.items()))
        lines.append(f"  {j.name:20s} {j.kind:9s} {j.runs:7d} runs  {_hms(j.cpu_s):>10s}  ({sim})")
    speeds = ", ".join(f"{v} car {s:.0f}x real time" for v, s in sorted(p.speeds.items()))
    lines.append(f"wall time on {workers} worker processes about {_hms(p.cpu_s / max(workers, 1))}")
    lines.append(
        f"estimate: simulated time / speed measured now ({speeds}; adaptive controller, "
        f"{CALIBRATION_SECONDS:g} s class C road); per-run setup and Dask overhead not included"
    )
    return "\n".join(lines)
