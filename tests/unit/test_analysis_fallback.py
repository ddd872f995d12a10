"""Passive fallback damping (balance of both costs) and its damper-map current."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest

from semiactive.analysis.costs import CostModel
from semiactive.analysis.fallback import (
    balanced_damping,
    fit_current,
    vehicle_fallback,
)
from semiactive.analysis.quarter_car import QuarterCar
from semiactive.analysis.struts import STRUTS
from semiactive.config import load_config
from semiactive.damper_file import load_damper_map
from semiactive.errors import UserError

ROOT = Path(__file__).resolve().parents[2]


class LinearMap:
    """A map whose force is exactly linear damping c(i) = c0 + c1 i, for checking the fit."""

    def __init__(self, c0: float = 500.0, c1: float = 1000.0, v_max: float = 1.0) -> None:
        self.c0, self.c1 = c0, c1
        self.velocity_grid = np.linspace(-v_max, v_max, 21)
        self.current_grid = np.linspace(0.0, 4.0, 9)

    def forces(self, rattle_velocity: npt.ArrayLike, current: npt.ArrayLike) -> np.ndarray:
        i = np.clip(np.asarray(current, dtype=float), 0.0, 4.0)
        return np.asarray(-(self.c0 + self.c1 * i) * np.asarray(rattle_velocity, dtype=float))


def test_fit_recovers_the_current_of_a_linear_map() -> None:
    v = np.linspace(-0.5, 0.5, 101)
    fit = fit_current(LinearMap(), [2250.0], v)
    assert fit.current == pytest.approx(1.75, abs=1e-5)
    assert fit.rms_error == pytest.approx(0.0, abs=1e-2)
    assert fit.equivalent_damping == pytest.approx(2250.0, rel=1e-5)
    # unreachable damping clamps to the current range
    assert fit_current(LinearMap(), [100.0], v).current == pytest.approx(0.0, abs=1e-6)
    assert fit_current(LinearMap(), [1e5], v).current == pytest.approx(4.0, abs=1e-6)


def test_balanced_damping_minimises_the_normalised_sum() -> None:
    model = CostModel()
    best_a, best_f, bal = balanced_damping(model, 40_000.0)
    a_star, f_star = best_a.costs.comfort, best_f.costs.tire

    def j(dp: float) -> float:
        c = model.evaluate(STRUTS["Y1"].build(40_000.0, [dp]))
        return c.comfort / a_star + c.tire / f_star

    c_bal = bal.values[0]
    assert best_a.values[0] < c_bal < best_f.values[0]
    assert j(c_bal) < j(0.97 * c_bal) and j(c_bal) < j(1.03 * c_bal)
    assert j(c_bal) > 2.0


def test_vehicle_fallback_with_builtin_map() -> None:
    cfg = load_config(ROOT / "config" / "sts.yaml")
    dmap = load_damper_map("builtin:default")
    res = vehicle_fallback(cfg, dmap)
    assert len(res.groups) == 1 and res.groups[0].corners == ("fl", "fr", "rl", "rr")
    g = res.groups[0]
    assert g.car == QuarterCar(493.0, 62.0, 277_000.0)
    assert res.suggested.current == pytest.approx(g.fit.current, abs=1e-9)
    assert 0.0 <= res.suggested.current <= float(dmap.current_grid[-1])
    # the chosen current is the best single current on the map for that damping
    v = np.linspace(-res.velocity_limit, res.velocity_limit, 201)

    def sse(i: float) -> float:
        return float(np.sum((dmap.forces(v, i) + g.damping * v) ** 2))

    for other in np.linspace(0.0, float(dmap.current_grid[-1]), 43):
        assert sse(res.suggested.current) <= sse(float(other)) + 1e-6


def test_different_axles_get_their_own_damping_and_a_pooled_current() -> None:
    cfg = load_config(ROOT / "config" / "sts.yaml")
    rear = cfg.vehicle.corners["rl"].model_copy(update={"spring_stiffness": 60_000.0})
    corners = {**cfg.vehicle.corners, "rl": rear, "rr": rear.model_copy(update={"y": -0.79})}
    vehicle = cfg.vehicle.model_copy(update={"corners": corners})
    cfg2 = cfg.model_copy(update={"vehicle": vehicle})
    res = vehicle_fallback(cfg2, LinearMap(c0=0.0, c1=1000.0))
    front, back = res.groups
    assert front.corners == ("fl", "fr") and back.corners == ("rl", "rr")
    assert back.damping > front.damping  # stiffer spring wants more damping
    lo, hi = sorted((front.fit.current, back.fit.current))
    assert lo < res.suggested.current < hi
    # pooled least squares over linear dampers = mean damping / c1
    assert res.suggested.current == pytest.approx(
        (front.damping + back.damping) / 2 / 1000.0, rel=1e-4
    )


def test_bad_velocity_limit() -> None:
    cfg = load_config(ROOT / "config" / "sts.yaml")
    with pytest.raises(UserError, match="velocity limit must be a positive"):
        vehicle_fallback(cfg, LinearMap(), velocity_limit=0.0)


def test_velocity_range_is_clipped_to_the_map() -> None:
    cfg = load_config(ROOT / "config" / "sts.yaml")
    res = vehicle_fallback(cfg, LinearMap(v_max=0.3))
    assert res.velocity_limit == pytest.approx(0.3)
