"""Local extrema of suspension velocity and damping force (thesis section 5.3, Fig 5.4).

The thesis builds the characteristic from the peak values of rattle velocity and estimated
damping force during each current step: at a velocity peak the acceleration is zero, so
hysteresis and inertia errors are smallest and each half-oscillation gives one clean
``(v, Fd)`` point. Here every local extremum of the velocity (``|v|`` and prominence at least
``min_velocity``) is paired with the extremum of the force of opposite sign within the same
half-oscillation (the run of samples where ``v`` keeps its sign), at most ``window`` seconds
away. Callers smooth both signals first with the same :func:`zero_phase_lowpass` (over the whole
log, so step edges see no filter transient): noise then does not bias the picked peaks and
neither signal is shifted relative to the other.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.signal import butter, find_peaks, sosfiltfilt

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class ExtremaPoints:
    """Paired peaks of one current step (one entry per velocity extremum)."""

    time: FloatArray
    """Time of the velocity extremum [s]."""
    velocity: FloatArray
    """Rattle velocity at the extremum [m/s]."""
    force: FloatArray
    """Opposing damping force extremum of the same half-oscillation [N]."""

    @property
    def count(self) -> int:
        return int(self.velocity.size)

    @staticmethod
    def concatenate(parts: list[ExtremaPoints]) -> ExtremaPoints:
        if not parts:
            empty = np.zeros(0)
            return ExtremaPoints(empty, empty, empty)
        return ExtremaPoints(
            np.concatenate([p.time for p in parts]),
            np.concatenate([p.velocity for p in parts]),
            np.concatenate([p.force for p in parts]),
        )


def zero_phase_lowpass(x: npt.ArrayLike, cutoff_hz: float, dt: float, order: int = 4) -> FloatArray:
    """Butterworth low-pass run forward and backward (no lag); short inputs pass through.

    The default fourth order (eighth after the two passes) at 8 Hz keeps the pitching
    (1-3 Hz) within 0.5 % and takes the 11 Hz wheel hop down to a few percent, so the picked
    peaks are those of the body motion the thesis's manoeuvre makes.
    """
    a = np.asarray(x, dtype=float)
    nyquist = 0.5 / dt
    if cutoff_hz >= nyquist or a.size < 64:
        return a.copy()
    sos = butter(order, cutoff_hz / nyquist, output="sos")
    return np.asarray(sosfiltfilt(sos, a), dtype=float)


def find_extrema(
    time: npt.ArrayLike,
    velocity: npt.ArrayLike,
    force: npt.ArrayLike,
    *,
    min_velocity: float = 0.02,
    window: float = 0.03,
) -> ExtremaPoints:
    """Pairs of (velocity extremum, opposing force extremum) of one step (see module doc).

    ``time`` must be uniformly sampled (the resampled IMU time base); ``velocity`` [m/s] and
    ``force`` [N] already smoothed alike.
    """
    t = np.asarray(time, dtype=float)
    if t.size < 3:
        empty = np.zeros(0)
        return ExtremaPoints(empty, empty, empty)
    dt = float(np.median(np.diff(t)))
    v = np.asarray(velocity, dtype=float)
    f = np.asarray(force, dtype=float)
    half = max(1, round(window / dt))
    # index ranges of constant velocity sign (half-oscillations)
    sign = np.sign(v)
    change = np.flatnonzero(np.diff(sign) != 0) + 1
    run_start = np.concatenate(([0], change))
    run_end = np.concatenate((change, [v.size]))
    times, vels, forces = [], [], []
    for s in (1.0, -1.0):
        peaks, _ = find_peaks(s * v, height=min_velocity, prominence=min_velocity)
        for k in peaks:
            r = int(np.searchsorted(run_start, k, side="right") - 1)
            a = max(int(run_start[r]), k - half)
            b = min(int(run_end[r]), k + half + 1)
            j = a + int(np.argmin(s * f[a:b]))  # the force opposes: most negative s*F
            times.append(t[k])
            vels.append(v[k])
            forces.append(f[j])
    order = np.argsort(times)
    return ExtremaPoints(
        np.asarray(times, dtype=float)[order],
        np.asarray(vels, dtype=float)[order],
        np.asarray(forces, dtype=float)[order],
    )
