"""Quarter car with a general strut admittance Y(s) and its road input (thesis section 2.5, 3.1).

Equations of motion (Eq 2.19, 2.20, with the strut force ``Y(s) s (zs - zu)``)::

    ms s^2 zs = -Y(s) s (zs - zu)
    mu s^2 zu =  Y(s) s (zs - zu) - kt (zu - zr)

give the transfer functions of Eq 2.21-2.23 from road height zr.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from semiactive.errors import UserError
from semiactive.standards import iso8608

ComplexArray = npt.NDArray[np.complex128]
FloatArray = npt.NDArray[np.float64]


def _require_positive(name: str, value: float, unit: str) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0.0):
        raise UserError(f"{name} must be a positive number of {unit}, got {value!r}")


@dataclass(frozen=True)
class QuarterCar:
    """Masses and tire of one corner (defaults: thesis Table 3.1)."""

    sprung_mass: float = 400.0  # ms [kg]
    unsprung_mass: float = 40.0  # mu [kg]
    tire_stiffness: float = 180_000.0  # kt [N/m]

    def __post_init__(self) -> None:
        _require_positive("sprung mass", self.sprung_mass, "kg")
        _require_positive("unsprung mass", self.unsprung_mass, "kg")
        _require_positive("tire stiffness", self.tire_stiffness, "N/m")

    def _denominator(self, s: ComplexArray, y: ComplexArray) -> ComplexArray:
        ms, mu, kt = self.sprung_mass, self.unsprung_mass, self.tire_stiffness
        return np.asarray(ms * mu * s**3 + (ms + mu) * s**2 * y + kt * ms * s + kt * y)

    def h_sprung(self, s: ComplexArray, y: ComplexArray) -> ComplexArray:
        """``zs/zr`` (Eq 2.21) for strut admittance ``y = Y(s)``."""
        return np.asarray(self.tire_stiffness * y / self._denominator(s, y))

    def h_tire(self, s: ComplexArray, y: ComplexArray) -> ComplexArray:
        """``(zu - zr)/zr`` (Eq 2.22); the dynamic tire force is ``-kt`` times it times zr."""
        ms, mu = self.sprung_mass, self.unsprung_mass
        return np.asarray(-(s**2) * (ms * mu * s + (ms + mu) * y) / self._denominator(s, y))

    def h_susp(self, s: ComplexArray, y: ComplexArray) -> ComplexArray:
        """``(zs - zu)/zr`` suspension travel (Eq 2.23)."""
        ms, kt = self.sprung_mass, self.tire_stiffness
        return np.asarray(-ms * kt * s / self._denominator(s, y))


@dataclass(frozen=True)
class Road:
    """A two-slope ISO 8608 road driven at constant speed (Eq 2.24-2.26; Table 3.1 defaults)."""

    speed: float = 25.0  # V [m/s]
    gd0: float = 16e-6  # Sg(Omega0) at Omega0 = 1/(2 pi) cycles/m [m^3] (class B)

    def __post_init__(self) -> None:
        _require_positive("speed", self.speed, "m/s")
        _require_positive("road roughness Sg(Omega0)", self.gd0, "m^3")

    @classmethod
    def of_class(cls, road_class: str, speed: float = 25.0) -> Road:
        """Road of ISO 8608 class A-H (thesis Table 2.4 geometric mean)."""
        return cls(speed=speed, gd0=iso8608.road_class_gd0(road_class))

    @property
    def break_hz(self) -> float:
        """Temporal frequency of the slope change, ``f0 = V/(2 pi)`` [Hz] (Eq 2.26)."""
        return self.speed * iso8608.THESIS_N0

    def psd(self, f_hz: FloatArray) -> FloatArray:
        """Road height PSD Sg(f) [m^2/Hz] at temporal frequencies ``f_hz`` (Eq 2.26)."""
        return np.asarray(
            iso8608.two_slope_temporal_psd(np.asarray(f_hz, dtype=np.float64), self.speed, self.gd0)
        )
