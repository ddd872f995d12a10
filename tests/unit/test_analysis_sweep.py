"""kp sweeps (coarse grid): optima per kp, improvement over Y1, CSV and PNG output."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from semiactive.analysis.costs import CostModel
from semiactive.analysis.pareto import pareto_front
from semiactive.analysis.plots import plot_pareto, plot_sweep, plot_sweep_parameters
from semiactive.analysis.struts import STRUTS
from semiactive.analysis.sweep import SweepResult, sweep, write_sweep_csv

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def result() -> SweepResult:
    ticks: list[int] = []
    res = sweep(
        CostModel(),
        [STRUTS["Y1"], STRUTS["Y2"]],
        ["comfort"],
        [40_000.0, 20_000.0],
        progress=lambda: ticks.append(1),
    )
    assert len(ticks) == 4
    return res


def test_sweep_is_ordered_and_y2_never_worse_than_y1(result: SweepResult) -> None:
    assert result.kps == (20_000.0, 40_000.0)
    improvement = result.improvement("Y2", "comfort")
    assert all(x > -1e-6 for x in improvement)  # Y2 contains Y1 (bp -> 0)
    assert improvement[1] == pytest.approx(7.8, abs=0.3)  # Table 3.2
    y1 = result.optima[("Y1", "comfort")]
    assert y1[1].values[0] == pytest.approx(1080.9, rel=1e-3)
    # stiffer spring, more damping for comfort (Fig 3.8a)
    assert y1[0].values[0] < y1[1].values[0]


def test_sweep_csv(result: SweepResult, tmp_path: Path) -> None:
    path = tmp_path / "sweep.csv"
    write_sweep_csv(result, path)
    rows = list(csv.DictReader(path.open(encoding="utf-8")))
    assert len(rows) == 4
    y2 = [r for r in rows if r["strut"] == "Y2"]
    assert [float(r["kp_N_per_m"]) for r in y2] == [20_000.0, 40_000.0]
    assert float(y2[1]["improvement_over_Y1_percent"]) == pytest.approx(7.8, abs=0.3)
    assert rows[0]["bp"] == "" and float(y2[0]["bp"]) >= 0.0


def test_plots_are_pngs(result: SweepResult, tmp_path: Path) -> None:
    files = [
        plot_sweep(result, "comfort", tmp_path / "a.png"),
        plot_sweep_parameters(result, "comfort", tmp_path / "b.png"),
        plot_pareto(
            [pareto_front(CostModel(), STRUTS["Y1"], 40_000.0, points=3)], tmp_path / "c.png"
        ),
    ]
    for f in files:
        assert f.read_bytes()[:8] == PNG_MAGIC
