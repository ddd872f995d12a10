"""Comfort vs tire-force Pareto fronts of one strut (thesis Fig 3.9, 3.15, 3.16).

The thesis used a genetic algorithm (``gamultiobj``); here the front is traced by the
epsilon-constraint method, which also finds non-convex parts of a front: between the two
single-objective optima, for levels ``eps`` spaced evenly in ``log``, minimise one cost subject to
the other ``<= eps`` (SLSQP in the optimiser's log-scaled box), warm-started from the
neighbouring point. Half the levels constrain comfort and half the tire force, so both the steep
and the flat end of the front get points. Dominated points are dropped at the end.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
from scipy import optimize

from semiactive.analysis.costs import CostModel
from semiactive.analysis.optimize import LogBox, Optimum, minimize
from semiactive.analysis.struts import StrutDesign
from semiactive.atomic import atomic_path

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class ParetoPoint:
    """One design on the front."""

    comfort: float  # a_comf,RMS [m/s^2]
    tire: float  # F_tire,RMS [N]
    values: tuple[float, ...]  # parameters, SI, design order


@dataclass(frozen=True)
class ParetoFront:
    """Front of one design at one kp, ordered by increasing comfort cost."""

    strut: str
    kp: float
    names: tuple[str, ...]
    points: tuple[ParetoPoint, ...]
    comfort_optimum: Optimum
    tire_optimum: Optimum


def non_dominated(points: Sequence[ParetoPoint]) -> list[ParetoPoint]:
    """Points no other point beats in both costs, sorted by comfort cost."""
    ordered = sorted(points, key=lambda p: (p.comfort, p.tire))
    front: list[ParetoPoint] = []
    for p in ordered:
        if not front or p.tire < front[-1].tire:
            front.append(p)
    return front


def pareto_front(
    model: CostModel,
    design: StrutDesign,
    kp: float,
    points: int = 15,
    progress: Callable[[], None] | None = None,
) -> ParetoFront:
    """Trace the front of ``design`` at main spring ``kp`` [N/m] with up to ``points`` points.

    ``progress()`` is called once per interior point (``points - 2`` times).
    """
    if points < 2:
        raise ValueError("a front needs at least 2 points")
    best_a = minimize(model, design, kp, "comfort")
    best_f = minimize(model, design, kp, "tire")
    scaled = LogBox(design)
    found = [
        ParetoPoint(best_a.costs.comfort, best_a.costs.tire, best_a.values),
        ParetoPoint(best_f.costs.comfort, best_f.costs.tire, best_f.values),
    ]
    n = len(design.parameters)

    def costs_at(x: FloatArray) -> tuple[float, float]:
        c = model.evaluate(design.build(kp, scaled.to_values(x)))
        return c.comfort, c.tire

    def trace(constrained: int, levels: FloatArray, start: Optimum) -> None:
        """Minimise the other cost with cost ``constrained`` <= each level, warm-started."""
        free = 1 - constrained
        x_prev = scaled.to_unit(start.values)
        for eps in levels:

            def slack(x: FloatArray, log_eps: float = math.log(eps)) -> float:
                return log_eps - math.log(costs_at(x)[constrained])

            best: tuple[float, FloatArray] | None = None
            for x0 in (x_prev, scaled.to_unit(best_a.values), scaled.to_unit(best_f.values)):
                res = optimize.minimize(
                    lambda x: math.log(costs_at(x)[free]),
                    x0,
                    method="SLSQP",
                    bounds=[(0.0, 1.0)] * n,
                    constraints=[{"type": "ineq", "fun": slack}],
                    options={"ftol": 1e-12, "maxiter": 300},
                )
                c = costs_at(res.x)
                if c[constrained] <= eps * (1.0 + 1e-6) and (best is None or c[free] < best[0]):
                    best = (c[free], np.asarray(res.x))
            if best is not None:
                x_prev = best[1]
                a, f = costs_at(best[1])
                found.append(ParetoPoint(a, f, tuple(float(v) for v in scaled.to_values(best[1]))))
            if progress is not None:
                progress()

    # Half the levels in comfort (fills the flat, handling end of the front), half in tire
    # force (fills the steep, comfort end); each run walks away from the optimum it starts at.
    interior = points - 2
    n_comfort = (interior + 1) // 2
    a_lo, a_hi = best_a.costs.comfort, best_f.costs.comfort
    f_lo, f_hi = best_f.costs.tire, best_a.costs.tire
    if a_hi > a_lo and f_hi > f_lo:
        trace(0, np.geomspace(a_hi, a_lo, n_comfort + 2)[1:-1], best_f)
        trace(1, np.geomspace(f_hi, f_lo, interior - n_comfort + 2)[1:-1], best_a)
    elif progress is not None:
        for _ in range(interior):  # both optima coincide: the front is a single point
            progress()
    return ParetoFront(
        strut=design.name,
        kp=kp,
        names=design.parameter_names,
        points=tuple(non_dominated(found)),
        comfort_optimum=best_a,
        tire_optimum=best_f,
    )


def write_pareto_csv(fronts: Sequence[ParetoFront], path: Path) -> None:
    """One row per front point: strut, kp, both costs and the parameters (blank if absent)."""
    names = sorted({n for fr in fronts for n in fr.names})
    with atomic_path(path) as tmp, tmp.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["strut", "kp_N_per_m", "comfort_rms_m_s2", "tire_rms_N", *names])
        for fr in fronts:
            for p in fr.points:
                params = dict(zip(fr.names, p.values, strict=True))
                cells = [f"{params[n]:.6g}" if n in params else "" for n in names]
                w.writerow([fr.strut, f"{fr.kp:g}", f"{p.comfort:.6g}", f"{p.tire:.6g}", *cells])
