"""Optimal costs and parameters over a range of main-spring stiffness (thesis Fig 3.6-3.8,
3.13, 3.14): for every strut, objective and kp, the single-objective optimum.

Each kp warm-starts from the optimum at the previous kp, so a sweep costs little more than its
first point; the improvement of every strut over Y1 (the figures' "% improvement") is derived
from the same table.
"""

from __future__ import annotations

import csv
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from semiactive.analysis.costs import CostModel
from semiactive.analysis.optimize import Optimum, minimize
from semiactive.analysis.struts import StrutDesign
from semiactive.atomic import atomic_path

DEFAULT_KP: tuple[float, ...] = tuple(float(k) for k in range(10_000, 100_001, 10_000))


@dataclass(frozen=True)
class SweepResult:
    """All optima of a sweep, keyed by (strut, objective) and ordered by kp."""

    kps: tuple[float, ...]
    optima: dict[tuple[str, str], tuple[Optimum, ...]]

    def improvement(self, strut: str, objective: str, reference: str = "Y1") -> list[float]:
        """Percent improvement of ``strut`` over ``reference`` at every kp (positive = better)."""
        ref = self.optima[(reference, objective)]
        own = self.optima[(strut, objective)]
        return [100.0 * (r.value - o.value) / r.value for r, o in zip(ref, own, strict=True)]


def sweep(
    model: CostModel,
    designs: Sequence[StrutDesign],
    objectives: Sequence[str],
    kps: Sequence[float] = DEFAULT_KP,
    progress: Callable[[], None] | None = None,
) -> SweepResult:
    """Optimise every design for every objective at every ``kps`` [N/m] (ascending order)."""
    ordered = tuple(sorted(float(k) for k in kps))
    optima: dict[tuple[str, str], tuple[Optimum, ...]] = {}
    for design in designs:
        for objective in objectives:
            row: list[Optimum] = []
            for kp in ordered:
                guesses = [row[-1].values] if row else []
                # with a warm start one quasi-random start per parameter keeps the search honest
                starts = len(design.parameters) if row else None
                row.append(
                    minimize(model, design, kp, objective, guesses=guesses, random_starts=starts)
                )
                if progress is not None:
                    progress()
            optima[(design.name, objective)] = tuple(row)
    return SweepResult(ordered, optima)


def write_sweep_csv(result: SweepResult, path: Path) -> None:
    """One row per (strut, objective, kp): costs, improvement over Y1 (if swept), parameters."""
    names = sorted({n for row in result.optima.values() for o in row for n in o.names})
    with atomic_path(path) as tmp, tmp.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(
            [
                "strut",
                "objective",
                "kp_N_per_m",
                "comfort_rms_m_s2",
                "tire_rms_N",
                "improvement_over_Y1_percent",
                *names,
            ]
        )
        for (strut, objective), row in result.optima.items():
            improvement: list[float | str] = (
                list(result.improvement(strut, objective))
                if ("Y1", objective) in result.optima
                else [""] * len(row)
            )
            for o, imp in zip(row, improvement, strict=True):
                params = o.parameters()
                w.writerow(
                    [
                        strut,
                        objective,
                        f"{o.kp:g}",
                        f"{o.costs.comfort:.6g}",
                        f"{o.costs.tire:.6g}",
                        imp if imp == "" else f"{imp:.3f}",
                        *(f"{params[n]:.6g}" if n in params else "" for n in names),
                    ]
                )
