"""ISO 8608 road roughness: displacement PSD of road classes A-H (thesis section 2.6.1).

The thesis (after Wong) writes the spatial PSD of the road height as two straight lines on a
log-log scale (Eq 2.24)::

    Gd(n) = Gd(n0) * (n / n0) ** -2.0    for n <= n0
    Gd(n) = Gd(n0) * (n / n0) ** -1.5    for n >  n0

with the reference spatial frequency ``n0 = 1/(2 pi)`` cycles/m (1 rad/m) and Gd(n0) from the
class table (Table 2.4, geometric means). Travelling at speed V the temporal PSD is
``Gd(f) = Gd(n = f/V) / V`` (Eq 2.25, 2.26).

ISO 8608 itself tabulates Gd(n0) at ``n0 = 0.1`` cycles/m with a single slope w = 2. Both
references describe the same road on the -2 branch; :func:`road_class_gd0` converts the Table 2.4
value to any reference below the break (``Gd(0.1) = Gd(1/2pi) * (0.1 * 2 pi) ** -2``), so a
caller may use either convention as long as it passes the same ``n0`` to every function here.
The defaults are the thesis's: Table 2.4 at ``THESIS_N0``.

Units: n in cycles/m, Gd(n) in m^2/(cycles/m) = m^3, f in Hz, Gd(f) in m^2/Hz, V in m/s.
All functions are pure and accept floats or numpy arrays (returning the same shape).
"""

from __future__ import annotations

import math
from typing import TypeVar, cast

import numpy as np
import numpy.typing as npt

from semiactive.errors import UserError

THESIS_N0 = 1.0 / (2.0 * math.pi)
"""Reference (and break) spatial frequency of thesis Eq 2.24 / Table 2.4 [cycles/m]."""

ISO_N0 = 0.1
"""Reference spatial frequency of ISO 8608's own table [cycles/m]."""

ROAD_CLASSES: tuple[str, ...] = ("A", "B", "C", "D", "E", "F", "G", "H")

# Thesis Table 2.4, geometric means of Gd(n0) at n0 = 1/(2 pi) cycles/m, in 1e-6 m^3.
_TABLE_2_4_GEOMETRIC_MEAN_1E6: dict[str, float] = {
    "A": 4.0,
    "B": 16.0,
    "C": 64.0,
    "D": 256.0,
    "E": 1024.0,
    "F": 4096.0,
    "G": 16384.0,
    "H": 65536.0,
}

LOW_SLOPE = 2.0
"""Waviness w below the break (Eq 2.24, ISO 8608's single w)."""
HIGH_SLOPE = 1.5
"""Waviness above the break (Eq 2.24)."""

ArrayOrFloat = TypeVar("ArrayOrFloat", float, npt.NDArray[np.float64])


class RoadClassError(UserError):
    """An unknown ISO 8608 road class letter."""


def road_class_gd0(cls: str, n0: float = THESIS_N0) -> float:
    """Gd(n0) [m^3] of road class ``cls`` (A-H, thesis Table 2.4 geometric mean).

    Table 2.4 is given at ``THESIS_N0``; another reference ``n0 <= THESIS_N0`` (e.g.
    ``ISO_N0``) is reached along the -2 slope so that the PSD line is unchanged.
    """
    key = cls.strip().upper() if isinstance(cls, str) else cls
    if key not in _TABLE_2_4_GEOMETRIC_MEAN_1E6:
        raise RoadClassError(
            f"unknown ISO 8608 road class {cls!r}: expected one of {', '.join(ROAD_CLASSES)}"
        )
    if not (0.0 < n0 <= THESIS_N0 * (1.0 + 1e-12)):
        raise ValueError(f"n0 must be in (0, {THESIS_N0:.4f}] cycles/m (got {n0})")
    gd_thesis = _TABLE_2_4_GEOMETRIC_MEAN_1E6[key] * 1e-6
    return gd_thesis * (n0 / THESIS_N0) ** -LOW_SLOPE


def spatial_psd(
    n: ArrayOrFloat, gd0: float, w: float = LOW_SLOPE, n0: float = THESIS_N0
) -> ArrayOrFloat:
    """Single-slope displacement PSD ``Gd(n) = gd0 (n/n0)^-w`` [m^3] (ISO 8608 form)."""
    return _like(n, gd0 * (np.asarray(n, dtype=float) / n0) ** -w)


def two_slope_spatial_psd(
    n: ArrayOrFloat,
    gd0: float,
    n0: float = THESIS_N0,
    w_low: float = LOW_SLOPE,
    w_high: float = HIGH_SLOPE,
) -> ArrayOrFloat:
    """Eq 2.24: slope ``-w_low`` up to the break ``n0``, ``-w_high`` above it [m^3]."""
    ratio = np.asarray(n, dtype=float) / n0
    return _like(n, gd0 * np.where(ratio <= 1.0, ratio**-w_low, ratio**-w_high))


def temporal_psd(
    f: ArrayOrFloat, speed: float, gd0: float, w: float = LOW_SLOPE, n0: float = THESIS_N0
) -> ArrayOrFloat:
    """Single-slope PSD seen at speed V: ``Gd(f) = Gd(n = f/V) / V`` [m^2/Hz] (Eq 2.25)."""
    _check_speed(speed)
    return _like(f, spatial_psd(np.asarray(f, dtype=float) / speed, gd0, w, n0) / speed)


def two_slope_temporal_psd(
    f: ArrayOrFloat,
    speed: float,
    gd0: float,
    n0: float = THESIS_N0,
    w_low: float = LOW_SLOPE,
    w_high: float = HIGH_SLOPE,
) -> ArrayOrFloat:
    """Eq 2.26: the two-slope road seen at speed V [m^2/Hz], break at ``f0 = n0 V``."""
    _check_speed(speed)
    n = np.asarray(f, dtype=float) / speed
    return _like(f, two_slope_spatial_psd(n, gd0, n0, w_low, w_high) / speed)


def integrated_white_noise_gain(gd0: float, speed: float, n0: float = THESIS_N0) -> float:
    """K of Eq 2.27 (``zr = K/s w`` with unit one-sided white noise w) [m/sqrt(s)].

    Matching ``K^2/(2 pi f)^2`` to the -2 line gives ``K = 2 pi n0 sqrt(gd0 V)``, which is the
    thesis's ``sqrt(Sg(n0) V)`` for its ``n0 = 1/(2 pi)``.
    """
    _check_speed(speed)
    return 2.0 * math.pi * n0 * math.sqrt(gd0 * speed)


def spatial_white_noise_gain(gd0: float, n0: float = THESIS_N0) -> float:
    """Eq 2.27 written in distance: ``dz/dx = Ks w(x)`` gives ``Gd(n) = Ks^2/(2 pi n)^2``.

    ``Ks = 2 pi n0 sqrt(gd0)`` [sqrt(m)]; the temporal K of :func:`integrated_white_noise_gain`
    is ``Ks sqrt(V)``.
    """
    return 2.0 * math.pi * n0 * math.sqrt(gd0)


def _check_speed(speed: float) -> None:
    if not speed > 0.0:
        raise ValueError(f"speed must be > 0 m/s (got {speed})")


def _like(template: ArrayOrFloat, value: npt.ArrayLike) -> ArrayOrFloat:
    """``value`` as a float when ``template`` is a scalar, else as a float array."""
    arr = np.asarray(value, dtype=float)
    result: object = arr if isinstance(template, np.ndarray) else float(arr)
    return cast(ArrayOrFloat, result)
