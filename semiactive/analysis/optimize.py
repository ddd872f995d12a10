"""Bounded multi-start optimisation of strut parameters in log space (thesis section 3.2.3).

The thesis used MATLAB ``fmincon`` (interior point); here every parameter is searched as
``log(value)`` scaled to [0, 1] inside its :class:`~semiactive.analysis.struts.Parameter` box,
from a few quasi-random starts plus any caller guesses, each polished by L-BFGS-B. Costs are
minimised in log form so both objectives are equally well conditioned.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy import optimize
from scipy.stats import qmc

from semiactive.analysis.costs import CostModel, Costs
from semiactive.analysis.struts import StrutDesign
from semiactive.errors import UserError

FloatArray = npt.NDArray[np.float64]

OBJECTIVES: tuple[str, ...] = ("comfort", "tire")


@dataclass(frozen=True)
class Optimum:
    """Best parameters found for one design, objective and main spring."""

    strut: str
    objective: str
    kp: float  # [N/m]
    values: tuple[float, ...]  # SI, in ``StrutDesign.parameters`` order
    names: tuple[str, ...]
    costs: Costs
    at_bound: tuple[bool, ...]  # parameter pinned at its search bound (e.g. k2 -> infinity)
    evaluations: int
    score: float  # the minimised quantity: a_comf,RMS [m/s^2], F_tire,RMS [N] or a custom score

    @property
    def value(self) -> float:
        """The optimised objective (same as :attr:`score`)."""
        return self.score

    def parameters(self) -> dict[str, float]:
        """``{name: value}`` of the optimum."""
        return dict(zip(self.names, self.values, strict=True))


def objective_of(name: str) -> Callable[[Costs], float]:
    """``Costs -> float`` for ``comfort`` or ``tire`` (a :class:`UserError` otherwise)."""
    if name == "comfort":
        return lambda c: c.comfort
    if name == "tire":
        return lambda c: c.tire
    raise UserError(f"unknown objective {name!r}: expected one of {', '.join(OBJECTIVES)}")


class LogBox:
    """Map between SI parameter values and unit-box log coordinates of one design."""

    def __init__(self, design: StrutDesign) -> None:
        self.lo = np.log([p.lower for p in design.parameters])
        self.hi = np.log([p.upper for p in design.parameters])

    def to_values(self, x: FloatArray) -> FloatArray:
        return np.asarray(np.exp(self.lo + np.clip(x, 0.0, 1.0) * (self.hi - self.lo)))

    def to_unit(self, values: Sequence[float]) -> FloatArray:
        v = np.log(np.asarray(values, dtype=np.float64))
        return np.asarray(np.clip((v - self.lo) / (self.hi - self.lo), 0.0, 1.0))


def minimize(
    model: CostModel,
    design: StrutDesign,
    kp: float,
    objective: str,
    *,
    guesses: Sequence[Sequence[float]] = (),
    random_starts: int | None = None,
    score: Callable[[Costs], float] | None = None,
) -> Optimum:
    """Minimise ``objective`` (or a custom positive ``score``) over ``design``'s parameters.

    ``guesses`` are extra start points in SI units (e.g. the optimum at a neighbouring kp).
    ``random_starts`` quasi-random (Halton) starts are added; default ``3 * n_params``.
    """
    if not (math.isfinite(kp) and kp > 0.0):
        raise UserError(f"main spring kp must be a positive number of N/m, got {kp!r}")
    cost_of = score or objective_of(objective)
    scaled = LogBox(design)
    n = len(design.parameters)
    evaluations = 0

    def f(x: FloatArray) -> float:
        nonlocal evaluations
        evaluations += 1
        c = cost_of(model.evaluate(design.build(kp, scaled.to_values(x))))
        return math.log(c) if c > 0.0 and math.isfinite(c) else 1e6

    count = 3 * n if random_starts is None else random_starts
    starts = [scaled.to_unit(g) for g in guesses]
    if count > 0:
        halton = qmc.Halton(d=n, scramble=False)
        halton.fast_forward(1)  # skip the origin, a corner of the box
        starts.extend(0.05 + 0.9 * halton.random(count))
    if not starts:
        raise ValueError("no start points: give guesses or random_starts > 0")
    best: tuple[float, FloatArray] | None = None
    bounds = [(0.0, 1.0)] * n
    for x0 in starts:
        res = optimize.minimize(
            f,
            x0,
            method="L-BFGS-B",
            bounds=bounds,
            options={"ftol": 1e-14, "gtol": 1e-10, "maxiter": 500},
        )
        if best is None or res.fun < best[0]:
            best = (float(res.fun), np.asarray(res.x))
    assert best is not None
    x = best[1]
    values = scaled.to_values(x)
    costs = model.evaluate(design.build(kp, values))
    return Optimum(
        strut=design.name,
        objective=objective,
        kp=kp,
        values=tuple(float(v) for v in values),
        names=design.parameter_names,
        costs=costs,
        at_bound=tuple(bool(xi <= 1e-6 or xi >= 1.0 - 1e-6) for xi in x),
        evaluations=evaluations,
        score=cost_of(costs),
    )
