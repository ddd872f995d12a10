"""The road suite against the passive front: per road, per family, the worst road, one passive
setting for the whole suite (issue 20 item 4).

Pure, like :mod:`semiactive.hil_sim.front` (rows of metrics in, numbers out); the runs are the
campaign layer's job (``semiactive sim suite``). Every road of a suite set
(:mod:`semiactive.hil_sim.suite`, docs/suite.md) gets its own passive front per vehicle, damper
variant and car, and each controller its two gains against it (front.analyse, seed by seed).

**The single best passive setting** is chosen as a production damper is tuned: one setting
for every road, by the declared cost

    J(s) = 1/2 mean_roads(Wk(s, road) / Wk_min(road)) + 1/2 mean_roads(F(s, road) / F_min(road))

where ``Wk`` is the Wk-weighted RMS sprung acceleration, ``F`` the RMS dynamic tire force (means
over seeds), and ``Wk_min``/``F_min`` the best value any passive setting reaches on that road.
The two means are the **suite-mean axes**; a controller sits on the same axes through its own
means, so "a single passive setting beats the default on both suite-mean axes" is answered by
comparing the two normalised means.
"""

from __future__ import annotations

import math
import statistics
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from semiactive.atomic import save_figure
from semiactive.hil_sim import front
from semiactive.hil_sim.evaluate import PASSIVE_PRESETS, Perturbation, RunSpec, row_perturbation
from semiactive.hil_sim.suite import FAMILIES, SuiteRoad

REAR = "rear"
"""Metrics part of the full car's rear corners (``rear_<metric>`` columns)."""
COST_WEIGHT = 0.5
"""Weight of comfort in the single-setting cost J (1 - weight on tire force)."""


@dataclass(frozen=True)
class RoadResult:
    """One road of the suite, for one vehicle, damper variant and car."""

    road: str
    family: str
    vehicle: str
    damper: str
    car: str
    perturbation: str
    report: front.FrontReport
    rear: front.FrontReport | None = None
    """The rear corners' front (full car; the corners a wheelbase preview helps)."""
    best_passive_end_stop: float = math.nan
    """End-stop time [s] of the road's best passive front point by the cost J."""

    def gains(self, controller: str) -> tuple[float, float]:
        d = self.report.controllers.get(controller)
        if d is None:
            return math.nan, math.nan
        return d.comfort_gain.mean, d.handling_gain.mean


@dataclass(frozen=True)
class PassiveSetting:
    """One passive setting over every road of a group, on the suite-mean axes."""

    label: str
    comfort: float
    """mean over roads of Wk / Wk_min [-] (1 = the best passive comfort on every road)"""
    handling: float
    """mean over roads of F / F_min [-]"""

    @property
    def cost(self) -> float:
        return COST_WEIGHT * self.comfort + (1.0 - COST_WEIGHT) * self.handling


@dataclass
class GroupSummary:
    """The suite for one (vehicle, damper, car, perturbation): the unit a car is tuned for."""

    vehicle: str
    damper: str
    car: str
    perturbation: str
    roads: list[RoadResult]
    family_means: dict[str, dict[str, tuple[float, float]]]
    """controller -> family -> (mean comfort gain %, mean tire-force gain %) over its roads"""
    worst: dict[str, tuple[str, float]]
    """controller -> (road, min of its two gains %): the road it does worst on"""
    best_passive: PassiveSetting | None
    controllers_axes: dict[str, PassiveSetting]
    """each controller on the suite-mean axes (label = controller name)"""
    dominating: dict[str, list[str]] = field(default_factory=dict)
    """controller -> passive settings better on both suite-mean axes (empty: none)"""


def _normalised_axes(
    roads: Sequence[RoadResult],
) -> tuple[dict[str, PassiveSetting], dict[str, PassiveSetting]]:
    """Every passive setting present on every road, and every controller, on the suite-mean
    axes (Wk / Wk_min, F / F_min averaged over roads)."""
    per_setting: dict[str, list[tuple[float, float]]] = defaultdict(list)
    per_ctl: dict[str, list[tuple[float, float]]] = defaultdict(list)
    for rr in roads:
        pts = rr.report.passive
        if not pts:
            continue
        wk_min = min(p.comfort.mean for p in pts)
        f_min = min(p.handling.mean for p in pts)
        for p in pts:
            per_setting[p.label].append((p.comfort.mean / wk_min, p.handling.mean / f_min))
        for name, d in rr.report.controllers.items():
            per_ctl[name].append((d.comfort.mean / wk_min, d.handling.mean / f_min))
    n = len([r for r in roads if r.report.passive])

    def axes(values: dict[str, list[tuple[float, float]]]) -> dict[str, PassiveSetting]:
        return {
            k: PassiveSetting(
                k, statistics.fmean(v[0] for v in vs), statistics.fmean(v[1] for v in vs)
            )
            for k, vs in values.items()
            if len(vs) == n and n > 0
        }

    return axes(per_setting), axes(per_ctl)


def _best_end_stop(rep: front.FrontReport, rows: Sequence[Mapping[str, Any]]) -> float:
    """End-stop time [s] of the front point with the lowest cost J on this road."""
    pts = rep.front_points()
    if not pts:
        return math.nan
    wk_min = min(p.comfort.mean for p in rep.passive)
    f_min = min(p.handling.mean for p in rep.passive)
    best = min(
        pts,
        key=lambda p: (
            COST_WEIGHT * p.comfort.mean / wk_min + (1.0 - COST_WEIGHT) * p.handling.mean / f_min
        ),
    )
    times = [
        float(r.get("end_stop_time", math.nan))
        for r in rows
        if r["controller"] == best.preset and float(r["setting"]) == best.setting
    ]
    finite = [t for t in times if math.isfinite(t)]
    return statistics.fmean(finite) if finite else math.nan


def _plant_label(row: Mapping[str, Any]) -> str:
    return front.passive_perturbation(row_perturbation(row)).label()


def analyse_suite(
    rows: Sequence[Mapping[str, Any]], roads: Sequence[SuiteRoad]
) -> list[GroupSummary]:
    """Group the campaign rows of a suite run and measure every road against its front."""
    by_path = {str(r.path): r for r in roads}
    ok = [r for r in rows if r.get("status", "ok") == "ok" and str(r["scenario"]) in by_path]
    groups: dict[tuple[str, str, str], list[Mapping[str, Any]]] = defaultdict(list)
    for r in ok:
        groups[(str(r["vehicle"]), str(r["damper"]), str(r.get("config") or ""))].append(r)
    out: list[GroupSummary] = []
    for (vehicle, damper, car), grows in sorted(groups.items()):
        by_pert: dict[str, list[RoadResult]] = defaultdict(list)
        for road in roads:
            rrows = [r for r in grows if str(r["scenario"]) == str(road.path)]
            if not rrows:
                continue
            parts = ["", REAR] if vehicle == "full" else [""]
            reports = front.analyse(rrows, parts=parts)
            whole = {r.perturbation: r for r in reports if r.part == ""}
            rear = {r.perturbation: r for r in reports if r.part == REAR}
            plant_of = {
                row_perturbation(r).label(): _plant_label(r)
                for r in rrows
                if r["controller"] not in PASSIVE_PRESETS
            }
            for pert, rep in whole.items():
                plant = plant_of.get(pert, pert)
                passive_rows = [
                    r
                    for r in rrows
                    if r["controller"] in PASSIVE_PRESETS and _plant_label(r) == plant
                ]
                by_pert[pert].append(
                    RoadResult(
                        road.name,
                        road.family,
                        vehicle,
                        damper,
                        car or "sts",
                        pert,
                        rep,
                        rear.get(pert),
                        _best_end_stop(rep, passive_rows),
                    )
                )
        for pert, rres in sorted(by_pert.items()):
            out.append(_summarise(vehicle, damper, car or "sts", pert, rres))
    return out


def _summarise(
    vehicle: str, damper: str, car: str, pert: str, roads: list[RoadResult]
) -> GroupSummary:
    names = sorted({n for r in roads for n in r.report.controllers})
    family_means: dict[str, dict[str, tuple[float, float]]] = {}
    worst: dict[str, tuple[str, float]] = {}
    for name in names:
        fam: dict[str, tuple[float, float]] = {}
        for f in FAMILIES:
            g = [r.gains(name) for r in roads if r.family == f]
            g = [x for x in g if math.isfinite(x[0]) and math.isfinite(x[1])]
            if g:
                fam[f] = (statistics.fmean(x[0] for x in g), statistics.fmean(x[1] for x in g))
        family_means[name] = fam
        scored = [(r.road, min(r.gains(name))) for r in roads if math.isfinite(min(r.gains(name)))]
        if scored:
            worst[name] = min(scored, key=lambda x: x[1])
    settings, ctl_axes = _normalised_axes(roads)
    best = min(settings.values(), key=lambda s: s.cost) if settings else None
    dominating = {
        name: sorted(
            s.label
            for s in settings.values()
            if s.comfort < ax.comfort and s.handling < ax.handling
        )
        for name, ax in ctl_axes.items()
    }
    return GroupSummary(
        vehicle, damper, car, pert, roads, family_means, worst, best, ctl_axes, dominating
    )


# ---------------------------------------------------------------------------------------------
# output


def format_suite(groups: Sequence[GroupSummary], controllers: Sequence[str]) -> str:
    """Per group: a table of roads x controllers (comfort / tire-force gain, %), family means,
    the worst road and the single best passive setting."""
    lines: list[str] = []
    for g in groups:
        names = [c for c in controllers if any(c in r.report.controllers for r in g.roads)]
        lines.append(
            f"== {g.vehicle} car / damper {g.damper} / car {Path(g.car).stem} / {g.perturbation}"
            f"  ({len(g.roads)} roads; cell = comfort gain at equal tire force / tire-force "
            "gain at equal comfort, % mean over seeds, + = beyond the passive front)"
        )
        head = f"{'road':28s} {'family':9s} " + " ".join(f"{n[:17]:>17s}" for n in names)
        lines.append(head)
        lines.append("-" * len(head))
        for r in g.roads:
            cells = []
            for n in names:
                c, h = r.gains(n)
                cells.append(f"{c:+7.1f} /{h:+7.1f}" if math.isfinite(c) else f"{'-':>17s}")
            lines.append(f"{r.road:28s} {r.family:9s} " + " ".join(f"{x:>17s}" for x in cells))
        for f in FAMILIES:
            cells = []
            for n in names:
                m = g.family_means.get(n, {}).get(f)
                cells.append(f"{m[0]:+7.1f} /{m[1]:+7.1f}" if m else f"{'-':>17s}")
            if any(c.strip() != "-" for c in cells):
                lines.append(f"{'mean ' + f:28s} {'':9s} " + " ".join(f"{x:>17s}" for x in cells))
        cells = []
        for n in names:
            w = g.worst.get(n)
            cells.append(f"{w[1]:+.1f} {w[0].split('/')[-1][:9]}" if w else "-")
        lines.append(
            f"{'worst road (min gain)':28s} {'':9s} " + " ".join(f"{x:>17s}" for x in cells)
        )
        if g.roads and g.roads[0].rear is not None:
            cells = []
            for n in names:
                vals = [
                    r.rear.controllers[n].comfort_gain.mean
                    for r in g.roads
                    if r.rear is not None and n in r.rear.controllers and r.family == "random"
                ]
                cells.append(f"{statistics.fmean(vals):+7.1f}" if vals else "-")
            lines.append(
                f"{'rear comfort, random roads':28s} {'':9s} "
                + " ".join(f"{x:>17s}" for x in cells)
            )
        if g.best_passive is not None:
            b = g.best_passive
            lines.append(
                f"single best passive setting over the suite (cost J = {COST_WEIGHT:g} Wk/Wk_min"
                f" + {1 - COST_WEIGHT:g} F/F_min, means over roads): {b.label}  "
                f"(Wk/Wk_min {b.comfort:.3f}, F/F_min {b.handling:.3f}, J {b.cost:.3f})"
            )
        for n in names:
            ax = g.controllers_axes.get(n)
            if ax is None:
                continue
            dom = g.dominating.get(n, [])
            verdict = (
                f"beaten on both axes by {len(dom)} passive setting(s): {', '.join(dom[:4])}"
                if dom
                else "no single passive setting better on both axes"
            )
            lines.append(
                f"  {n:24s} Wk/Wk_min {ax.comfort:.3f}  F/F_min {ax.handling:.3f}  "
                f"J {ax.cost:.3f}  {verdict}"
            )
        lines.append("")
    return "\n".join(lines)


def suite_json(groups: Sequence[GroupSummary]) -> list[dict[str, Any]]:
    """The summaries as JSON-able dicts (NaN -> None); each road with its front report."""

    def clean(v: Any) -> Any:
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {str(k): clean(x) for k, x in v.items()}
        if isinstance(v, list | tuple):
            return [clean(x) for x in v]
        return v

    out = []
    for g in groups:
        d: dict[str, Any] = {
            "vehicle": g.vehicle,
            "damper": g.damper,
            "car": g.car,
            "perturbation": g.perturbation,
            "family_means": g.family_means,
            "worst": g.worst,
            "best_passive": asdict(g.best_passive) if g.best_passive else None,
            "controllers_axes": {k: asdict(v) for k, v in g.controllers_axes.items()},
            "dominating": g.dominating,
            "roads": [
                {
                    "road": r.road,
                    "family": r.family,
                    "gains": {n: r.gains(n) for n in r.report.controllers},
                    "rear_gains": (
                        {
                            n: (c.comfort_gain.mean, c.handling_gain.mean)
                            for n, c in r.rear.controllers.items()
                        }
                        if r.rear is not None
                        else None
                    ),
                    "end_stop_time": {
                        n: c.end_stop_time.mean for n, c in r.report.controllers.items()
                    },
                    "best_passive_end_stop": r.best_passive_end_stop,
                    "front": front.front_json([r.report])[0],
                }
                for r in g.roads
            ],
        }
        out.append(clean(d))
    return out


def plot_gains(group: GroupSummary, controllers: Sequence[str], path: Path) -> Path:
    """Bar chart of each controller's two gains per road (one figure per group)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    names = [c for c in controllers if any(c in r.report.controllers for r in group.roads)]
    labels = [r.road.split("/")[-1] for r in group.roads]
    x = np.arange(len(labels))
    width = 0.8 / max(1, len(names))
    fig, axes = plt.subplots(2, 1, figsize=(max(8.0, 0.45 * len(labels) + 3), 7.5), sharex=True)
    for k, n in enumerate(names):
        g = [r.gains(n) for r in group.roads]
        for ax, col in zip(axes, (0, 1), strict=True):
            ax.bar(x + (k - (len(names) - 1) / 2) * width, [v[col] for v in g], width,
                   label=n, color=f"C{k % 10}")  # fmt: skip
    for ax, title in zip(
        axes,
        ("comfort gain at equal tire force [%]", "tire-force gain at equal comfort [%]"),
        strict=True,
    ):
        ax.axhline(0.0, color="k", lw=0.8)
        ax.axhline(-1.0, color="tab:red", lw=0.6, ls="--")
        ax.set_ylabel(title, fontsize=8)
        ax.grid(True, axis="y", alpha=0.3)
    axes[0].legend(fontsize=7, ncol=min(4, max(1, len(names))), loc="best")
    axes[1].set_xticks(x, labels, rotation=60, ha="right", fontsize=7)
    axes[0].set_title(
        f"road suite against the passive front: {group.vehicle} car, damper {group.damper}, "
        f"car {Path(group.car).stem}, {group.perturbation} (dashed: -1 %)",
        fontsize=9,
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    return path


def group_label(group: GroupSummary) -> str:
    pert = "" if group.perturbation == "nominal" else "-" + group.perturbation.replace(",", "-")
    return f"{group.vehicle}-{group.damper}-{Path(group.car).stem}{pert}"


# ---------------------------------------------------------------------------------------------
# the runs of a suite


FULL_CAR_ONLY_SUFFIX = "_preview"
"""Presets with this suffix (wheelbase preview) only run on the full car."""


def suite_specs(
    roads: Sequence[SuiteRoad],
    seeds: Sequence[int],
    *,
    vehicles: Sequence[str],
    dampers: Sequence[str],
    controllers: Sequence[str],
    cars: Sequence[str | None] = (None,),
    perturbation: Perturbation | None = None,
) -> list[RunSpec]:
    """Every run of a suite: each road's front (front.front_specs) and the controllers, on each
    vehicle the road is made for, each damper variant and car. Duplicates are removed (a
    perturbation that leaves the car alone shares the nominal passive runs)."""
    specs: list[RunSpec] = []
    for road in roads:
        for vehicle in vehicles:
            if vehicle not in road.vehicles:
                continue
            names = [
                c for c in controllers if vehicle == "full" or not c.endswith(FULL_CAR_ONLY_SUFFIX)
            ]
            for damper in dampers:
                for car in cars:
                    specs += front.front_specs(
                        str(road.path), vehicle, damper, seeds, names,
                        perturbation=perturbation, config=car,
                    )  # fmt: skip
    return list({s.key(): s for s in specs}.values())
