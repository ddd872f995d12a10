"""config/cars/: the Table 4.1 car, a lighter and a heavier car, laden and unladen (issue 20)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from semiactive.config import config_problems, load_config, wheel_hop_hz

ROOT = Path(__file__).resolve().parents[2]
CARS = ROOT / "config" / "cars"
NAMES = ("sts", "compact", "suv")


def _body_hz(ms: float, kp: float, kt: float) -> float:
    """Body (ride) frequency of a corner: sprung mass on the spring and tyre in series [Hz]."""
    return math.sqrt(kp * kt / (kp + kt) / ms) / (2.0 * math.pi)


def test_six_car_files_and_each_passes_the_config_rules() -> None:
    files = sorted(CARS.glob("*.yaml"))
    assert [f.stem for f in files] == sorted(
        f"{n}-{load}" for n in NAMES for load in ("laden", "unladen")
    )
    for f in files:
        cfg = load_config(f)  # the cross-field rules run inside load_config too
        assert config_problems(cfg) == [], f
        for corner in cfg.vehicle.corner_list():
            assert 10.0 <= wheel_hop_hz(corner) <= 12.0, f
            body = _body_hz(corner.sprung_mass, corner.spring_stiffness, corner.tire_stiffness)
            assert 1.0 <= body <= 1.55, (f, body)


@pytest.mark.parametrize("name", NAMES)
def test_laden_and_unladen_are_plus_minus_20_percent_of_nominal(name: str) -> None:
    laden = load_config(CARS / f"{name}-laden.yaml").vehicle
    unladen = load_config(CARS / f"{name}-unladen.yaml").vehicle
    for a, b in zip(laden.corner_list(), unladen.corner_list(), strict=True):
        nominal = 0.5 * (a.sprung_mass + b.sprung_mass)
        assert a.sprung_mass == pytest.approx(1.2 * nominal)
        assert b.sprung_mass == pytest.approx(0.8 * nominal)
        # only the load differs
        for key in ("unsprung_mass", "spring_stiffness", "tire_stiffness", "x", "y"):
            assert getattr(a, key) == getattr(b, key)
    if name == "sts":  # the nominal is the shipped Table 4.1 car
        sts = load_config(ROOT / "config" / "sts.yaml").vehicle
        for a, s in zip(laden.corner_list(), sts.corner_list(), strict=True):
            assert a.sprung_mass == pytest.approx(1.2 * s.sprung_mass)


def test_the_lighter_and_heavier_cars_bracket_table_4_1() -> None:
    mass = {
        n: load_config(CARS / f"{n}-laden.yaml").vehicle.corner("fl").sprung_mass for n in NAMES
    }
    assert mass["compact"] < mass["sts"] < mass["suv"]
