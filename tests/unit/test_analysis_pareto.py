"""Pareto fronts: endpoints are the single-objective optima, the front is non-dominated."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from semiactive.analysis.costs import CostModel
from semiactive.analysis.pareto import ParetoPoint, non_dominated, pareto_front
from semiactive.analysis.struts import STRUTS


def test_y1_front_spans_the_two_optima() -> None:
    model = CostModel()
    fr = pareto_front(model, STRUTS["Y1"], 40_000.0, points=5)
    assert len(fr.points) == 5
    first, last = fr.points[0], fr.points[-1]
    assert first.comfort == pytest.approx(fr.comfort_optimum.costs.comfort, rel=1e-9)
    assert last.tire == pytest.approx(fr.tire_optimum.costs.tire, rel=1e-9)
    comfort = [p.comfort for p in fr.points]
    tire = [p.tire for p in fr.points]
    assert comfort == sorted(comfort) and tire == sorted(tire, reverse=True)
    # for one parameter the front is the damping range between the optima, in order
    dps = [p.values[0] for p in fr.points]
    assert dps == sorted(dps)
    assert dps[0] == pytest.approx(1080.9, rel=1e-3) and dps[-1] == pytest.approx(2921.5, rel=1e-3)


def test_front_reports_progress() -> None:
    calls: list[int] = []
    pareto_front(CostModel(), STRUTS["Y1"], 40_000.0, points=4, progress=lambda: calls.append(1))
    assert len(calls) == 2
    with pytest.raises(ValueError, match="at least 2"):
        pareto_front(CostModel(), STRUTS["Y1"], 40_000.0, points=1)


pts = st.lists(
    st.builds(ParetoPoint, st.floats(0.1, 2.0), st.floats(100.0, 900.0), st.just(())),
    min_size=1,
    max_size=30,
)


@given(pts)
def test_non_dominated_keeps_exactly_the_undominated(points: list[ParetoPoint]) -> None:
    front = non_dominated(points)
    for p in front:
        assert not any(
            (q.comfort <= p.comfort and q.tire < p.tire)
            or (q.comfort < p.comfort and q.tire <= p.tire)
            for q in points
        )
    for p in points:
        if p not in front:
            assert any(q.comfort <= p.comfort and q.tire <= p.tire for q in front)
    assert [p.comfort for p in front] == sorted(p.comfort for p in front)
