"""Split a log into constant-current steps from the amplifier's measured coil current.

The daemon's ``current_schedule`` holds each current for a while; the measured current (the
amplifier status frame) then sits in a narrow band with a short transition (coil time constant,
~10 ms) between steps. A step is a maximal run of samples whose spread stays within
``2 * tolerance``; runs shorter than ``min_duration`` are transitions or glitches and dropped,
and ``settle`` seconds are cut from both ends so the fit never sees a current in motion.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.signal import medfilt

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class CurrentStep:
    """One constant-current interval of one corner."""

    start: float
    """First time inside the step (after the settle margin) [s]."""
    end: float
    """Last time inside the step [s]."""
    current: float
    """Median measured coil current [A]."""
    samples: int
    """Amplifier status samples in the step."""


def segment_current(
    time: npt.ArrayLike,
    current: npt.ArrayLike,
    *,
    tolerance: float = 0.1,
    min_duration: float = 2.0,
    settle: float = 0.5,
) -> list[CurrentStep]:
    """Constant-current steps of one channel: ``time`` [s] and measured ``current`` [A]."""
    t = np.asarray(time, dtype=float)
    raw = np.asarray(current, dtype=float)
    if t.size == 0:
        return []
    # a 5-sample median removes single-frame glitches without moving the step edges
    i = medfilt(raw, 5) if raw.size >= 5 else raw
    steps: list[CurrentStep] = []
    start = 0
    lo = hi = float(i[0])
    for k in range(1, i.size + 1):
        if k < i.size:
            x = float(i[k])
            nlo, nhi = min(lo, x), max(hi, x)
            if nhi - nlo <= 2.0 * tolerance:
                lo, hi = nlo, nhi
                continue
        step = _make_step(t, raw, start, k, min_duration, settle)
        if step is not None:
            steps.append(step)
        if k < i.size:
            start = k
            lo = hi = float(i[k])
    return steps


def _make_step(
    t: FloatArray, raw: FloatArray, a: int, b: int, min_duration: float, settle: float
) -> CurrentStep | None:
    t0, t1 = float(t[a]) + settle, float(t[b - 1]) - settle
    if t1 - t0 < min_duration:
        return None
    inside = (t >= t0) & (t <= t1)
    inside[:a] = False
    inside[b:] = False
    return CurrentStep(t0, t1, float(np.median(raw[inside])), int(np.count_nonzero(inside)))


def group_currents(currents: Sequence[float], tolerance: float) -> list[float]:
    """Cluster step currents (all corners, repeated steps) into the map's current levels.

    Sorted values start a new level where the gap to the previous one exceeds ``tolerance``;
    each level is the mean of its members.
    """
    values = sorted(float(c) for c in currents)
    if not values:
        return []
    groups: list[list[float]] = [[values[0]]]
    for c in values[1:]:
        if c - groups[-1][-1] > tolerance:
            groups.append([c])
        else:
            groups[-1].append(c)
    return [float(np.mean(g)) for g in groups]


def nearest_level(current: float, levels: Sequence[float]) -> int:
    """Index of the level closest to ``current``."""
    return int(np.argmin(np.abs(np.asarray(levels) - current)))
