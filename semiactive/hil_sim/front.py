"""The passive front: the yardstick every semi-active controller is measured against.

A passive damper is characterised by two numbers on a road: comfort (ISO 2631 Wk-weighted RMS
sprung acceleration, thesis Eq 3.13 / section 4.5) and road holding (RMS dynamic tire force,
Eq 3.7). Sweeping every passive setting a user could pick gives a cloud of points whose
lower-left boundary (the Pareto set: no other setting is better on both) is the **passive
front** (thesis Fig 3.9 / 3.15 are such fronts for mechanical struts). The settings are

* the MR damper at a constant current, 0 to 4.2 A in steps of at most 0.1 A, and
* the MR damper emulating a linear damper ``F = -c v`` through the inverse map (c = 500 to
  8000 N s/m): the thesis's linear optimum (section 4.2, 1500-2500 N s/m) is reachable with
  the same hardware, so a controller must beat it too.

A controller is then judged by its distance to the front on the same roads and sensor noise
(seed by seed): the **comfort gain at equal tire force** (how much lower its Wk acceleration is
than the front's at the controller's own tire force, interpolated linearly along the front) and
the **tire-force gain at equal comfort**; positive = beyond the front. When the controller's
tire force (comfort) lies outside the range the front spans, the comparison is made with the
front's end point and flagged (``at_end``): no passive setting reaches that tire force.

This module is pure (rows of metrics in, numbers out); running the simulations is the campaign
layer's job (``semiactive sim front``).
"""

from __future__ import annotations

import math
import statistics
from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from semiactive.atomic import save_figure
from semiactive.hil_sim.evaluate import PASSIVE_PRESETS, Perturbation, RunSpec, row_perturbation

COMFORT = "accel_wk_rms"
"""Comfort metric (x axis): Wk-weighted RMS sprung acceleration [m/s^2]."""
HANDLING = "tire_force_rms"
"""Road-holding metric (y axis): RMS dynamic tire force [N]."""

DEFAULT_CURRENTS: tuple[float, ...] = tuple(round(0.1 * k, 10) for k in range(43))
"""Constant currents of the front [A]: 0 to 4.2 A in 0.1 A steps."""
DEFAULT_DAMPINGS: tuple[float, ...] = (
    500.0, 750.0, 1000.0, 1250.0, 1500.0, 1750.0, 2000.0, 2250.0, 2500.0, 3000.0, 3500.0,
    4000.0, 5000.0, 6000.0, 8000.0,
)  # fmt: skip
"""Linear-damper emulations of the front [N s/m]: 500 to 8000, dense around the thesis's
1500-2500 N s/m optimum (section 4.2)."""
DEFAULT_CONTROLLERS: tuple[str, ...] = (
    "clipped_optimal",
    "adaptive_thesis",
    "adaptive_thesis_literal",
    "skyhook",
    "groundhook",
)
"""Controllers reported by default (any preset of ``evaluate.CONTROLLER_PRESETS`` may be named)."""


def passive_perturbation(p: Perturbation) -> Perturbation:
    """What the passive settings are run with under perturbation ``p``: only what changes the
    car itself (sprung mass, true damper force). Sensor noise, sample rate and latency do not
    touch a constant current, and the linear emulations keep the nominal sensors, so the front
    is never weakened by a perturbation meant for the controllers."""
    return Perturbation(sprung_mass_scale=p.sprung_mass_scale, map_scale=p.map_scale)


def front_specs(
    scenario: str,
    vehicle: str,
    damper: str,
    seeds: Sequence[int],
    controllers: Sequence[str] = DEFAULT_CONTROLLERS,
    *,
    currents: Sequence[float] = DEFAULT_CURRENTS,
    dampings: Sequence[float] = DEFAULT_DAMPINGS,
    perturbation: Perturbation | None = None,
    config: str | None = None,
) -> list[RunSpec]:
    """Every run of one front: the passive settings and the controllers on each seed."""
    if not seeds:
        raise ValueError("a front needs at least one seed")
    if not currents and not dampings:
        raise ValueError("a front needs passive settings (currents or dampings)")
    p = perturbation or Perturbation()
    pp = passive_perturbation(p)
    specs: list[RunSpec] = []
    for seed in seeds:
        common = dict(scenario=scenario, vehicle=vehicle, damper=damper, seed=int(seed))
        for i in currents:
            specs.append(
                RunSpec(**common, controller="constant_current", setting=float(i),  # type: ignore[arg-type]
                        perturbation=pp, config=config)
            )  # fmt: skip
        for c in dampings:
            specs.append(
                RunSpec(**common, controller="linear", setting=float(c),  # type: ignore[arg-type]
                        perturbation=pp, config=config)
            )  # fmt: skip
        for name in controllers:
            specs.append(
                RunSpec(**common, controller=name, setting=None,  # type: ignore[arg-type]
                        perturbation=p, config=config)
            )  # fmt: skip
    return specs


# ---------------------------------------------------------------------------------------------
# geometry of the front


Point = tuple[float, float]


def pareto_front(points: Sequence[Point]) -> list[int]:
    """Indices of the non-dominated points (minimising both coordinates), sorted by x
    ascending (so y descending). Non-finite points are ignored."""
    order = sorted(
        (i for i, (x, y) in enumerate(points) if math.isfinite(x) and math.isfinite(y)),
        key=lambda i: (points[i][0], points[i][1]),
    )
    front: list[int] = []
    best_y = math.inf
    for i in order:
        y = points[i][1]
        if y < best_y:
            front.append(i)
            best_y = y
    return front


def _interp(xs: Sequence[float], ys: Sequence[float], x: float) -> tuple[float, bool]:
    """Linear interpolation of y(x) on increasing ``xs``; clamped to the ends (flag True)."""
    if x <= xs[0]:
        return ys[0], x < xs[0]
    if x >= xs[-1]:
        return ys[-1], x > xs[-1]
    for k in range(1, len(xs)):
        if x <= xs[k]:
            x0, x1, y0, y1 = xs[k - 1], xs[k], ys[k - 1], ys[k]
            return (y0 + (y1 - y0) * (x - x0) / (x1 - x0) if x1 > x0 else min(y0, y1)), False
    return ys[-1], True  # pragma: no cover  (the loop always returns)


def front_gains(front: Sequence[Point], point: Point) -> tuple[float, float, bool, bool]:
    """(comfort gain [%] at equal tire force, tire-force gain [%] at equal comfort, and whether
    each was taken at an end of the front) of ``point`` against ``front`` (sorted by x, from
    :func:`pareto_front`). Positive gains: the point is beyond the front."""
    xs = [p[0] for p in front]
    ys = [p[1] for p in front]
    x, y = point
    # x as a function of y: the front's y decreases with x, so reverse for increasing ys
    x_front, x_end = _interp(ys[::-1], xs[::-1], y)
    y_front, y_end = _interp(xs, ys, x)
    comfort_gain = 100.0 * (x_front - x) / x_front if x_front else math.nan
    handling_gain = 100.0 * (y_front - y) / y_front if y_front else math.nan
    return comfort_gain, handling_gain, x_end, y_end


# ---------------------------------------------------------------------------------------------
# analysis of campaign rows


@dataclass(frozen=True)
class Spread:
    """Mean, standard deviation (sample, 0 for one value), min and max over seeds."""

    mean: float
    std: float
    min: float
    max: float
    n: int

    @staticmethod
    def of(values: Iterable[float]) -> Spread:
        v = [float(x) for x in values if math.isfinite(float(x))]
        if not v:
            return Spread(math.nan, math.nan, math.nan, math.nan, 0)
        std = statistics.stdev(v) if len(v) > 1 else 0.0
        return Spread(statistics.fmean(v), std, min(v), max(v), len(v))


@dataclass(frozen=True)
class PassivePoint:
    """One passive setting, averaged over seeds; ``on_front``: on the front of the means."""

    preset: str
    setting: float
    comfort: Spread
    handling: Spread
    on_front: bool

    @property
    def label(self) -> str:
        return (
            f"{self.setting:g} A" if self.preset == "constant_current" else f"{self.setting:g} Ns/m"
        )


@dataclass(frozen=True)
class ControllerDistance:
    """A controller against the front, seed by seed."""

    controller: str
    comfort: Spread
    """Its Wk-weighted RMS acceleration [m/s^2]."""
    handling: Spread
    """Its RMS dynamic tire force [N]."""
    comfort_gain: Spread
    """Comfort gain at equal tire force [%] (positive = better than the front)."""
    handling_gain: Spread
    """Tire-force gain at equal comfort [%] (positive = better than the front)."""
    comfort_gain_at_end: int
    """Seeds whose comfort gain was taken at an end of the front (tire force outside it)."""
    handling_gain_at_end: int
    end_stop_time: Spread
    """Time in end-stop contact [s] (0 if the plant has no end stops)."""


@dataclass
class FrontReport:
    """The front of one (scenario, vehicle, damper, perturbation) and a metrics part
    (``""`` = the whole metrics window, ``seg0``/``seg1`` = one road segment)."""

    scenario: str
    vehicle: str
    damper: str
    perturbation: str
    part: str
    seeds: list[int]
    passive: list[PassivePoint]
    controllers: dict[str, ControllerDistance]
    best_passive: dict[str, str] = field(default_factory=dict)
    """Best passive setting for comfort and for tire force (on the means)."""

    @property
    def title(self) -> str:
        part = f", {self.part}" if self.part else ""
        return (
            f"{scenario_label(self.scenario)} / {self.vehicle} car / damper {self.damper} / "
            f"{self.perturbation}{part}"
        )

    def front_points(self) -> list[PassivePoint]:
        return sorted((p for p in self.passive if p.on_front), key=lambda p: p.comfort.mean)


def _metric(row: Mapping[str, Any], part: str, name: str) -> float:
    key = f"{part}_{name}" if part else name
    v = row.get(key, math.nan)
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _perturbation_label(row: Mapping[str, Any]) -> str:
    return row_perturbation(row).label()


def parts_of(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """Metric parts present in the rows: ``""`` and every ``segK`` prefix."""
    parts = {""}
    for row in rows:
        for k in row:
            if k.startswith("seg") and k.endswith("_" + COMFORT):
                parts.add(k[: -len(COMFORT) - 1])
    return sorted(parts)


def analyse(
    rows: Sequence[Mapping[str, Any]], parts: Sequence[str] | None = None
) -> list[FrontReport]:
    """Fronts and controller distances of campaign rows (``evaluate.run_row`` output).

    Rows are grouped by scenario, vehicle and damper; a controller row with perturbation P is
    measured against the passive rows run with :func:`passive_perturbation` of P, seed by seed.
    Failed rows are ignored (the caller reports them).
    """
    ok = [r for r in rows if r.get("status", "ok") == "ok"]
    groups: dict[tuple[str, str, str], list[Mapping[str, Any]]] = defaultdict(list)
    for r in ok:
        groups[(str(r["scenario"]), str(r["vehicle"]), str(r["damper"]))].append(r)
    reports: list[FrontReport] = []
    for (scenario, vehicle, damper), grows in sorted(groups.items()):
        for part in parts if parts is not None else parts_of(grows):
            reports.extend(_analyse_group(scenario, vehicle, damper, part, grows))
    return reports


def _passive_key(row: Mapping[str, Any]) -> str:
    return passive_perturbation(row_perturbation(row)).label()


def _analyse_group(
    scenario: str, vehicle: str, damper: str, part: str, rows: Sequence[Mapping[str, Any]]
) -> list[FrontReport]:
    passive = [r for r in rows if r["controller"] in PASSIVE_PRESETS]
    active = [r for r in rows if r["controller"] not in PASSIVE_PRESETS]
    by_plant: dict[str, list[Mapping[str, Any]]] = defaultdict(list)
    for r in passive:
        by_plant[_passive_key(r)].append(r)
    # the controllers of each perturbation (the nominal one even with no controller rows)
    pert_of: dict[str, str] = {}
    for r in active:
        pert_of[_perturbation_label(r)] = _passive_key(r)
    for plant in by_plant:
        pert_of.setdefault(plant, plant)
    out: list[FrontReport] = []
    for pert, plant in sorted(pert_of.items()):
        prow = by_plant.get(plant, [])
        if not prow:
            continue
        crow = [r for r in active if _perturbation_label(r) == pert]
        out.append(_report(scenario, vehicle, damper, pert, part, prow, crow))
    return out


def _report(
    scenario: str,
    vehicle: str,
    damper: str,
    pert: str,
    part: str,
    passive: Sequence[Mapping[str, Any]],
    active: Sequence[Mapping[str, Any]],
) -> FrontReport:
    seeds = sorted({int(r["seed"]) for r in passive})
    # passive points per seed and averaged
    per_seed: dict[int, list[Point]] = defaultdict(list)
    settings: dict[tuple[str, float], list[Point]] = defaultdict(list)
    for r in passive:
        pt = (_metric(r, part, COMFORT), _metric(r, part, HANDLING))
        per_seed[int(r["seed"])].append(pt)
        settings[(str(r["controller"]), float(r["setting"]))].append(pt)
    keys = sorted(settings)
    means = [
        (statistics.fmean(p[0] for p in settings[k]), statistics.fmean(p[1] for p in settings[k]))
        for k in keys
    ]
    on_front = set(pareto_front(means))
    points = [
        PassivePoint(
            preset, setting,
            Spread.of(p[0] for p in settings[(preset, setting)]),
            Spread.of(p[1] for p in settings[(preset, setting)]),
            i in on_front,
        )
        for i, (preset, setting) in enumerate(keys)
    ]  # fmt: skip
    fronts = {s: [per_seed[s][i] for i in pareto_front(per_seed[s])] for s in seeds if per_seed[s]}
    controllers: dict[str, ControllerDistance] = {}
    names = sorted({str(r["controller"]) for r in active})
    for name in names:
        rows = [r for r in active if r["controller"] == name and int(r["seed"]) in fronts]
        cg, hg, cends, hends = [], [], 0, 0
        for r in rows:
            pt = (_metric(r, part, COMFORT), _metric(r, part, HANDLING))
            c, h, c_end, h_end = front_gains(fronts[int(r["seed"])], pt)
            cg.append(c)
            hg.append(h)
            cends += int(c_end)
            hends += int(h_end)
        controllers[name] = ControllerDistance(
            controller=name,
            comfort=Spread.of(_metric(r, part, COMFORT) for r in rows),
            handling=Spread.of(_metric(r, part, HANDLING) for r in rows),
            comfort_gain=Spread.of(cg),
            handling_gain=Spread.of(hg),
            comfort_gain_at_end=cends,
            handling_gain_at_end=hends,
            end_stop_time=Spread.of(_metric(r, part, "end_stop_time") for r in rows),
        )
    best: dict[str, str] = {}
    if points:
        best["comfort"] = min(points, key=lambda p: p.comfort.mean).label
        best["handling"] = min(points, key=lambda p: p.handling.mean).label
    return FrontReport(scenario, vehicle, damper, pert, part, seeds, points, controllers, best)


# ---------------------------------------------------------------------------------------------
# output


def _pm(s: Spread, digits: int = 1) -> str:
    if s.n == 0:
        return "-"
    return f"{s.mean:+.{digits}f} ± {s.std:.{digits}f}"


def format_front(reports: Sequence[FrontReport]) -> str:
    """Plain-text tables: the front, then each controller's distance to it."""
    lines: list[str] = []
    for rep in reports:
        lines.append(f"== {rep.title}  (seeds {', '.join(map(str, rep.seeds))})")
        fp = rep.front_points()
        lines.append(
            "passive front (means over seeds): "
            + ", ".join(f"{p.label} ({p.comfort.mean:.3f}, {p.handling.mean:.0f} N)" for p in fp)
        )
        if rep.best_passive:
            lines.append(
                f"best passive for comfort: {rep.best_passive['comfort']}; "
                f"for tire force: {rep.best_passive['handling']}"
            )
        if rep.controllers:
            head = (
                f"{'controller':20s} {'Wk accel [m/s^2]':>17s} {'RMS Ftire [N]':>14s} "
                f"{'comfort gain %':>16s} {'Ftire gain %':>16s} {'end stop [s]':>12s}"
            )
            lines.append(head)
            for name, d in rep.controllers.items():
                ce = f"{'*' if d.comfort_gain_at_end else ' '}"
                he = f"{'*' if d.handling_gain_at_end else ' '}"
                lines.append(
                    f"{name:20s} {d.comfort.mean:17.3f} {d.handling.mean:14.0f} "
                    f"{_pm(d.comfort_gain):>15s}{ce} {_pm(d.handling_gain):>15s}{he} "
                    f"{d.end_stop_time.mean:12.3f}"
                )
            lines.append(
                "gains: mean ± std over seeds, at equal tire force (comfort) and at equal "
                "comfort (tire force); + = beyond the passive front; * = some seeds outside "
                "the front's range (compared with its end point)"
            )
        lines.append("")
    return "\n".join(lines)


def front_json(reports: Sequence[FrontReport]) -> list[dict[str, Any]]:
    """The reports as JSON-able dicts (NaN -> None)."""

    def clean(v: Any) -> Any:
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, list | tuple):
            return [clean(x) for x in v]
        return v

    out = []
    for rep in reports:
        d = asdict(rep)
        d["title"] = rep.title
        d["front"] = [p.label for p in rep.front_points()]
        out.append(clean(d))
    return out


def plot_front(report: FrontReport, path: Path) -> Path:
    """A Pareto figure like thesis Fig 3.9: passive settings, the front, controllers with their
    seed spread (error bars: one standard deviation)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 5.5))
    cc = [p for p in report.passive if p.preset == "constant_current"]
    lin = [p for p in report.passive if p.preset == "linear"]
    if cc:
        sc = ax.scatter(
            [p.comfort.mean for p in cc], [p.handling.mean for p in cc],
            c=[p.setting for p in cc], cmap="viridis", s=14, label="constant current",
        )  # fmt: skip
        fig.colorbar(sc, ax=ax, label="current [A]")
    if lin:
        ax.scatter(
            [p.comfort.mean for p in lin], [p.handling.mean for p in lin],
            marker="s", s=22, facecolors="none", edgecolors="tab:gray",
            label="linear emulation 500-8000 N s/m",
        )  # fmt: skip
        for p in lin:
            if p.setting in (500.0, 1500.0, 2500.0, 8000.0):
                ax.annotate(f"{p.setting:g}", (p.comfort.mean, p.handling.mean), fontsize=7)
    fp = report.front_points()
    ax.plot(
        [p.comfort.mean for p in fp], [p.handling.mean for p in fp], "k-", lw=1.2,
        label="passive front (means)",
    )  # fmt: skip
    for k, (name, d) in enumerate(report.controllers.items()):
        ax.errorbar(
            d.comfort.mean, d.handling.mean, xerr=d.comfort.std, yerr=d.handling.std,
            fmt="o", ms=7, capsize=3, color=f"C{(k + 1) % 10}",
            label=f"{name} ({d.comfort_gain.mean:+.1f} % comfort, "
            f"{d.handling_gain.mean:+.1f} % Ftire)",
        )  # fmt: skip
    ax.set_xlabel("Wk-weighted RMS sprung acceleration [m/s$^2$]")
    ax.set_ylabel("RMS dynamic tire force [N]")
    ax.set_title(report.title, fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    return path


def plot_name(report: FrontReport) -> str:
    """File name of a report's plot (no directory)."""
    pert = "" if report.perturbation == "nominal" else "-" + report.perturbation.replace(",", "-")
    part = f"-{report.part}" if report.part else ""
    return (
        f"front-{scenario_label(report.scenario)}-{report.vehicle}-{report.damper}{pert}{part}.png"
    )


def scenario_label(scenario: str) -> str:
    """A scenario name as given, or a scenario file's stem."""
    p = Path(scenario)
    return p.stem if p.suffix in (".yaml", ".yml") else scenario
