"""HIL suite helpers: the scenarios and the two tiers' runners (fixtures: conftest.py).

Tier virtual: daemon and vehicle node in this process on python-can's virtual bus (always).
Tier vcan (marker ``vcan``): ``semiactive run`` and ``semiactive sim node`` as two processes on
SocketCAN vcan0; skipped, with the reason, where this kernel has no SocketCAN or vcan0 cannot be
created (detected by opening and binding a real CAN socket, never assumed).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from semiactive.config import Config
from semiactive.firmware_interface.codec import database_for
from semiactive.hil import logread
from semiactive.hil.inprocess import run_virtual
from semiactive.hil.runner import HilRun
from semiactive.hil.twoprocess import run_processes
from semiactive.hil_sim.scenario import Scenario, load_scenario, parse_scenario

ROOT = Path(__file__).resolve().parents[2]
FAULTS = ROOT / "scenarios" / "faults"
VCAN = "vcan0"


@dataclass
class Outcome:
    """A finished HIL run and its daemon log, read back."""

    run: HilRun
    data: logread.RunLogData
    cfg: Config
    scenario: Scenario

    @property
    def dt(self) -> float:
        return 1.0 / self.cfg.controller.rate_hz

    def transitions(self) -> list[dict[str, Any]]:
        return logread.transitions(self.data, self.dt)

    def mode_changes(self) -> list[dict[str, Any]]:
        """Whole-vehicle mode transitions after start-up (INIT/WAIT_SENSORS excluded)."""
        return [
            t
            for t in self.transitions()
            if t["corner"] is None and t["old"] not in ("INIT", "WAIT_SENSORS")
        ]

    def modes(self) -> list[str]:
        return logread.modes_per_cycle(self.data)

    def result(self, align: bool = False) -> Any:
        return logread.sim_result(
            self.data, self.cfg, self.scenario, self.run.controller, align_to_first_imu=align
        )


def fault_scenario(name: str) -> Scenario:
    return load_scenario(FAULTS / f"{name}.yaml")


def short_rough(segment_s: float = 3.0) -> Scenario:
    """``scenarios/rough.yaml`` with each road segment cut to ``segment_s`` (class A then C)."""
    sc = load_scenario("rough")
    data = sc.model_dump(by_alias=True, exclude={"source"}, exclude_none=True)
    for seg in data["road"]["segments"]:
        seg["duration"] = segment_s
    return parse_scenario(data, source=f"rough, {segment_s:g} s per segment")


def virtual_run(
    cfg: Config,
    scenario: Scenario,
    out: Path,
    controller: str = "adaptive",
    *,
    lockstep: bool = True,
    **kw: Any,
) -> Outcome:
    """Tier virtual: one in-process run, its log read back."""
    run = run_virtual(cfg, scenario, controller, out / controller, lockstep=lockstep, **kw)
    db = database_for(cfg)
    return Outcome(run, logread.read_run(run.log_files, db, keep_frames=True), cfg, scenario)


def process_run(
    cfg: Config,
    scenario_path: Path,
    out: Path,
    controller: str = "adaptive",
    *,
    duration: float | None = None,
    **kw: Any,
) -> Outcome:
    """Tier vcan: ``semiactive run`` + ``semiactive sim node`` as processes on vcan0."""
    from semiactive.hil_sim.node_cli import shortened

    scenario = shortened(load_scenario(scenario_path), duration)
    run = run_processes(
        cfg,
        scenario_path,
        scenario,
        controller,
        out / controller,
        channel=VCAN,
        duration=duration,
        **kw,
    )
    db = database_for(cfg)
    return Outcome(run, logread.read_run(run.log_files, db, keep_frames=True), cfg, scenario)
