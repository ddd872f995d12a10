"""Optimiser behaviour beyond Table 3.2: true minima, road independence, bounds, bad input."""

from __future__ import annotations

import pytest

from semiactive.analysis.costs import CostModel
from semiactive.analysis.optimize import minimize
from semiactive.analysis.quarter_car import Road
from semiactive.analysis.struts import STRUTS
from semiactive.errors import UserError

KP = 40_000.0


@pytest.fixture(scope="module")
def model() -> CostModel:
    return CostModel()


@pytest.mark.parametrize("objective", ["comfort", "tire"])
def test_y1_optimum_is_a_minimum(model: CostModel, objective: str) -> None:
    o = minimize(model, STRUTS["Y1"], KP, objective)
    (dp,) = o.values
    for factor in (0.97, 1.03):
        c = model.evaluate(STRUTS["Y1"].build(KP, [dp * factor]))
        assert (c.comfort if objective == "comfort" else c.tire) > o.value


def test_optimum_does_not_depend_on_road_class(model: CostModel) -> None:
    # Section 3.1: Sg(Omega0) factors out of Eq 3.7 and 3.13
    rough = CostModel(model.car, Road.of_class("E"))
    b = minimize(model, STRUTS["Y3"], KP, "comfort")
    e = minimize(rough, STRUTS["Y3"], KP, "comfort")
    assert e.values == pytest.approx(b.values, rel=2e-3)
    assert e.value / b.value == pytest.approx(8.0, rel=1e-6)  # sqrt(1024/16)


def test_parameter_pinned_at_bound_is_reported(model: CostModel) -> None:
    o = minimize(model, STRUTS["Y2"], KP, "tire")
    assert o.at_bound == (False, True)  # inertance wants to be zero (Table 3.2)
    assert o.parameters()["bp"] == pytest.approx(STRUTS["Y2"].parameters[1].lower)


def test_guess_only_search(model: CostModel) -> None:
    o = minimize(model, STRUTS["Y1"], KP, "comfort", guesses=[[2000.0]], random_starts=0)
    assert o.values[0] == pytest.approx(1080.9, rel=1e-3)
    with pytest.raises(ValueError, match="no start points"):
        minimize(model, STRUTS["Y1"], KP, "comfort", random_starts=0)


def test_bad_input(model: CostModel) -> None:
    with pytest.raises(UserError, match="kp must be a positive"):
        minimize(model, STRUTS["Y1"], -1.0, "comfort")
    with pytest.raises(UserError, match="unknown objective 'ride'"):
        minimize(model, STRUTS["Y1"], KP, "ride")
