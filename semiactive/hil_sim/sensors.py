"""Simulated sensors of the test car (thesis section 5.1, Fig 5.1): what the controller may see.

* IMU at the sprung-mass CoG: vertical acceleration (gravity removed) [m/s^2], roll rate p and
  pitch rate q [rad/s] (ISO 8855). On a quarter car it sees the corner's sprung acceleration.
* Travel sensors (string potentiometers): ``zs - zu`` per corner [m], + = extension.
* Wheel-load sensors: the true total vertical tire force ``Fstat + Ftire`` [N] per corner, for
  validation only (section 5.2) -- the controller never gets it.
* Amplifier current feedback: the coil current per corner [A].

Each stream has its own rate, Gaussian noise, a constant bias and the quantization of its CAN
signal (resolution = DBC scale factor), and is sampled from the plant's true outputs whenever its
period has elapsed; in between the last reading is held. Noise comes from a seeded
``numpy.random.Generator`` in blocks (drawn once per 8192 numbers, consumed as Python floats by
one C call each), so a run is reproducible from its seed and the per-step cost stays small.

:meth:`SensorSuite.update` is the hot-path form (updates ``suite.imu``/``suite.travel``/... in
place and says which streams sampled); :meth:`SensorSuite.sample` returns the new readings as a
:class:`SensorSamples` for callers that turn them into frames (HIL node, calibration logs).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from functools import partial
from itertools import chain
from typing import Protocol

import numpy as np

IMU = 1
TRAVEL = 2
WHEEL_LOAD = 4
CURRENT = 8
"""Bit flags returned by :meth:`SensorSuite.update`: which streams produced a new sample."""

_NOISE_BLOCK = 8192


@dataclass(frozen=True)
class StreamConfig:
    """One sensor stream: sample rate, noise, bias and quantization (all in the signal's unit)."""

    rate_hz: float
    noise_rms: float
    bias: float = 0.0
    resolution: float = 0.0
    """Quantization step (the DBC scale factor); 0 = no quantization."""

    def __post_init__(self) -> None:
        if not self.rate_hz > 0.0:
            raise ValueError(f"sensor rate must be > 0 Hz (got {self.rate_hz})")
        if self.noise_rms < 0.0 or self.resolution < 0.0:
            raise ValueError("sensor noise and resolution must be >= 0")


@dataclass(frozen=True)
class SensorConfig:
    """All simulated sensors. Defaults: a good automotive IMU and string potentiometers.

    Noise: accelerometer 0.05 m/s^2 rms, gyro 0.002 rad/s (0.11 deg/s) rms, travel 0.1 mm rms,
    wheel load 10 N rms, current feedback 5 mA rms. Rates and resolutions are those of the CAN
    matrix (dbc/semiactive.dbc): IMU and TRAVEL every 1 ms, WHEEL_LOAD and AMPLIFIER_STATUS
    every 10 ms; scale factors accel 0.002 m/s^2, rate 0.0005 rad/s, travel 0.1 mm, load 5 N,
    current 5 mA.
    """

    accel: StreamConfig = field(default_factory=lambda: StreamConfig(1000.0, 0.05, 0.02, 0.002))
    gyro: StreamConfig = field(default_factory=lambda: StreamConfig(1000.0, 0.002, 0.001, 5e-4))
    travel: StreamConfig = field(default_factory=lambda: StreamConfig(1000.0, 1e-4, 2e-4, 1e-4))
    wheel_load: StreamConfig = field(default_factory=lambda: StreamConfig(100.0, 10.0, 0.0, 5.0))
    current: StreamConfig = field(default_factory=lambda: StreamConfig(100.0, 0.005, 0.0, 0.005))

    @staticmethod
    def ideal(rate_hz: float = 1000.0) -> SensorConfig:
        """Noise-free, unbiased, unquantized sensors at ``rate_hz`` (model checks)."""
        s = StreamConfig(rate_hz, 0.0)
        return SensorConfig(s, s, s, s, s)


class PlantOutputs(Protocol):
    """What the sensors read from a plant (:class:`~semiactive.hil_sim.plant.QuarterCar`,
    :class:`~semiactive.hil_sim.plant.FullCar`)."""

    heave_accel: float
    roll_rate: float
    pitch_rate: float
    travel: list[float]
    tire_force: list[float]
    static_tire_force: list[float]
    coil_current: list[float]


@dataclass(frozen=True, slots=True)
class ImuReading:
    heave_accel: float
    """Vertical acceleration at the CoG, gravity removed [m/s^2]."""
    roll_rate: float
    """p about +x [rad/s]."""
    pitch_rate: float
    """q about +y [rad/s]."""


@dataclass(frozen=True, slots=True)
class SensorSamples:
    """The readings that became due at ``t`` [s]; ``None`` for streams not sampled then."""

    t: float
    imu: ImuReading | None = None
    travel: tuple[float, ...] | None = None
    """[m] per corner (fl, fr, rl, rr order; one value on a quarter car)."""
    wheel_load: tuple[float, ...] | None = None
    """Total vertical tire force [N] per corner (validation only)."""
    current: tuple[float, ...] | None = None
    """Measured coil current [A] per corner."""


def _noise_blocks(rng: np.random.Generator) -> Iterator[list[float]]:
    while True:
        yield rng.standard_normal(_NOISE_BLOCK).tolist()


def _noise_source(rng: np.random.Generator) -> Callable[[], float]:
    """Standard-normal numbers from ``rng``, drawn in blocks, handed out one float per call.

    ``next`` on a chain of the blocks: one C call per number (no Python frame), the same
    sequence as drawing the blocks one after the other.
    """
    return partial(next, chain.from_iterable(_noise_blocks(rng)))


class _Stream:
    """Due-time bookkeeping and the measurement model ``q(x + bias + noise)`` of one stream."""

    __slots__ = ("bias", "inv_res", "next_due", "noise", "period", "res", "rms")

    def __init__(self, cfg: StreamConfig, noise: Callable[[], float]) -> None:
        self.period = 1.0 / cfg.rate_hz
        self.next_due = 0.0
        self.rms = cfg.noise_rms
        self.bias = cfg.bias
        self.res = cfg.resolution
        self.inv_res = 1.0 / cfg.resolution if cfg.resolution > 0.0 else 0.0
        self.noise = noise

    def is_due(self, t: float) -> bool:
        """A sample is due at ``t`` [s] (a microsecond of tolerance keeps float time stamps
        from skipping one)."""
        return t + 1e-6 >= self.next_due

    def advance(self, t: float) -> None:
        """Schedule the next sample after one taken at ``t`` [s]."""
        next_due = self.next_due + self.period
        # a long gap (e.g. first call late): resynchronise
        self.next_due = next_due if next_due > t else t + self.period

    def due(self, t: float) -> bool:
        """:meth:`is_due`, and if so :meth:`advance`."""
        if t + 1e-6 < self.next_due:
            return False
        self.advance(t)
        return True

    def measure(self, x: float) -> float:
        y = x + self.bias
        if self.rms:
            y += self.rms * self.noise()
        if self.inv_res:
            y = math.floor(y * self.inv_res + 0.5) * self.res
        return y

    def sample(self, t: float, x: float) -> float:
        """:meth:`advance` and :meth:`measure` ``x`` in one call (the per-cycle streams)."""
        self.advance(t)
        return self.measure(x)

    def sample_into(
        self,
        t: float,
        out: list[float],
        values: Sequence[float],
        offsets: Sequence[float] | None = None,
    ) -> None:
        """:meth:`advance`, then :meth:`measure` of each ``values[k] (+ offsets[k])`` into
        ``out`` (one call per stream, not per value)."""
        self.advance(t)
        bias, rms, inv, res, noise = self.bias, self.rms, self.inv_res, self.res, self.noise
        floor = math.floor
        for k, x in enumerate(values):
            y = x + bias if offsets is None else x + offsets[k] + bias
            if rms:
                y += rms * noise()
            if inv:
                y = floor(y * inv + 0.5) * res
            out[k] = y


class SensorSuite:
    """The sensors of one simulated vehicle with ``n_corners`` (1 = quarter car, 4 = full car)."""

    def __init__(
        self, config: SensorConfig, n_corners: int, seed: int | np.random.Generator = 0
    ) -> None:
        if n_corners not in (1, 4):
            raise ValueError(f"n_corners must be 1 or 4 (got {n_corners})")
        self.config = config
        self.n_corners = n_corners
        rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        noise = _noise_source(rng)
        self._accel = _Stream(config.accel, noise)
        self._gyro = _Stream(config.gyro, noise)
        self._travel = _Stream(config.travel, noise)
        self._load = _Stream(config.wheel_load, noise)
        self._current = _Stream(config.current, noise)
        self._streams = (self._accel, self._gyro, self._travel, self._load, self._current)
        # latest readings (held between samples)
        self.heave_accel = 0.0
        self.roll_rate = 0.0
        self.pitch_rate = 0.0
        self.travel: list[float] = [0.0] * n_corners
        self.wheel_load: list[float] = [0.0] * n_corners
        self.current: list[float] = [0.0] * n_corners

    def update(self, t: float, plant: PlantOutputs) -> int:
        """Sample every stream that is due at ``t`` [s]; returns the flags of those sampled."""
        flags = 0
        late = t + 1e-6  # _Stream.is_due, inlined: this runs every control cycle
        acc, gyro, travel, load, current = self._streams
        if late >= acc.next_due:
            self.heave_accel = acc.sample(t, plant.heave_accel)
            flags = IMU
        if late >= gyro.next_due:
            if self.n_corners > 1:  # a quarter car has no roll or pitch to measure
                self.roll_rate = gyro.sample(t, plant.roll_rate)
                self.pitch_rate = gyro.measure(plant.pitch_rate)
            else:
                gyro.advance(t)
            flags |= IMU
        if late >= travel.next_due:
            travel.sample_into(t, self.travel, plant.travel)
            flags |= TRAVEL
        if late >= load.next_due:
            load.sample_into(t, self.wheel_load, plant.tire_force, plant.static_tire_force)
            flags |= WHEEL_LOAD
        if late >= current.next_due:
            current.sample_into(t, self.current, plant.coil_current)
            flags |= CURRENT
        return flags

    def sample(self, t: float, plant: PlantOutputs) -> SensorSamples:
        """Sample the due streams at ``t`` [s] and return the new readings."""
        flags = self.update(t, plant)
        return SensorSamples(
            t=t,
            imu=ImuReading(self.heave_accel, self.roll_rate, self.pitch_rate)
            if flags & IMU
            else None,
            travel=tuple(self.travel) if flags & TRAVEL else None,
            wheel_load=tuple(self.wheel_load) if flags & WHEEL_LOAD else None,
            current=tuple(self.current) if flags & CURRENT else None,
        )


def sensor_rates(config: SensorConfig) -> dict[str, float]:
    """Rate of each stream [Hz] (for logs and docs)."""
    return {
        "imu": config.accel.rate_hz,
        "travel": config.travel.rate_hz,
        "wheel_load": config.wheel_load.rate_hz,
        "current": config.current.rate_hz,
    }
