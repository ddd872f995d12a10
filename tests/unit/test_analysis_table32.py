"""Thesis Table 3.2 (kp = 40 kN/m, Table 3.1 car and road) reproduced row by row.

Objective values within 0.5 %; optimal parameters within 2 %, or within half a unit of the last
digit the thesis prints when that is coarser (bp = "20" is 19.5..20.5). The comfort optimum of
k2 is flat towards a rigid link (thesis: "k2 -> inf" and "2 x 10^7"), so for those rows only
"k2 is at least 1e7 N/m" is checked.
"""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from semiactive.analysis.costs import CostModel
from semiactive.analysis.optimize import Optimum, minimize
from semiactive.analysis.struts import STRUTS

KP = 40_000.0


@dataclass(frozen=True)
class Row:
    strut: str
    objective: str
    value: float
    params: dict[str, str]  # as printed in the thesis (rounding defines the tolerance)
    rigid_k2: bool = False


TABLE_3_2 = (
    Row("Y1", "comfort", 0.539, {"dp": "1080"}),
    Row("Y2", "comfort", 0.497, {"dp": "866", "bp": "10"}),
    Row("Y3", "comfort", 0.527, {"dp": "1143", "bp": "329"}),
    Row("Y4", "comfort", 0.497, {"dp": "866", "bp": "10"}, rigid_k2=True),
    Row("Y5", "comfort", 0.528, {"dp": "1139", "bp": "327"}, rigid_k2=True),
    Row("Y1", "tire", 423.0, {"dp": "2923"}),
    Row("Y2", "tire", 423.0, {"dp": "2923", "bp": "0"}),
    Row("Y3", "tire", 417.0, {"dp": "3018", "bp": "767"}),
    Row("Y4", "tire", 407.0, {"dp": "2850", "bp": "20", "k2": "2.8e5"}),
    Row("Y5", "tire", 398.0, {"dp": "3410", "bp": "524", "k2": "3.9e5"}),
)


def _half_unit(printed: str) -> float:
    """Half a unit of the last printed significant digit ("2.8e5" -> 5000, "20" -> 0.5)."""
    mantissa, _, exponent = printed.partition("e")
    decimals = len(mantissa.partition(".")[2])
    return 0.5 * 10.0 ** (-decimals + (int(exponent) if exponent else 0))


@pytest.fixture(scope="module")
def model() -> CostModel:
    return CostModel()  # Table 3.1: ms 400 kg, mu 40 kg, kt 180 kN/m, 25 m/s, class B


@pytest.fixture(scope="module")
def optima(model: CostModel) -> dict[tuple[str, str], Optimum]:
    return {}


def _optimum(model: CostModel, cache: dict[tuple[str, str], Optimum], row: Row) -> Optimum:
    key = (row.strut, row.objective)
    if key not in cache:
        cache[key] = minimize(model, STRUTS[row.strut], KP, row.objective)
    return cache[key]


@pytest.mark.parametrize("row", TABLE_3_2, ids=lambda r: f"{r.strut}-{r.objective}")
def test_table_3_2_row(model: CostModel, optima: dict[tuple[str, str], Optimum], row: Row) -> None:
    o = _optimum(model, optima, row)
    assert o.value == pytest.approx(row.value, rel=0.005)
    found = o.parameters()
    for name, printed in row.params.items():
        expected = float(printed)
        tol = max(0.02 * expected, _half_unit(printed))
        assert abs(found[name] - expected) <= tol, (name, found[name], printed)
    if row.rigid_k2:
        assert found["k2"] >= 1e7


def test_half_unit_rule() -> None:
    assert _half_unit("20") == 0.5
    assert _half_unit("2.8e5") == pytest.approx(5000.0)
    assert _half_unit("0") == 0.5


def test_improvements_match_table(model: CostModel, optima: dict[tuple[str, str], Optimum]) -> None:
    # "% improv. in obj. fn." column, relative to Y1, within 0.3 percentage points
    printed = {
        ("Y2", "comfort"): 7.8,
        ("Y3", "comfort"): 2.2,
        ("Y4", "comfort"): 7.8,
        ("Y5", "comfort"): 2.1,
        ("Y2", "tire"): 0.0,
        ("Y3", "tire"): 1.2,
        ("Y4", "tire"): 3.7,
        ("Y5", "tire"): 5.8,
    }
    rows = {(r.strut, r.objective): r for r in TABLE_3_2}
    for (strut, objective), pct in printed.items():
        ref = _optimum(model, optima, rows[("Y1", objective)]).value
        own = _optimum(model, optima, rows[(strut, objective)]).value
        assert 100.0 * (ref - own) / ref == pytest.approx(pct, abs=0.3), (strut, objective)
