"""Passive fallback damping of a vehicle and the coil current that realises it.

When the controller cannot run (FAILSAFE/DEGRADED), the damper holds one constant current and
behaves like a passive strut, Y1 of Eq 3.18. This module chooses that current per vehicle:

1. For each distinct corner (ms, mu, kt, kp from the config) find the two single-objective
   optima of Y1: comfort ``a*`` (Eq 3.14) and tire force ``F*`` (Eq 3.8).
2. **Balance**: the constant damping ``c_bal`` minimising ``J(c) = a(c)/a* + F(c)/F*``, i.e. the
   sum of each cost normalised by its own optimum (equal weight to ride and handling; J >= 2,
   and J - 2 is the combined fractional loss against the two unattainable ideals).
3. The current whose damper-map force best matches the linear damper ``Fd = -c_bal v`` in least
   squares over rattle velocities ``|v| <= v_max`` (0.5 m/s by default, clipped to the map's
   velocity grid, uniform weighting).
4. One suggested failsafe current for the vehicle: the same least-squares fit pooled over all
   four corners (each corner's ``c_bal``), which equals step 3 when the corners are alike.

The road and speed only scale both costs (section 3.1), so ``c_bal`` hardly depends on them;
the defaults are the thesis's (class B at 25 m/s).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt
from scipy import optimize

from semiactive.analysis.costs import CostModel, Costs
from semiactive.analysis.optimize import Optimum, minimize
from semiactive.analysis.quarter_car import QuarterCar, Road
from semiactive.analysis.struts import STRUTS
from semiactive.config import CORNERS, Config
from semiactive.errors import UserError

FloatArray = npt.NDArray[np.float64]

DEFAULT_VELOCITY_LIMIT = 0.5  # m/s


class ForceMap(Protocol):
    """What the fit needs of :class:`semiactive.control.damper_map.DamperMap`."""

    velocity_grid: FloatArray
    current_grid: FloatArray

    def forces(self, rattle_velocity: npt.ArrayLike, current: npt.ArrayLike) -> FloatArray: ...


@dataclass(frozen=True)
class CurrentFit:
    """Constant current best matching linear damping on the map."""

    current: float  # [A]
    rms_error: float  # RMS force residual over the velocity range [N]
    equivalent_damping: float  # least-squares slope -sum(F v)/sum(v^2) of the map there [N s/m]


@dataclass(frozen=True)
class CornerFallback:
    """Balanced passive damping of the corners that share one set of parameters."""

    corners: tuple[str, ...]
    car: QuarterCar
    kp: float  # [N/m]
    comfort_optimum: Optimum
    tire_optimum: Optimum
    damping: float  # c_bal [N s/m]
    costs: Costs  # at c_bal
    balance: float  # J(c_bal)
    fit: CurrentFit


@dataclass(frozen=True)
class FallbackResult:
    """Per-corner balanced damping and the one suggested failsafe current."""

    groups: tuple[CornerFallback, ...]
    suggested: CurrentFit
    road: Road
    velocity_limit: float  # [m/s] actually used


def balanced_damping(model: CostModel, kp: float) -> tuple[Optimum, Optimum, Optimum]:
    """Comfort optimum, tire optimum and balanced optimum of Y1 at ``kp`` (steps 1-2)."""
    y1 = STRUTS["Y1"]
    best_a = minimize(model, y1, kp, "comfort")
    best_f = minimize(model, y1, kp, "tire")
    a_star, f_star = best_a.costs.comfort, best_f.costs.tire

    def balance(c: Costs) -> float:
        return c.comfort / a_star + c.tire / f_star

    guesses = [best_a.values, best_f.values]
    balanced = minimize(model, y1, kp, "balance", guesses=guesses, random_starts=0, score=balance)
    return best_a, best_f, balanced


def _velocities(damper_map: ForceMap, velocity_limit: float) -> tuple[FloatArray, float]:
    if not (math.isfinite(velocity_limit) and velocity_limit > 0.0):
        raise UserError(f"velocity limit must be a positive number of m/s, got {velocity_limit!r}")
    vg = np.asarray(damper_map.velocity_grid, dtype=np.float64)
    limit = min(velocity_limit, -float(vg[0]), float(vg[-1]))
    if limit <= 0.0:
        raise UserError("damper map velocity grid must span both signs of rattle velocity")
    return np.linspace(-limit, limit, 201), limit


def fit_current(
    damper_map: ForceMap, dampings: Sequence[float], velocities: FloatArray
) -> CurrentFit:
    """Current minimising the summed squared force error to each ``Fd = -c v`` (steps 3-4)."""
    v = velocities
    targets = [-c * v for c in dampings]
    i_grid = np.asarray(damper_map.current_grid, dtype=np.float64)
    i_lo, i_hi = float(i_grid[0]), float(i_grid[-1])

    def sse(i: float) -> float:
        f = damper_map.forces(v, i)
        return float(sum(np.sum((f - t) ** 2) for t in targets))

    # coarse scan, then a bounded refine around the best cell: robust to a kinked map
    scan = np.linspace(i_lo, i_hi, 201)
    errors = [sse(float(i)) for i in scan]
    k = int(np.argmin(errors))
    a, b = float(scan[max(k - 1, 0)]), float(scan[min(k + 1, scan.size - 1)])
    res = optimize.minimize_scalar(sse, bounds=(a, b), method="bounded", options={"xatol": 1e-6})
    best = float(res.x) if res.fun < errors[k] else float(scan[k])
    f = damper_map.forces(v, best)
    n = len(targets) * v.size
    return CurrentFit(
        current=best,
        rms_error=math.sqrt(sse(best) / n),
        equivalent_damping=float(-np.sum(f * v) / np.sum(v * v)),
    )


def vehicle_fallback(
    cfg: Config,
    damper_map: ForceMap,
    road: Road | None = None,
    velocity_limit: float = DEFAULT_VELOCITY_LIMIT,
) -> FallbackResult:
    """Balanced passive damping per corner and the suggested failsafe current (steps 1-4)."""
    road = road or Road()
    v, limit = _velocities(damper_map, velocity_limit)
    keyed: dict[tuple[float, float, float, float], list[str]] = {}
    for name in CORNERS:
        c = cfg.vehicle.corner(name)
        key = (c.sprung_mass, c.unsprung_mass, c.tire_stiffness, c.spring_stiffness)
        keyed.setdefault(key, []).append(name)
    groups = []
    pooled: list[float] = []
    for (ms, mu, kt, kp), names in keyed.items():
        car = QuarterCar(ms, mu, kt)
        model = CostModel(car, road)
        best_a, best_f, balanced = balanced_damping(model, kp)
        c_bal = balanced.values[0]
        groups.append(
            CornerFallback(
                corners=tuple(names),
                car=car,
                kp=kp,
                comfort_optimum=best_a,
                tire_optimum=best_f,
                damping=c_bal,
                costs=balanced.costs,
                balance=balanced.score,
                fit=fit_current(damper_map, [c_bal], v),
            )
        )
        pooled.extend([c_bal] * len(names))
    return FallbackResult(tuple(groups), fit_current(damper_map, pooled, v), road, limit)
