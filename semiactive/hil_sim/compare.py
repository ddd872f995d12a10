"""Controller comparison of thesis section 4.5 / 5.4: passive (2 A), skyhook, groundhook and
adaptive on the same road, summarised like Table 5.1 and plotted like Fig 4.9 / Fig 4.10."""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from semiactive.atomic import save_figure
from semiactive.config import Config
from semiactive.hil_sim import metrics
from semiactive.hil_sim.front import FrontReport
from semiactive.hil_sim.scenario import BumpSegment, Iso8608Segment, Scenario
from semiactive.hil_sim.sensors import SensorConfig
from semiactive.hil_sim.simulate import SimResult, VehicleKind, simulate

CONTROLLERS: tuple[str, ...] = ("passive", "skyhook", "groundhook", "adaptive")
"""Compared controllers; passive is the constant ``controller.passive_current`` (2 A)."""
COMPARE_CONTROLLERS: tuple[str, ...] = (*CONTROLLERS, "adaptive_literal")
"""What ``sim compare`` shows: the thesis's set and the literal Eq 4.10/4.11 (no leads)
beside the shipped adaptive law (presets of ``semiactive.hil_sim.evaluate.CONTROLLER_PRESETS``)."""

_ROWS: tuple[tuple[str, str, float, bool], ...] = (
    # (metric attribute, label, display scale, show % change)
    ("accel_rms", "RMS sprung accel [m/s^2]", 1.0, True),
    ("accel_wk_rms", "Wk-weighted RMS accel [m/s^2]", 1.0, True),
    ("tire_force_rms", "RMS dynamic tire force [N]", 1.0, True),
    ("tire_force_peak", "peak |dynamic tire force| [N]", 1.0, True),
    ("lift_off_time", "time tire off the ground [s]", 1.0, False),
    ("travel_rms", "RMS travel [mm]", 1000.0, False),
    ("travel_max", "max |travel| [mm]", 1000.0, False),
    ("end_stop_time", "time on the end stops [s]", 1.0, False),
    ("end_stop_force_peak", "peak |end-stop force| [N]", 1.0, False),
)


@dataclass
class Comparison:
    """Results of one comparison: one :class:`SimResult` per controller, metrics of ``corner``."""

    scenario: Scenario
    vehicle: VehicleKind
    corner: str
    results: dict[str, SimResult]

    def metrics(self) -> dict[str, metrics.CornerMetrics]:
        return {k: r.metrics(self.corner) for k, r in self.results.items()}

    def change(self, controller: str, attribute: str) -> float:
        """% change of a metric against passive."""
        m = self.metrics()
        return metrics.percent_change(
            getattr(m[controller], attribute), getattr(m["passive"], attribute)
        )

    def is_bump(self) -> bool:
        """Only level road and bumps: plot instantaneous values (Fig 4.10), not PSD/RMS."""
        segs = self.scenario.road.segments
        return any(isinstance(s, BumpSegment) for s in segs) and not any(
            isinstance(s, Iso8608Segment) for s in segs
        )


def run_comparison(
    cfg: Config,
    scenario: Scenario,
    vehicle: VehicleKind | None = None,
    *,
    controllers: Sequence[str] = CONTROLLERS,
    corner: str = "fl",
    sensor_config: SensorConfig | None = None,
    progress: bool = False,
    on_done: Callable[[str, SimResult], None] | None = None,
) -> Comparison:
    """Simulate every controller (a preset name of ``evaluate.CONTROLLER_PRESETS``) on the same
    road (same seed, same sensor noise)."""
    from semiactive.hil_sim.evaluate import CONTROLLER_PRESETS, REFERENCE_PRESET

    if "passive" not in controllers:
        raise ValueError("the comparison needs 'passive' as its baseline")
    unknown = [c for c in controllers if c not in CONTROLLER_PRESETS]
    if unknown:
        raise ValueError(f"unknown controller {', '.join(unknown)}")
    kind: VehicleKind = vehicle or scenario.vehicle
    results: dict[str, SimResult] = {}
    for name in controllers:
        results[name] = simulate(
            CONTROLLER_PRESETS[name](cfg, None),
            scenario,
            kind,
            corner=corner,
            sensor_config=sensor_config,
            progress=progress,
            true_state_reference=name == REFERENCE_PRESET,
        )
        if on_done is not None:
            on_done(name, results[name])
    return Comparison(scenario, kind, corner, results)


def _fmt(value: float, scale: float) -> str:
    v = value * scale
    if not math.isfinite(v):
        return "-"
    return f"{v:.0f}" if abs(v) >= 100 else f"{v:.3f}"


def format_table(cmp: Comparison) -> str:
    """Plain-text table like thesis Table 5.1 (values and % change against passive)."""
    m = cmp.metrics()
    names = list(cmp.results)
    start, end = cmp.scenario.metrics_window()
    where = "quarter car" if cmp.vehicle == "quarter" else f"full car, corner {cmp.corner}"
    lines = [
        f"scenario {cmp.scenario.name} ({cmp.scenario.description or 'no description'})",
        f"{where}; metrics over t = {start:g} s to {end:g} s; passive = constant "
        f"{cmp.results['passive'].channels['current_command'][0, 0]:g} A",
        "",
    ]
    width = 32
    lines.append(f"{'':{width}s}" + "".join(f"{n:>12s}" for n in names))
    for attr, label, scale, pct in _ROWS:
        base = getattr(m["passive"], attr)
        lines.append(
            f"{label:{width}s}" + "".join(f"{_fmt(getattr(m[n], attr), scale):>12s}" for n in names)
        )
        if pct:
            cells = []
            for n in names:
                if n == "passive":
                    cells.append(f"{'-':>12s}")
                else:
                    cells.append(f"{metrics.percent_change(getattr(m[n], attr), base):>+11.2f}%")
            lines.append(f"{'  % change':{width}s}" + "".join(cells))
    return "\n".join(lines)


def comparison_json(cmp: Comparison) -> dict[str, Any]:
    """The figures of :func:`format_table` (all corners for the full car) as plain data."""
    start, end = cmp.scenario.metrics_window()
    out: dict[str, Any] = {
        "scenario": cmp.scenario.name,
        "vehicle": cmp.vehicle,
        "corner": cmp.corner,
        "window_s": [start, end],
        "controllers": {},
    }
    for name, res in cmp.results.items():
        entry: dict[str, Any] = {"metrics": res.metrics(cmp.corner).as_dict()}
        if name != "passive":
            entry["percent_change"] = {
                attr: cmp.change(name, attr) for attr, _, _, pct in _ROWS if pct
            }
        if len(res.corners) > 1:
            entry["corners"] = {c: res.metrics(c).as_dict() for c in res.corners}
        out["controllers"][name] = entry
    return out


def front_report(
    cmp: Comparison,
    scenario_ref: str,
    config_ref: str | None,
    *,
    progress: bool = False,
) -> FrontReport:
    """The passive front on the comparison's own road (the scenario's seed) and each compared
    run's distance to it (``sim front`` does the same over many seeds).

    Only the passive settings are simulated here; the compared runs are measured as they are
    (offline results of ``sim compare``, or the daemon's HIL runs read back from its logs), so
    the 2 A column and every controller sit against the best passive setting for that road.
    """
    from semiactive.hil_sim import front
    from semiactive.hil_sim.evaluate import run_row

    seed = cmp.scenario.seed
    specs = front.front_specs(scenario_ref, cmp.vehicle, "default", [seed], [], config=config_ref)
    specs = [dataclasses.replace(s, corner=cmp.corner) for s in specs]
    tick = _bar(len(specs), progress)
    rows: list[dict[str, Any]] = []
    for s in specs:
        rows.append(dict(run_row(s)))
        tick()
    common = {"scenario": scenario_ref, "vehicle": cmp.vehicle, "damper": "default"}
    for name, res in cmp.results.items():
        measured = res.metrics(cmp.corner).as_dict()
        rows.append({**common, **measured, "controller": name, "seed": seed, "status": "ok"})
    (report,) = front.analyse(rows, parts=[""])
    return report


def _bar(total: int, enabled: bool) -> Callable[[], None]:
    if not enabled:
        return lambda: None
    from tqdm import tqdm

    bar = tqdm(total=total, desc="passive front", unit="run", file=sys.stderr, leave=False)

    def tick() -> None:
        bar.update(1)
        if bar.n >= total:
            bar.close()

    return tick


def format_front_distances(report: FrontReport) -> str:
    """Lines for the comparison table: each controller's distance to the passive front."""
    lines = [
        "",
        f"distance to the passive front on this road (seed {report.seeds[0]}; constant "
        f"currents 0-4.2 A in 0.1 A steps and linear emulations 500-8000 N s/m; best passive "
        f"for comfort {report.best_passive.get('comfort', '-')}, for tire force "
        f"{report.best_passive.get('handling', '-')}); + = beyond the front:",
    ]
    for name, d in report.controllers.items():
        flag = (
            " (outside the front's range)"
            if d.comfort_gain_at_end or d.handling_gain_at_end
            else ""
        )
        lines.append(
            f"  {name:18s} comfort at equal tire force {d.comfort_gain.mean:+7.1f} %, "
            f"tire force at equal comfort {d.handling_gain.mean:+7.1f} %{flag}"
        )
    return "\n".join(lines)


def write_plots(cmp: Comparison, out_dir: Path) -> list[Path]:
    """PNG figures like Fig 4.9 (random road) or Fig 4.10 (bump); returns the files written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    stem = f"{cmp.scenario.name}-{cmp.vehicle}"
    written: list[Path] = []
    c = cmp.corner
    adaptive = cmp.results.get("adaptive")

    def alpha_axes(ax: Any, t0: float = 0.0, t1: float = math.inf) -> None:
        ax.set_title("adaptation parameters (adaptive)")
        if adaptive is not None:
            t = adaptive.t
            sel = (t >= t0) & (t <= t1)
            for name, label in (("alpha_f", "fast αf"), ("alpha_s", "slow αs"), ("alpha", "α")):
                ax.plot(t[sel], adaptive.corner(name, c)[sel], label=label)
            ax.legend(loc="upper left")
        ax.set_xlabel("time [s]")
        ax.grid(True, alpha=0.3)

    if cmp.is_bump():
        fig, axes = plt.subplots(3, 1, figsize=(9, 10), sharex=True)
        first = min(
            float(np.argmax(r.corner("road", c) != 0.0)) * r.dt for r in cmp.results.values()
        )
        t0, t1 = max(0.0, first - 0.1), first + 1.0
        for name, r in cmp.results.items():
            sel = (r.t >= t0) & (r.t <= t1)
            axes[0].plot(r.t[sel], r.corner("sprung_accel", c)[sel], label=name)
            axes[1].plot(r.t[sel], r.corner("tire_force", c)[sel], label=name)
        fstat = next(iter(cmp.results.values())).static_tire_force[0]
        axes[1].axhline(-fstat, color="k", ls="--", lw=0.8, label="-Fstat (lift-off)")
        axes[0].set_ylabel("zs'' [m/s²]")
        axes[0].set_title(f"sprung acceleration over the bump (Fig 4.10a), {cmp.vehicle} {c}")
        axes[1].set_ylabel("Ftire [N]")
        axes[1].set_title("dynamic tire force (Fig 4.10b)")
        for ax in axes[:2]:
            ax.legend()
            ax.grid(True, alpha=0.3)
        alpha_axes(axes[2], t0, t1)
        path = out_dir / f"{stem}-fig4.10.png"
    else:
        fig, axes = plt.subplots(2, 2, figsize=(13, 9))
        (a_psd, a_acc), (a_ft, a_alpha) = axes
        for name, r in cmp.results.items():
            acc = r.corner("sprung_accel", c)
            i0, i1 = r.window_slice()
            f, p = metrics.sprung_accel_psd(acc[i0:i1], r.fs)
            band = (f >= 0.5) & (f <= 10.0)
            a_psd.semilogy(f[band], p[band], label=name)
            a_acc.plot(r.t, metrics.running_rms(metrics.wk_weighted(acc, r.fs), r.fs), label=name)
            a_ft.plot(r.t, metrics.running_rms(r.corner("tire_force", c), r.fs), label=name)
        a_psd.set_title(f"PSD of the sprung acceleration (Fig 4.9a), {cmp.vehicle} {c}")
        a_psd.set_xlabel("frequency [Hz]")
        a_psd.set_ylabel("PSD [(m/s²)²/Hz]")
        a_acc.set_title("running RMS (1 s) of Wk-weighted acceleration (Fig 4.9b)")
        a_acc.set_ylabel("a_comf [m/s²]")
        a_ft.set_title("running RMS (1 s) of the dynamic tire force (Fig 4.9c)")
        a_ft.set_ylabel("Ftire RMS [N]")
        for ax in (a_psd, a_acc, a_ft):
            ax.legend()
            ax.grid(True, alpha=0.3)
        a_acc.set_xlabel("time [s]")
        a_ft.set_xlabel("time [s]")
        alpha_axes(a_alpha)
        path = out_dir / f"{stem}-fig4.9.png"
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    written.append(path)
    return written
