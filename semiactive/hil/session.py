"""A HIL comparison: one scenario, each controller in turn on the bus, results side by side.

:func:`run_scenario` runs the vehicle node and the daemon once per controller (see
:mod:`semiactive.hil.inprocess`, :mod:`semiactive.hil.twoprocess`), reads each daemon log back
(:mod:`semiactive.hil.logread`) and returns a :class:`HilComparison`, whose table, JSON and
plots are those of ``sim compare`` (:mod:`semiactive.hil_sim.compare`) plus what only a bus
run has: mode transitions, rejected frames by reason, the amplifier's fallbacks and the clocks'
lateness.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from semiactive.config import Config
from semiactive.errors import UserError
from semiactive.hil import logread
from semiactive.hil.inprocess import run_virtual
from semiactive.hil.runner import HilRun
from semiactive.hil.twoprocess import run_processes
from semiactive.hil_sim.compare import CONTROLLERS, Comparison, comparison_json, format_table
from semiactive.hil_sim.scenario import Scenario
from semiactive.hil_sim.simulate import SimResult

Progress = Callable[[str], None]


@dataclass
class HilComparison:
    """Every controller's HIL run of one scenario."""

    scenario: Scenario
    bus: str
    lockstep: bool
    runs: dict[str, HilRun]
    results: dict[str, SimResult]
    transitions: dict[str, list[dict[str, Any]]]
    offline: dict[str, SimResult] = field(default_factory=dict)
    plots: list[Path] = field(default_factory=list)
    covered: dict[str, float] = field(default_factory=dict)
    """Per controller: the scenario time its log covers [s] (the figures are of that only)."""

    def short_logs(self) -> dict[str, float]:
        """The controllers whose log does not cover the scenario, with the seconds it does."""
        return {
            name: secs
            for name, secs in self.covered.items()
            if not logread.covers(secs, self.scenario)
        }

    def comparison(self) -> Comparison | None:
        """The ``sim compare`` view of the HIL results (None without a passive run)."""
        if "passive" not in self.results:
            return None
        return Comparison(self.scenario, self.scenario.vehicle, "fl", self.results)

    def offline_differences(self) -> dict[str, dict[str, float]]:
        """% difference HIL vs offline per controller: Wk RMS accel and RMS tire force."""
        out: dict[str, dict[str, float]] = {}
        for name, off in self.offline.items():
            if name not in self.results:
                continue
            h = self.results[name].metrics()
            o = off.metrics()
            out[name] = {
                attr: 100.0 * (getattr(h, attr) - getattr(o, attr)) / getattr(o, attr)
                for attr in ("accel_rms", "accel_wk_rms", "tire_force_rms")
            }
        return out

    def format(self) -> str:
        """The text report: metrics table, HIL-vs-offline, transitions, fault counters."""
        lines: list[str] = []
        how = "lockstep" if self.lockstep else "real time"
        lines.append(f"HIL on {self.bus} ({how}); metrics from the daemon's MCAP log")
        for name, secs in self.short_logs().items():
            lines.append(
                f"WARNING: the {name} log covers only {secs:.1f} of "
                f"{self.scenario.total_duration:g} s of the scenario: its figures are of that "
                f"part only"
            )
        cmp = self.comparison()
        if cmp is not None:
            lines.append(format_table(cmp))
        else:
            for name, res in self.results.items():
                m = res.metrics()
                lines.append(
                    f"{name}: Wk RMS accel {m.accel_wk_rms:.3f} m/s^2, RMS tire force "
                    f"{m.tire_force_rms:.0f} N, max |travel| {1000 * m.travel_max:.1f} mm"
                )
        diffs = self.offline_differences()
        if diffs:
            lines.append("")
            lines.append("HIL vs offline simulation of the same scenario:")
            for name, d in diffs.items():
                lines.append(
                    f"  {name:12s} RMS accel {d['accel_rms']:+.2f} %, Wk RMS accel "
                    f"{d['accel_wk_rms']:+.2f} %, RMS tire force {d['tire_force_rms']:+.2f} %"
                )
        for name, run in self.runs.items():
            lines.append("")
            lines.append(f"[{name}] {run.wall_time:.1f} s wall")
            trans = self.transitions.get(name, [])
            lines.append(f"  mode transitions ({len(trans)}):")
            for t in trans:
                when = f"t = {t['t']:.3f} s" if self.lockstep else f"cycle {t['cycle_index']}"
                lines.append(f"    {when}: {t['message']}")
            rej = run.rejections
            lines.append(
                f"  rejected frames ({run.rejections_source}): "
                + (", ".join(f"{k} {v}" for k, v in sorted(rej.items())) if rej else "none")
            )
            node = run.node
            faulted = node.get("faulted") or {}
            if faulted:
                lines.append(
                    "  faults acted by the node: "
                    + ", ".join(f"{k} {v}" for k, v in sorted(faulted.items()))
                )
            lines.append(
                f"  amplifier fallback: {node.get('fallback_periods', 0)} periods; commands "
                f"rejected by the amplifier: {sum((node.get('commands_rejected') or {}).values())}"
            )
            if self.lockstep:
                lines.append(f"  unanswered SYNC: {node.get('reply_timeouts', 0)}")
            else:
                missed = int(node.get("missed_periods", 0))
                if missed > 0.01 * max(1, int(node.get("periods", 1))):
                    lines.append(
                        f"  WARNING: the node missed {missed} of {node.get('periods')} periods in "
                        "real time (this machine cannot keep up at this rate): the figures "
                        "above are not meaningful; --lockstep gives deterministic ones"
                    )
                lines.append(
                    f"  node late ticks {node.get('late_ticks', 0)} (missed periods "
                    f"{node.get('missed_periods', 0)}, max lateness "
                    f"{node.get('lateness_max_us', 0.0):.0f} us); daemon missed deadlines "
                    f"{run.daemon.get('missed_deadlines', '?')}"
                )
            for f in run.log_files:
                lines.append(f"  log: {f}")
        for p in self.plots:
            lines.append(f"plot: {p}")
        return "\n".join(lines)

    def as_json(self) -> dict[str, Any]:
        cmp = self.comparison()
        data: dict[str, Any] = {
            "scenario": self.scenario.name,
            "bus": self.bus,
            "lockstep": self.lockstep,
            "metrics": comparison_json(cmp)
            if cmp is not None
            else {n: r.metrics().as_dict() for n, r in self.results.items()},
            "offline_difference_percent": self.offline_differences(),
            "runs": {},
            "plots": [str(p) for p in self.plots],
        }
        for name, run in self.runs.items():
            data["runs"][name] = {
                "wall_time_s": run.wall_time,
                "transitions": self.transitions.get(name, []),
                "rejections": run.rejections,
                "rejections_source": run.rejections_source,
                "node": run.node,
                "daemon": run.daemon,
                "log_files": [str(p) for p in run.log_files],
                "log_covers_s": self.covered.get(name),
            }
        return json.loads(json.dumps(data, default=_jsonable))


def _jsonable(x: Any) -> Any:
    if isinstance(x, Path):
        return str(x)
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return str(x)


def check_controllers(cfg: Config, names: Sequence[str]) -> list[str]:
    known = type(cfg.controller).model_fields["kind"].annotation.__args__  # type: ignore[union-attr]
    out = []
    for n in names:
        if n not in known or n == "current_schedule":
            raise UserError(
                f"unknown controller {n!r}: expected one of "
                + ", ".join(k for k in known if k != "current_schedule")
            )
        out.append(n)
    if not out:
        raise UserError("no controllers given")
    return out


def run_scenario(
    cfg: Config,
    scenario: Scenario,
    scenario_path: Path,
    out_dir: Path,
    *,
    bus: str = "virtual",
    lockstep: bool = True,
    controllers: Sequence[str] = CONTROLLERS,
    duration: float | None = None,
    offline: bool = False,
    plots: bool = True,
    progress: Progress | None = None,
) -> HilComparison:
    """Run ``scenario`` once per controller over ``bus`` (``virtual`` or ``socketcan:CH``)."""
    from semiactive.firmware_interface.codec import database_for

    names = check_controllers(cfg, controllers)
    db = database_for(cfg)
    runs: dict[str, HilRun] = {}
    results: dict[str, SimResult] = {}
    trans: dict[str, list[dict[str, Any]]] = {}
    covered: dict[str, float] = {}
    for name in names:
        log_dir = out_dir / scenario.name / name
        _clear_logs(log_dir)
        if bus == "virtual":
            run = run_virtual(cfg, scenario, name, log_dir, lockstep=lockstep, progress=progress)
        elif bus.startswith("socketcan:"):
            run = run_processes(
                cfg,
                scenario_path,
                scenario,
                name,
                log_dir,
                channel=bus.partition(":")[2],
                lockstep=lockstep,
                duration=duration,
                progress=progress,
            )
        else:
            raise UserError(f"--bus {bus!r}: expected virtual or socketcan:CHANNEL")
        data = logread.read_run(run.log_files, db)
        runs[name] = run
        trans[name] = logread.transitions(data, 1.0 / cfg.controller.rate_hz)
        results[name] = logread.sim_result(
            data, cfg, scenario, name, align_to_first_imu=not lockstep
        )
        covered[name] = logread.covered_seconds(
            data, cfg, scenario, align_to_first_imu=not lockstep
        )
        if progress is not None:
            progress(f"{name}: done in {run.wall_time:.1f} s")
    cmp = HilComparison(scenario, bus, lockstep, runs, results, trans, covered=covered)
    if offline:
        from semiactive.hil_sim.simulate import simulate

        cmp.offline = {n: simulate(cfg, scenario, controller=n) for n in names}
    if plots and cmp.comparison() is not None:
        from semiactive.hil_sim.compare import write_plots

        view = cmp.comparison()
        assert view is not None
        try:
            cmp.plots = write_plots(view, out_dir)
        except OSError as exc:
            raise UserError(f"{out_dir}: cannot write plots: {exc}") from None
    return cmp


def _clear_logs(directory: Path) -> None:
    """Old logs of the same scenario and controller would be read as part of this run."""
    if directory.is_dir():
        for p in directory.glob("*.mcap"):
            p.unlink()
