"""End stops (bump and rebound stops) of the plants: force law, free travel, contact metrics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from semiactive.config import CORNERS, ConfigError, CornerConfig, load_config, parse_config
from semiactive.hil_sim import metrics
from semiactive.hil_sim.plant import FullCar, LinearDamper, QuarterCar, end_stop_force

DT = 1e-3
CORNER = CornerConfig(
    sprung_mass=493.0,
    unsprung_mass=62.0,
    spring_stiffness=35600.0,
    tire_stiffness=277000.0,
    x=0.0,
    y=0.0,
)
STOP = (
    CORNER.bump_stop_compression,
    CORNER.bump_stop_extension,
    CORNER.bump_stop_stiffness,
    CORNER.bump_stop_progression,
)


def test_defaults_and_validation() -> None:
    assert STOP == (0.080, 0.100, 50_000.0, 0.020)
    data = load_config("config/sts.yaml").model_dump()
    data["vehicle"]["corners"]["fl"]["bump_stop_compression"] = -0.01
    with pytest.raises(
        ConfigError, match=r"vehicle\.corners\.fl\.bump_stop_compression: .*greater than 0"
    ):
        parse_config(data, "x.yaml")


@pytest.mark.parametrize(
    ("travel", "expected"),
    [
        (0.0, 0.0),
        (-0.080, 0.0),  # touching, no deflection yet
        (0.100, 0.0),
        (-0.090, 50_000.0 * 0.010 * 1.25),  # compression: pushes the body up
        (-0.100, 50_000.0 * 0.020 * 2.0),  # secant stiffness doubled at the progression
        (0.130, -50_000.0 * 0.030 * 3.25),  # extension: pulls the body down
    ],
)
def test_force_law(travel: float, expected: float) -> None:
    assert end_stop_force(travel, *STOP) == pytest.approx(expected, rel=1e-12, abs=1e-12)


def test_quarter_car_applies_the_stop_force_beyond_the_free_travel() -> None:
    car = QuarterCar(CORNER, LinearDamper(0.0))
    # body 95 mm below the wheel: 15 mm into the jounce bumper, at rest (no damper force)
    car.set_state(-0.095, 0.0, 0.0, 0.0)
    fe = 50_000.0 * 0.015 * (1.0 + (0.015 / 0.020) ** 2)
    assert car.end_stop_force[0] == pytest.approx(fe)
    assert car.heave_accel == pytest.approx((fe + CORNER.spring_stiffness * 0.095) / 493.0)
    car.set_state(-0.05, 0.0, 0.0, 0.0)  # inside the free travel
    assert car.end_stop_force[0] == 0.0
    assert car.heave_accel == pytest.approx(CORNER.spring_stiffness * 0.05 / 493.0)


def test_full_car_applies_the_stop_force_at_the_right_corner() -> None:
    cfg = load_config("config/sts.yaml")
    car = FullCar(cfg.vehicle, LinearDamper(0.0))
    # rear-left wheel 120 mm down (extension of 120 mm there), the others at rest
    car.set_state((0.0, 0.0, 0.0, 0.0, 0.0, 0.0), [0.0, 0.0, -0.12, 0.0])
    k = CORNERS.index("rl")
    assert car.end_stop_force[k] == pytest.approx(-50_000.0 * 0.02 * 2.0)
    assert [f for j, f in enumerate(car.end_stop_force) if j != k] == [0.0, 0.0, 0.0]
    # the wheel is pulled up by spring and stop and pushed up by the tire (120 mm compressed):
    # mu zu'' = kp travel - Fes + Ftire
    c = cfg.vehicle.corner("rl")
    expected = (c.spring_stiffness * 0.12 + 2000.0 + c.tire_stiffness * 0.12) / c.unsprung_mass
    assert car._au[k] == pytest.approx(expected)


def _drive(car: QuarterCar, height: float, n: int = 2000) -> tuple[np.ndarray, np.ndarray]:
    """A 1 m cosine bump at 10 m/s with a soft constant damper; returns travel, stop force."""
    travel, stop = [], []
    for j in range(n):
        x = 10.0 * j * DT - 1.0
        zr = 0.5 * height * (1 - math.cos(2 * math.pi * x)) if 0 <= x <= 1.0 else 0.0
        car.step(DT, [zr], [0.0])
        travel.append(car.travel[0])
        stop.append(car.end_stop_force[0])
    return np.array(travel), np.array(stop)


def test_inside_the_free_travel_the_plant_is_unchanged() -> None:
    far = CORNER.model_copy(update={"bump_stop_compression": 10.0, "bump_stop_extension": 10.0})
    a, fa = _drive(QuarterCar(CORNER, LinearDamper(1500.0)), 0.03)
    b, _ = _drive(QuarterCar(far, LinearDamper(1500.0)), 0.03)
    assert np.max(np.abs(a)) < 0.08
    assert np.all(fa == 0.0)
    np.testing.assert_array_equal(a, b)


def test_a_big_bump_hits_the_stop_and_the_contact_is_measured() -> None:
    far = CORNER.model_copy(update={"bump_stop_compression": 10.0, "bump_stop_extension": 10.0})
    travel, stop = _drive(QuarterCar(CORNER, LinearDamper(500.0)), 0.15)
    free, _ = _drive(QuarterCar(far, LinearDamper(500.0)), 0.15)
    assert np.min(free) < -0.1  # without stops the wheel would go 20+ mm past the bumper
    assert np.min(travel) > np.min(free)  # the bumper limits the compression
    contact = stop != 0.0
    assert contact.any() and np.all(stop[contact & (travel < 0)] > 0.0)
    # the recorded force is the analytic law of the recorded travel
    law = np.array([end_stop_force(t, *STOP) for t in travel])
    np.testing.assert_allclose(stop, law, rtol=1e-12)
    zeros = np.zeros_like(travel)
    m = metrics.corner_metrics(
        zeros, zeros, travel, np.ones_like(travel, bool), 1 / DT, end_stop_force=stop
    )
    assert m.end_stop_time == pytest.approx(np.count_nonzero(contact) * DT)
    assert m.end_stop_time > 0.005
    assert m.end_stop_force_peak == pytest.approx(np.max(np.abs(stop)))
    assert m.end_stop_force_peak > 1000.0


def test_metrics_without_stop_data_report_no_contact() -> None:
    z = np.zeros(100)
    m = metrics.corner_metrics(z, z, z, np.ones(100, bool), 1000.0)
    assert (m.end_stop_time, m.end_stop_force_peak) == (0.0, 0.0)
    f = np.zeros(100)
    f[10:35] = -500.0
    assert metrics.end_stop_time(f, 1000.0) == pytest.approx(0.025)
