"""Ride and handling metrics of a simulated run (thesis sections 4.5 and 5.4, Table 5.1).

Comfort: RMS and ISO 2631-1 Wk-weighted RMS of the sprung-mass acceleration (the weighting is
:mod:`semiactive.standards.iso2631`, the project's one implementation) and its Welch PSD (Fig
4.9a). Handling: RMS and peak of the dynamic tire force and the time the tire is off the ground
(Fig 4.10b). Suspension: travel RMS and maximum, time on the end stops and their peak force.
Running RMS (Fig 4.9b/c) over a sliding window.
All inputs are 1-D numpy arrays sampled at ``fs`` [Hz].
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import numpy.typing as npt
from scipy import signal

from semiactive.standards.iso2631 import wk_filter

FloatArray = npt.NDArray[np.float64]


def rms(x: npt.ArrayLike) -> float:
    """Root mean square of ``x``."""
    a = np.asarray(x, dtype=float)
    if a.size == 0:
        raise ValueError("RMS of an empty signal")
    return float(np.sqrt(np.mean(a * a)))


def peak(x: npt.ArrayLike) -> float:
    """Largest absolute value of ``x``."""
    return float(np.max(np.abs(np.asarray(x, dtype=float))))


def wk_weighted(accel: npt.ArrayLike, fs: float) -> FloatArray:
    """Wk-weighted acceleration [m/s^2] (ISO 2631-1, causal, from rest)."""
    return wk_filter(accel, fs)


def running_rms(x: npt.ArrayLike, fs: float, window: float = 1.0) -> FloatArray:
    """RMS over the trailing ``window`` [s] at every sample (shorter at the start).

    The thesis's Fig 4.9b/c running RMS; cumulative sums keep it O(n).
    """
    a = np.asarray(x, dtype=float)
    n = max(1, round(window * fs))
    c = np.concatenate(([0.0], np.cumsum(a * a)))
    idx = np.arange(1, a.size + 1)
    lo = np.maximum(idx - n, 0)
    return np.asarray(np.sqrt(np.maximum(c[idx] - c[lo], 0.0) / (idx - lo)), dtype=float)


def sprung_accel_psd(
    accel: npt.ArrayLike, fs: float, resolution_hz: float = 0.1
) -> tuple[FloatArray, FloatArray]:
    """Welch PSD of the sprung acceleration: (f [Hz], PSD [(m/s^2)^2/Hz]), Hann windows of
    ``1/resolution_hz`` s (shortened for short signals), 50 % overlap."""
    a = np.asarray(accel, dtype=float)
    nperseg = min(a.size, max(16, round(fs / resolution_hz)))
    f, p = signal.welch(a, fs=fs, nperseg=nperseg)
    return np.asarray(f, dtype=float), np.asarray(p, dtype=float)


def lift_off_time(in_contact: npt.ArrayLike, fs: float) -> float:
    """Time [s] with the tire off the ground (contact flag false)."""
    c = np.asarray(in_contact, dtype=bool)
    return float(np.count_nonzero(~c)) / fs


def end_stop_time(end_stop_force: npt.ArrayLike, fs: float) -> float:
    """Time [s] with an end stop in contact (non-zero end-stop force)."""
    f = np.asarray(end_stop_force, dtype=float)
    return float(np.count_nonzero(np.abs(f) > 0.0)) / fs


@dataclass(frozen=True)
class CornerMetrics:
    """Table 5.1 figures for one corner over one window."""

    accel_rms: float
    """RMS sprung acceleration [m/s^2]."""
    accel_wk_rms: float
    """ISO 2631-1 Wk-weighted RMS sprung acceleration [m/s^2]."""
    accel_peak: float
    tire_force_rms: float
    """RMS dynamic tire force [N]."""
    tire_force_peak: float
    """Peak |dynamic tire force| [N]."""
    lift_off_time: float
    """Time with the tire off the ground [s]."""
    travel_rms: float
    """RMS suspension travel [m]."""
    travel_max: float
    """Largest |travel| [m]."""
    end_stop_time: float = 0.0
    """Time with an end stop (bump or rebound stop) in contact [s]."""
    end_stop_force_peak: float = 0.0
    """Peak |end-stop force| [N] (0 without contact; nan when not recorded, e.g. a log)."""

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def corner_metrics(
    sprung_accel: npt.ArrayLike,
    tire_force: npt.ArrayLike,
    travel: npt.ArrayLike,
    in_contact: npt.ArrayLike,
    fs: float,
    start: int = 0,
    stop: int | None = None,
    *,
    end_stop_force: npt.ArrayLike | None = None,
) -> CornerMetrics:
    """Metrics of one corner over samples ``start:stop``.

    ``end_stop_force`` [N] (0 while free) gives the contact time and peak; ``None`` = no stops.

    The Wk filter runs over the whole record (from rest at the beginning of the run) and only
    its output inside the window is used, so the window start does not restart its transient.
    """
    a = np.asarray(sprung_accel, dtype=float)
    w = wk_weighted(a, fs)
    sl = slice(start, stop)
    if a[sl].size == 0:
        raise ValueError(f"empty metrics window [{start}:{stop}] of {a.size} samples")
    ft = np.asarray(tire_force, dtype=float)[sl]
    tr = np.asarray(travel, dtype=float)[sl]
    if end_stop_force is None:
        stop_time = stop_peak = 0.0
    else:
        fe = np.asarray(end_stop_force, dtype=float)[sl]
        stop_time = end_stop_time(fe, fs)
        stop_peak = peak(fe)
    return CornerMetrics(
        accel_rms=rms(a[sl]),
        accel_wk_rms=rms(w[sl]),
        accel_peak=peak(a[sl]),
        tire_force_rms=rms(ft),
        tire_force_peak=peak(ft),
        lift_off_time=lift_off_time(np.asarray(in_contact)[sl], fs),
        travel_rms=rms(tr),
        travel_max=peak(tr),
        end_stop_time=stop_time,
        end_stop_force_peak=stop_peak,
    )


def percent_change(value: float, baseline: float) -> float:
    """``100 (value - baseline) / baseline`` [%], nan for a zero baseline."""
    return 100.0 * (value - baseline) / baseline if baseline else math.nan
