"""One simulation run as a pure task (semiactive.hil_sim.evaluate)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from semiactive.hil_sim.evaluate import (
    CONTROLLER_PRESETS,
    Perturbation,
    RunSpec,
    evaluate,
    run_row,
    segment_windows,
)
from semiactive.hil_sim.scenario import load_scenario


def spec(**changes: object) -> RunSpec:
    base: dict[str, object] = dict(
        scenario="bump", vehicle="quarter", damper="default", controller="passive",
        setting=None, seed=1,
    )  # fmt: skip
    base.update(changes)
    return RunSpec(**base)  # type: ignore[arg-type]


def test_spec_round_trips_and_hashes_stably() -> None:
    s = spec(controller="constant_current", setting=1.2, perturbation=Perturbation(latency=0.005))
    again = RunSpec.from_dict(s.to_dict())
    assert again == s
    assert again.key() == s.key()
    assert spec(seed=2).key() != spec(seed=1).key()


def test_key_follows_the_contents_of_the_files_a_run_reads(tmp_path: Path) -> None:
    """An edited scenario, road file or config is a different run: a store must not answer
    for it with a row computed from the old file."""
    road = tmp_path / "road.csv"
    road.write_text("0,0\n10,0.01\n20,0\n")
    scen = tmp_path / "s.yaml"
    scen.write_text(
        "name: s\nvehicle: quarter\nspeed: 10\nseed: 1\nroad:\n  segments:\n"
        "    - {kind: profile, file: road.csv, format: csv}\n"
    )
    cfg = tmp_path / "car.yaml"
    cfg.write_text((Path(__file__).parents[2] / "config" / "sts.yaml").read_text())
    s = spec(scenario=str(scen), config=str(cfg))
    k0 = s.key()
    assert s.key() == k0
    road.write_text("0,0\n10,0.02\n20,0\n")
    k1 = s.key()
    assert k1 != k0
    scen.write_text(scen.read_text().replace("speed: 10", "speed: 12"))
    k2 = s.key()
    assert k2 not in (k0, k1)
    cfg.write_text(cfg.read_text() + "\n# a comment is a change of the file too\n")
    assert s.key() not in (k0, k1, k2)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"vehicle": "bus"}, "vehicle must be quarter or full"),
        ({"controller": "magic"}, "unknown controller preset 'magic'"),
        ({"controller": "constant_current"}, "needs a setting"),
        ({"corner": "xx"}, "corner must be"),
        ({"setting": math.inf, "controller": "constant_current"}, "finite"),
    ],
)
def test_bad_specs_are_refused_clearly(changes: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        spec(**changes)


@pytest.mark.parametrize(
    "kwargs",
    [{"latency": -1.0}, {"noise_scale": -0.5}, {"sensor_rate_hz": 0.0}, {"map_scale": 0.0}],
)
def test_bad_perturbations_are_refused(kwargs: dict[str, float]) -> None:
    with pytest.raises(ValueError, match="perturbation"):
        Perturbation(**kwargs)


def test_unknown_spec_keys_are_named() -> None:
    d = spec().to_dict()
    d["colour"] = "red"
    with pytest.raises(ValueError, match="colour"):
        RunSpec.from_dict(d)


def test_the_constant_current_preset_is_the_passive_controller_at_that_current() -> None:
    a = evaluate(spec(controller="passive"))
    b = evaluate(spec(controller="constant_current", setting=2.0))
    assert a == b


def test_rough_road_reports_each_half() -> None:
    windows = segment_windows(load_scenario("rough"))
    assert windows[0] == pytest.approx((1.0, 20.0), abs=2e-3)
    assert windows[1] == pytest.approx((20.0, 40.0), abs=2e-3)


def test_perturbations_change_the_outcome_and_nominal_is_reproducible() -> None:
    nominal = evaluate(spec(controller="adaptive"))
    assert evaluate(spec(controller="adaptive")) == nominal
    for p in (
        Perturbation(latency=0.005),
        Perturbation(noise_scale=10.0),
        Perturbation(sensor_rate_hz=200.0),
        Perturbation(sprung_mass_scale=1.2),
        Perturbation(map_scale=1.1),
    ):
        assert evaluate(spec(controller="adaptive", perturbation=p)) != nominal, p.label()


def test_a_heavier_body_lowers_the_passive_acceleration() -> None:
    light = evaluate(spec(controller="passive"))
    heavy = evaluate(spec(controller="passive", perturbation=Perturbation(sprung_mass_scale=1.2)))
    assert heavy["accel_rms"] < light["accel_rms"]


def test_full_car_pools_the_corners() -> None:
    pooled = evaluate(spec(vehicle="full"))
    corners = [evaluate(spec(vehicle="full", corner=c)) for c in ("fl", "fr", "rl", "rr")]
    rms = math.sqrt(sum(float(c["tire_force_rms"]) ** 2 for c in corners) / 4)
    assert pooled["tire_force_rms"] == pytest.approx(rms)
    assert pooled["tire_force_peak"] == max(c["tire_force_peak"] for c in corners)


def test_a_failing_run_is_a_row_with_its_error() -> None:
    row = run_row(spec(scenario="no-such-scenario"))
    assert row["status"] == "failed"
    assert "no-such-scenario" in str(row["error"])


def test_every_preset_runs() -> None:
    for name in CONTROLLER_PRESETS:
        setting = 1.0 if name == "constant_current" else (2000.0 if name == "linear" else None)
        row = run_row(spec(controller=name, setting=setting))
        assert row["status"] == "ok", (name, row["error"])
