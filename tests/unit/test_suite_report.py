"""The suite analysis (semiactive.hil_sim.suite_report) on rows whose answers are known, and the
`sim suite` command's bad inputs."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from semiactive.cli import main
from semiactive.hil_sim import suite_report
from semiactive.hil_sim.suite import SuiteRoad, load_suite

SEEDS = (1, 2, 3)


def _road(name: str, family: str, vehicles: tuple[str, ...] = ("quarter", "full")) -> SuiteRoad:
    return SuiteRoad(
        name=f"tune/{name}",
        path=Path(f"/nowhere/{name}.yaml"),
        family=family,
        vehicles=vehicles,
        set="tune",
        case=(name, 10.0, None),
    )


def _passive_curve(i: float, scale: float) -> tuple[float, float]:
    """A convex passive trade-off: soft (low current) = comfortable, harsh on the tire."""
    comfort = scale * (1.0 + 0.1 * i * i)
    handling = scale * 1000.0 * (1.0 + 1.0 / (0.5 + i))
    return comfort, handling


def _rows(
    road: SuiteRoad, scale: float, ctl: dict[str, tuple[float, float]]
) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    for seed in SEEDS:
        base = {
            "scenario": str(road.path),
            "vehicle": "quarter",
            "damper": "thesis",
            "config": "",
            "seed": seed,
            "status": "ok",
            "end_stop_time": 0.0,
        }
        for k in range(43):
            i = round(0.1 * k, 10)
            c, h = _passive_curve(i, scale)
            rows.append(
                {
                    **base,
                    "controller": "constant_current",
                    "setting": i,
                    "accel_wk_rms": c,
                    "tire_force_rms": h,
                }
            )
        for name, (c, h) in ctl.items():
            rows.append(
                {
                    **base,
                    "controller": name,
                    "setting": None,
                    "accel_wk_rms": c * scale,
                    "tire_force_rms": h * scale,
                }
            )
    return rows


def test_gains_worst_road_family_means_and_best_single_setting() -> None:
    r1, r2 = _road("random-B-20", "random"), _road("bump-M-6", "event")
    c2, h2 = _passive_curve(2.0, 1.0)
    # "good": 10 % below the front in comfort at the 2 A tire force; "bad": 10 % above
    ctl = {"good": (0.9 * c2, h2), "bad": (1.1 * c2, h2)}
    rows = _rows(r1, 1.0, ctl) + _rows(r2, 2.0, ctl)
    (g,) = suite_report.analyse_suite(rows, [r1, r2])
    assert [r.road for r in g.roads] == [r1.name, r2.name]
    for rr in g.roads:
        c, h = rr.gains("good")
        assert c == pytest.approx(10.0, abs=1e-9)
        assert h > 0.0
        assert rr.gains("bad")[0] == pytest.approx(-10.0, abs=1e-9)
    assert g.family_means["good"]["random"][0] == pytest.approx(10.0, abs=1e-9)
    assert set(g.family_means["good"]) == {"random", "event"}
    assert g.worst["bad"][1] == pytest.approx(-10.0, abs=1e-9)
    # the single best setting minimises J = 0.5 Wk/Wk_min + 0.5 F/F_min over the roads (the
    # two roads are the same curve scaled, so the analytic optimum is the one of one curve)
    wk = [_passive_curve(round(0.1 * k, 10), 1.0) for k in range(43)]
    wk_min, f_min = min(p[0] for p in wk), min(p[1] for p in wk)
    costs = [0.5 * c / wk_min + 0.5 * h / f_min for c, h in wk]
    best_k = min(range(43), key=costs.__getitem__)
    assert g.best_passive is not None
    assert g.best_passive.label == f"{round(0.1 * best_k, 10):g} A"
    assert g.best_passive.cost == pytest.approx(costs[best_k])
    # 2 A itself beats "bad" on both axes? No: equal tire force; but 1.9 A is softer and better
    # in comfort than 1.1 * c2 and only slightly harder on the tire -> "bad" is dominated by
    # settings that lie below and left of it; "good" by none
    assert g.dominating["good"] == []
    assert g.dominating["bad"]


def test_perturbed_controllers_get_their_own_group() -> None:
    road = _road("random-C-12", "random")
    c2, h2 = _passive_curve(2.0, 1.0)
    rows = _rows(road, 1.0, {"ctl": (0.95 * c2, h2)})
    for seed in SEEDS:
        rows.append(
            {
                "scenario": str(road.path),
                "vehicle": "quarter",
                "damper": "thesis",
                "config": "",
                "seed": seed,
                "status": "ok",
                "end_stop_time": 0.0,
                "controller": "ctl",
                "setting": None,
                "accel_wk_rms": 1.2 * c2,
                "tire_force_rms": h2,
                "perturbation_latency": 0.005,
            }
        )
    groups = suite_report.analyse_suite(rows, [road])
    by = {g.perturbation: g for g in groups}
    assert set(by) == {"nominal", "latency=0.005"}
    assert by["latency=0.005"].roads[0].gains("ctl")[0] == pytest.approx(-20.0, abs=1e-9)
    assert by["nominal"].roads[0].gains("ctl")[0] == pytest.approx(5.0, abs=1e-9)
    text = suite_report.format_suite(groups, ["ctl"])
    assert "random-C-12" in text and "single best passive setting" in text
    js = {g["perturbation"]: g for g in suite_report.suite_json(groups)}
    assert js["nominal"]["roads"][0]["gains"]["ctl"][0] == pytest.approx(5.0, abs=1e-9)


def test_suite_specs_respect_vehicles_and_preview_suffix(monkeypatch: pytest.MonkeyPatch) -> None:
    from semiactive.hil_sim import evaluate

    for name in ("ctl", "ctl_preview"):
        monkeypatch.setitem(
            evaluate.CONTROLLER_PRESETS, name, evaluate.CONTROLLER_PRESETS["skyhook"]
        )
    q = _road("random-A-28", "random")
    f = _road("onesided-bump-12", "manoeuvre", ("full",))
    specs = suite_report.suite_specs(
        [q, f],
        [101, 102],
        vehicles=["quarter", "full"],
        dampers=["thesis"],
        controllers=["ctl", "ctl_preview"],
    )
    quarter = [s for s in specs if s.vehicle == "quarter"]
    assert {s.scenario for s in quarter} == {str(q.path)}
    assert not any(s.controller == "ctl_preview" for s in quarter)
    assert any(s.controller == "ctl_preview" and s.vehicle == "full" for s in specs)
    per_front = 43 + 15  # constant currents + linear emulations
    assert len(specs) == 2 * (per_front + 1) + 2 * 2 * (per_front + 2)
    assert len({s.key() for s in specs}) == len(specs)


def test_every_real_suite_road_is_a_campaign_spec() -> None:
    suite = load_suite("tune")
    specs = suite_report.suite_specs(
        suite.roads,
        suite.seeds[:1],
        vehicles=["quarter", "full"],
        dampers=["thesis"],
        controllers=["passive"],
    )
    assert {s.scenario for s in specs} == {str(r.path) for r in suite.roads}


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--roads", "no-such-road"], "no road no-such-road in the tune set"),
        (["--seeds", "999"], "--seeds 999: the tune set has"),
        (["--controllers", "nonsense"], "unknown controller nonsense"),
        (["--vehicles", "bus"], "--vehicles: unknown bus"),
        (["--dampers", "nope"], "unknown damper variant 'nope'"),
    ],
)
def test_sim_suite_bad_inputs_are_one_line_errors(
    args: list[str], message: str, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    rc = main(["sim", "suite", *args, "--no-plots", "--store", str(tmp_path / "s")])
    err = capsys.readouterr().err
    assert rc == 2
    assert message in err
    assert "Traceback" not in err
    assert not (tmp_path / "s").exists()  # nothing ran, nothing written


def test_sim_suite_help_explains(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["sim", "suite", "--help"])
    assert exc.value.code == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "--set" in out and "check" in out and "single best passive setting" in out
