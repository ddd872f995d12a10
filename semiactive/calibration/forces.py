"""Damping force and suspension velocity per corner from a decoded log (thesis Eq 5.2).

The force is the unsprung-mass equation of motion solved for the damper (Eq 5.2, thesis signs
of docs/architecture.md)::

    Fd = -mu zu'' + kp (zs - zu) - kt (zu - zr)

* ``zu''`` = corner sprung acceleration (Eq 5.1 from the CoG IMU: heave, and roll/pitch
  rates differentiated by central differences) minus the rattle acceleration
  ``d2/dt2 (zs - zu)``; the estimator of Fig 4.5
  (:class:`~semiactive.control.estimator.CornerEstimator`) computes both, with its low-pass;
* ``kp (zs - zu)``: the spring on the travel measured from the static equilibrium;
* ``-kt (zu - zr)`` is the dynamic tire force: the wheel-load sensor minus the static load.

The suspension velocity is the estimator's rattle velocity.

Time alignment: the streams have their own rates and time stamps (IMU and travel 1 kHz, wheel
load and amplifier 100 Hz on the shipped DBC). Everything is interpolated (cubic spline) onto one
uniform time base at the IMU's median period, over the time all four streams cover; a gap in any
stream longer than :data:`MAX_GAP` seconds splits the base into spans and the estimator starts
afresh in each (its first :data:`SETTLE` seconds are not used). The travel and the measured tire
force pass through the same low-pass as the estimator's acceleration branch, so all three terms
of Eq 5.2 carry the same lag.

Static reference (``static="auto"``): the plan starts with the car standing still; if the log
begins with such a quiet part (travel and wheel load flat for at least :data:`QUIET_MIN`
seconds) the static wheel loads, static travels and the IMU's heave offset are its means
("quiet_start"). Otherwise the static load is ``(ms + mu) g`` from the config and the travel
zero is the sensor's zero ("config"); ``static="config"`` forces that and ``"quiet"`` requires
the quiet start.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt
from scipy.interpolate import CubicSpline
from scipy.signal import lfilter, lfilter_zi

from semiactive.calibration.extrema import zero_phase_lowpass
from semiactive.calibration.signals import LogSignals, Series
from semiactive.config import CORNERS, EstimatorConfig, VehicleConfig
from semiactive.control.estimator import (
    CornerEstimator,
    corner_accelerations,
)
from semiactive.control.filters import lowpass_derivative_biquads
from semiactive.recording import RecordingError

FloatArray = npt.NDArray[np.float64]
StaticMode = Literal["auto", "quiet", "config"]

MAX_GAP = 0.05
"""A stream silent for longer than this [s] splits the time base."""
SETTLE = 0.5
"""Filter start-up time not used at the start of a span [s]."""
MIN_SPAN = 2.0
"""Shortest span worth processing [s]."""
QUIET_MIN = 1.0
"""Shortest quiet start accepted for the static reference [s]."""
QUIET_TRAVEL = 0.002
"""Largest deviation of the (10 Hz smoothed) travel from its start value in a quiet part [m]."""
QUIET_LOAD = 150.0
"""Largest deviation of the (10 Hz smoothed) wheel load from its start value [N]."""


@dataclass(frozen=True)
class StaticReference:
    """Static equilibrium the dynamic quantities are measured from."""

    source: Literal["quiet_start", "config"]
    window: tuple[float, float] | None
    """Time range of the quiet start [s] (None for "config")."""
    wheel_load: tuple[float, ...]
    """Static wheel load per corner [N]."""
    travel: tuple[float, ...]
    """Static travel reading per corner [m]."""
    heave_offset: float
    """IMU heave reading at rest [m/s^2] (bias)."""

    def as_dict(self) -> dict[str, object]:
        return {
            "source": self.source,
            "window": list(self.window) if self.window else None,
            "wheel_load": {c: round(v, 1) for c, v in zip(CORNERS, self.wheel_load, strict=True)},
            "travel": {c: round(v, 6) for c, v in zip(CORNERS, self.travel, strict=True)},
            "heave_offset": round(self.heave_offset, 5),
        }


@dataclass
class CornerSeries:
    """Suspension velocity and damping force of one corner on one span of the time base."""

    corner: str
    time: FloatArray
    """Uniform time base [s]."""
    rattle_velocity: FloatArray
    """d/dt(zs - zu) [m/s] (estimator)."""
    damper_force: FloatArray
    """Fd by Eq 5.2 [N]."""
    valid_from: float
    """Samples before this time are filter start-up [s]."""


def _interp(series: Series, t: FloatArray) -> FloatArray:
    """``series`` at times ``t``: a cubic spline through the samples.

    Linear interpolation would cost the 100 Hz wheel load ~15 % of its 11 Hz wheel-hop
    content (chord error); the spline reconstructs it to a fraction of a percent.
    """
    return np.asarray(CubicSpline(series.time, series.values, axis=0)(t), dtype=float)


def time_spans(signals: LogSignals) -> tuple[float, list[FloatArray]]:
    """The IMU period [s] and the uniform time base, split at gaps (module doc)."""
    streams = signals.streams()
    imu_t = signals.imu.time
    dt = float(np.median(np.diff(imu_t)))
    if not dt > 0:
        raise RecordingError(f"{signals.path}: IMU time stamps do not advance")
    t0 = max(s.span()[0] for s in streams.values())
    t1 = min(s.span()[1] for s in streams.values())
    if t1 - t0 < MIN_SPAN:
        raise RecordingError(
            f"{signals.path}: the streams overlap for only {max(0.0, t1 - t0):.2f} s "
            f"(IMU, travel, wheel load and amplifier must all cover at least {MIN_SPAN:g} s)"
        )
    base = t0 + dt * np.arange(int(np.floor((t1 - t0) / dt)) + 1)
    ok = np.ones(base.size, dtype=bool)
    for s in streams.values():
        gaps = np.flatnonzero(np.diff(s.time) > MAX_GAP)
        for g in gaps:
            ok &= ~((base > s.time[g]) & (base < s.time[g + 1]))
    edges = np.flatnonzero(np.diff(ok.astype(np.int8)))
    starts = np.concatenate(([0] if ok[0] else [], edges[~ok[edges]] + 1)).astype(int)
    ends = np.concatenate((edges[ok[edges]] + 1, [ok.size] if ok[-1] else [])).astype(int)
    spans: list[FloatArray] = [
        np.asarray(base[a:b], dtype=float)
        for a, b in zip(starts, ends, strict=True)
        if (b - a) * dt >= MIN_SPAN
    ]
    if not spans:
        raise RecordingError(
            f"{signals.path}: no stretch of {MIN_SPAN:g} s without a gap longer than "
            f"{MAX_GAP * 1000:.0f} ms in the sensor streams"
        )
    return dt, spans


def static_reference(
    signals: LogSignals, vehicle: VehicleConfig, mode: StaticMode = "auto"
) -> StaticReference:
    """Static loads and travels from the quiet start or the config (module doc)."""
    config_ref = StaticReference(
        "config",
        None,
        tuple(c.static_tire_force for c in vehicle.corner_list()),
        (0.0,) * 4,
        0.0,
    )
    if mode == "config":
        return config_ref
    window = _quiet_window(signals)
    if window is None:
        if mode == "quiet":
            raise RecordingError(
                f"{signals.path}: no quiet start (the car standing still for at least "
                f"{QUIET_MIN:g} s at the start of the log): record one, or use "
                "--static-load config"
            )
        return config_ref
    a, b = window

    def mean(s: Series) -> FloatArray:
        sel = (s.time >= a) & (s.time <= b)
        return np.asarray(s.values[sel].mean(axis=0), dtype=float)

    return StaticReference(
        "quiet_start",
        (round(a, 4), round(b, 4)),
        tuple(float(x) for x in mean(signals.wheel_load)),
        tuple(float(x) for x in mean(signals.travel)),
        float(mean(signals.imu)[0]),
    )


def _quiet_window(signals: LogSignals) -> tuple[float, float] | None:
    """The quiet start [t0, t1] (travel and load flat), or None if shorter than QUIET_MIN."""
    ends = []
    for s, limit in ((signals.travel, QUIET_TRAVEL), (signals.wheel_load, QUIET_LOAD)):
        if s.count < 8:
            return None
        dt = float(np.median(np.diff(s.time)))
        smooth = np.column_stack(
            [zero_phase_lowpass(s.values[:, k], 10.0, dt) for k in range(s.values.shape[1])]
        )
        head = s.time <= s.time[0] + 0.3
        start = np.median(smooth[head], axis=0)
        moved = np.flatnonzero(np.any(np.abs(smooth - start) > limit, axis=1))
        ends.append(float(s.time[moved[0]]) if moved.size else float(s.time[-1]))
    t0 = max(signals.travel.time[0], signals.wheel_load.time[0], signals.imu.time[0])
    # leave a margin before the first movement: the smoothing spreads it backwards
    t1 = min(ends) - 0.2
    if t1 - t0 < QUIET_MIN:
        return None
    return float(t0), float(t1)


def _lowpass(x: FloatArray, cutoff_hz: float, dt: float) -> FloatArray:
    """The estimator's low-pass LP(s) (Fig 4.5), causal, primed at the first value."""
    b0, b1, b2, a1, a2 = lowpass_derivative_biquads(cutoff_hz, dt)[0]
    b, a = [b0, b1, b2], [1.0, a1, a2]
    y, _ = lfilter(b, a, x, zi=lfilter_zi(b, a) * x[0])
    return np.asarray(y, dtype=float)


def corner_series(
    signals: LogSignals,
    vehicle: VehicleConfig,
    estimator: EstimatorConfig,
    static: StaticReference,
) -> list[CornerSeries]:
    """Rattle velocity and Eq 5.2 damper force of every corner on every span of the log."""
    dt, spans = time_spans(signals)
    corners = vehicle.corner_list()
    out: list[CornerSeries] = []
    for t in spans:
        imu = _interp(signals.imu, t)
        travel = _interp(signals.travel, t) - np.asarray(static.travel)[None, :]
        tire = _interp(signals.wheel_load, t) - np.asarray(static.wheel_load)[None, :]
        heave = imu[:, 0] - static.heave_offset
        # central differences: no lag, so the estimator's low-pass acts once on the whole
        # corner acceleration, as on the travel (the daemon's causal BodyRateDifferentiator
        # would low-pass the rotational part twice and bias Eq 5.2 at the pitch peaks)
        roll_accel = np.gradient(imu[:, 1], dt)
        pitch_accel = np.gradient(imu[:, 2], dt)
        # Eq 5.1 is linear: the float function applied to whole arrays at once
        accel: FloatArray = np.asarray(
            corner_accelerations(heave, roll_accel, pitch_accel, corners),  # type: ignore[arg-type]
            dtype=np.float64,
        )
        for k, (name, corner) in enumerate(zip(CORNERS, corners, strict=True)):
            est = CornerEstimator(corner, estimator, dt)
            velocity = np.empty(t.size)
            unsprung_accel = np.empty(t.size)
            for n, (a, x) in enumerate(zip(accel[k].tolist(), travel[:, k].tolist(), strict=True)):
                state = est.update(a, x)
                velocity[n] = state.rattle_velocity
                unsprung_accel[n] = state.unsprung_accel
            force = (
                -corner.unsprung_mass * unsprung_accel
                + corner.spring_stiffness * _lowpass(travel[:, k], estimator.lowpass_hz, dt)
                + _lowpass(tire[:, k], estimator.lowpass_hz, dt)
            )
            out.append(CornerSeries(name, t, velocity, force, float(t[0]) + SETTLE))
    return out
