"""The passive front (semiactive.hil_sim.front): geometry, analysis of rows, and the physics
check of thesis section 4.2 on simulated runs."""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any

import pytest

from semiactive.hil_sim import front
from semiactive.hil_sim.evaluate import Perturbation, RunSpec, run_row
from semiactive.hil_sim.scenario import parse_scenario


def test_pareto_front_keeps_only_non_dominated_points_sorted_by_comfort() -> None:
    pts = [(1.0, 5.0), (2.0, 3.0), (1.5, 6.0), (3.0, 1.0), (2.5, 3.5), (math.nan, 0.0)]
    idx = front.pareto_front(pts)
    assert idx == [0, 1, 3]
    xs = [pts[i][0] for i in idx]
    ys = [pts[i][1] for i in idx]
    assert xs == sorted(xs)
    assert ys == sorted(ys, reverse=True)


def test_gains_are_zero_on_the_front_and_positive_beyond_it() -> None:
    f = [(1.0, 5.0), (2.0, 3.0), (3.0, 1.0)]
    c, h, ce, he = front.front_gains(f, (1.5, 4.0))  # on the segment
    assert c == pytest.approx(0.0, abs=1e-12)
    assert h == pytest.approx(0.0, abs=1e-12)
    assert not (ce or he)
    c, h, _, _ = front.front_gains(f, (1.0, 3.0))  # better than (2, 3) and (1, 5)
    assert c == pytest.approx(50.0)  # front comfort at Ftire 3 is 2.0
    assert h == pytest.approx(40.0)  # front Ftire at comfort 1 is 5.0
    c, h, _, _ = front.front_gains(f, (2.5, 3.0))  # behind the front
    assert c < 0 and h < 0


def test_gains_outside_the_front_are_flagged() -> None:
    f = [(1.0, 5.0), (2.0, 3.0)]
    c, _h, ce, he = front.front_gains(f, (0.5, 6.0))  # more comfortable, more tire force
    assert ce and he
    assert c == pytest.approx(50.0)  # compared with the front's most comfortable end


def _row(controller: str, setting: float | None, seed: int, x: float, y: float,
         **pert: float) -> dict[str, Any]:  # fmt: skip
    spec = RunSpec("rough", "quarter", "default", controller, setting, seed,
                   Perturbation(**pert))  # fmt: skip
    row: dict[str, Any] = {**spec.to_dict(), "status": "ok"}
    for k, v in row.pop("perturbation").items():
        row[f"perturbation_{k}"] = v
    row[front.COMFORT] = x
    row[front.HANDLING] = y
    row["seg1_" + front.COMFORT] = 2 * x
    row["seg1_" + front.HANDLING] = 2 * y
    return row


def _synthetic_rows() -> list[dict[str, Any]]:
    rows = []
    for seed, scale in ((1, 1.0), (2, 1.1)):
        for k, i in enumerate((0.5, 1.0, 2.0)):
            rows.append(_row("constant_current", i, seed, scale * (1 + k), scale * (5 - 2 * k)))
        rows.append(_row("linear", 2000.0, seed, scale * 2.5, scale * 4.0))  # dominated
        rows.append(_row("adaptive", None, seed, scale * 1.0, scale * 3.0))
        # a perturbed controller is compared with the nominal passive runs
        rows.append(_row("adaptive", None, seed, scale * 2.5, scale * 3.0, latency=0.005))
    rows.append({**_row("skyhook", None, 1, 0.1, 0.1), "status": "failed"})
    return rows


def test_analyse_measures_each_seed_against_its_own_front() -> None:
    reports = front.analyse(_synthetic_rows())
    by = {(r.perturbation, r.part): r for r in reports}
    assert set(by) == {("nominal", ""), ("nominal", "seg1"), ("latency=0.005", ""),
                       ("latency=0.005", "seg1")}  # fmt: skip
    rep = by[("nominal", "")]
    assert rep.seeds == [1, 2]
    assert [p.label for p in rep.front_points()] == ["0.5 A", "1 A", "2 A"]
    d = rep.controllers["adaptive"]
    assert d.comfort_gain.mean == pytest.approx(50.0)  # both seeds: same relative position
    assert d.comfort_gain.std == pytest.approx(0.0, abs=1e-12)
    assert d.handling_gain.mean == pytest.approx(40.0)
    assert "skyhook" not in rep.controllers  # failed rows are left out
    late = by[("latency=0.005", "")].controllers["adaptive"]
    assert late.comfort_gain.mean < 0 and late.handling_gain.mean < 0


def test_report_outputs(tmp_path: Path) -> None:
    reports = front.analyse(_synthetic_rows())
    text = front.format_front(reports)
    assert "passive front" in text and "adaptive" in text
    data = front.front_json(reports)
    assert data[0]["front"] == ["0.5 A", "1 A", "2 A"]
    png = front.plot_front(reports[0], tmp_path / front.plot_name(reports[0]))
    assert png.stat().st_size > 10_000


def test_passive_runs_of_a_perturbed_front_keep_the_nominal_sensors() -> None:
    p = Perturbation(latency=0.005, noise_scale=10.0, sprung_mass_scale=1.2)
    specs = front.front_specs("bump", "quarter", "default", [1], ["adaptive"],
                              currents=[1.0], dampings=[2000.0], perturbation=p)  # fmt: skip
    by = {s.controller: s for s in specs}
    assert by["constant_current"].perturbation == Perturbation(sprung_mass_scale=1.2)
    assert by["linear"].perturbation == Perturbation(sprung_mass_scale=1.2)
    assert by["adaptive"].perturbation == p


def test_front_specs_refuse_empty_inputs() -> None:
    with pytest.raises(ValueError, match="seed"):
        front.front_specs("bump", "quarter", "default", [])
    with pytest.raises(ValueError, match="passive settings"):
        front.front_specs("bump", "quarter", "default", [1], currents=[], dampings=[])


@pytest.fixture(scope="module")
def class_c_front(tmp_path_factory: pytest.TempPathFactory) -> front.FrontReport:
    """The quarter car of Table 4.1 on 12 s of ISO class C at 15 m/s: every passive setting."""
    path = tmp_path_factory.mktemp("front") / "class-c.yaml"
    scenario = parse_scenario(
        {
            "name": "class-c",
            "speed": 15.0,
            "seed": 1,
            "road": {"segments": [{"kind": "iso8608", "class": "C", "duration": 12.0}]},
            "metrics": {"start": 2.0},
        }
    )
    import yaml

    path.write_text(yaml.safe_dump(scenario.model_dump(mode="json", by_alias=True,
                                                       exclude={"source"})))  # fmt: skip
    specs = front.front_specs(str(path), "quarter", "default", [1], [])
    rows = [run_row(s) for s in specs]
    assert all(r["status"] == "ok" for r in rows)
    (report,) = front.analyse(rows)
    return report


def test_the_front_is_monotone(class_c_front: front.FrontReport) -> None:
    fp = class_c_front.front_points()
    assert len(fp) >= 5
    comfort = [p.comfort.mean for p in fp]
    handling = [p.handling.mean for p in fp]
    assert comfort == sorted(comfort)
    assert all(b < a for a, b in itertools.pairwise(handling))


def test_the_front_contains_the_linear_optimum_of_thesis_section_4_2(
    class_c_front: front.FrontReport,
) -> None:
    """Thesis 4.2: linear damping of 1500-2500 N s/m gives good comfort at practically the best
    tire force, so such settings are Pareto-optimal."""
    on_front = {p.setting for p in class_c_front.front_points() if p.preset == "linear"}
    assert on_front & {1500.0, 1750.0, 2000.0, 2250.0, 2500.0}
