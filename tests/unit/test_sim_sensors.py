"""Simulated sensors: rates, noise, bias, quantization, reproducibility (section 5.1/5.2)."""

from __future__ import annotations

import numpy as np
import pytest

from semiactive.hil_sim.sensors import (
    CURRENT,
    IMU,
    TRAVEL,
    WHEEL_LOAD,
    SensorConfig,
    SensorSuite,
    StreamConfig,
)


class FakePlant:
    def __init__(self, n: int = 4) -> None:
        self.heave_accel = 0.3
        self.roll_rate = 0.01
        self.pitch_rate = -0.02
        self.travel = [0.001 * (k + 1) for k in range(n)]
        self.tire_force = [100.0 * k - 50.0 for k in range(n)]
        self.static_tire_force = [5000.0] * n
        self.coil_current = [1.0 + k for k in range(n)]


def _run(suite: SensorSuite, plant: FakePlant, n: int, dt: float = 1e-3) -> list[int]:
    return [suite.update(k * dt, plant) for k in range(n)]


def test_ideal_sensors_read_the_truth_and_wheel_load_is_static_plus_dynamic() -> None:
    plant = FakePlant()
    suite = SensorSuite(SensorConfig.ideal(), 4)
    s = suite.sample(0.0, plant)
    assert s.imu is not None and s.imu.heave_accel == 0.3
    assert (s.imu.roll_rate, s.imu.pitch_rate) == (0.01, -0.02)
    assert s.travel == tuple(plant.travel)
    assert s.wheel_load == tuple(5000.0 + f for f in plant.tire_force)
    assert s.current == tuple(plant.coil_current)


def test_each_stream_samples_at_its_own_rate() -> None:
    suite = SensorSuite(SensorConfig(), 4)
    flags = _run(suite, FakePlant(), 1000)
    count = {
        name: sum(bool(f & bit) for f in flags)
        for name, bit in (
            ("imu", IMU),
            ("travel", TRAVEL),
            ("load", WHEEL_LOAD),
            ("current", CURRENT),
        )
    }
    assert count == {"imu": 1000, "travel": 1000, "load": 100, "current": 100}
    s = suite.sample(0.9995, FakePlant())  # before the next 100 Hz samples (t = 1 s)
    assert s.current is None


def test_noise_bias_and_quantization_statistics() -> None:
    cfg = SensorConfig(
        accel=StreamConfig(1000.0, noise_rms=0.05, bias=0.02, resolution=0.001),
        travel=StreamConfig(1000.0, noise_rms=1e-4, bias=0.0, resolution=1e-5),
    )
    plant = FakePlant(1)
    suite = SensorSuite(cfg, 1, seed=5)
    acc, tr = [], []
    for k in range(20000):
        suite.update(k * 1e-3, plant)
        acc.append(suite.heave_accel)
        tr.append(suite.travel[0])
    acc_a, tr_a = np.array(acc), np.array(tr)
    assert acc_a.mean() == pytest.approx(0.3 + 0.02, abs=0.002)
    assert acc_a.std() == pytest.approx(0.05, rel=0.05)
    assert tr_a.std() == pytest.approx(1e-4, rel=0.05)
    # every reading is a multiple of the resolution
    np.testing.assert_allclose(acc_a / 0.001, np.round(acc_a / 0.001), atol=1e-6)
    np.testing.assert_allclose(tr_a / 1e-5, np.round(tr_a / 1e-5), atol=1e-6)


def test_noise_is_reproducible_from_the_seed() -> None:
    def readings(seed: int) -> list[float]:
        suite = SensorSuite(SensorConfig(), 4, seed=seed)
        plant = FakePlant()
        out = []
        for k in range(50):
            suite.update(k * 1e-3, plant)
            out.append(suite.heave_accel)
        return out

    assert readings(1) == readings(1)
    assert readings(1) != readings(2)


def test_bad_sensor_settings() -> None:
    with pytest.raises(ValueError, match="rate"):
        StreamConfig(0.0, 0.1)
    with pytest.raises(ValueError, match=">= 0"):
        StreamConfig(100.0, -0.1)
    with pytest.raises(ValueError, match="n_corners"):
        SensorSuite(SensorConfig(), 2)
