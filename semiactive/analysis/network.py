"""Composable mechanical networks: springs, dampers, inerters in series and parallel (Eq 2.18).

A network's *admittance* ``Y(s) = F(s) / v(s)`` (force over relative velocity, Table 2.3) is what
the quarter car of Eq 2.19-2.23 needs. Elements combine like electrical admittances::

    Y1 = spring(kp) | damper(dp)                      # parallel: Y = Y_a + Y_b   (Eq 2.18a)
    Y4 = spring(kp) | (spring(k2) + (inerter(bp) | damper(dp)))   # series: 1/Y = 1/Y_a + 1/Y_b

``|`` is "in parallel with", ``+`` is "in series with". Electrical shunts use the force-current
analogy of Table 2.2 (current ~ force, voltage ~ velocity): a resistor R has admittance 1/R
(a damper), a capacitor C has Cs (an inerter), an inductor L has 1/(Ls) (a spring), so the same
type describes the shunt impedance ``Z(s) = 1 / Y_shunt(s)`` of Eq 3.28-3.30.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

ComplexArray = npt.NDArray[np.complex128]


class Network:
    """Anything with an admittance ``Y(s)`` [N s/m] (base of every element and composition)."""

    def admittance(self, s: ComplexArray) -> ComplexArray:
        """``Y(s) = F/v`` at the Laplace points ``s`` [1/s]."""
        raise NotImplementedError

    def __or__(self, other: Network) -> Network:
        return Parallel((self, other))

    def __add__(self, other: Network) -> Network:
        return Series((self, other))

    def describe(self) -> str:
        """Short formula of the network, e.g. ``k(4e+04) | d(1080)``."""
        raise NotImplementedError


@dataclass(frozen=True)
class Spring(Network):
    """Spring of stiffness ``k`` [N/m]: ``Y = k/s`` (Table 2.3)."""

    k: float

    def admittance(self, s: ComplexArray) -> ComplexArray:
        return np.asarray(self.k / s, dtype=np.complex128)

    def describe(self) -> str:
        return f"k({self.k:.4g})"


@dataclass(frozen=True)
class Damper(Network):
    """Viscous damper ``d`` [N s/m]: ``Y = d`` (Table 2.3)."""

    d: float

    def admittance(self, s: ComplexArray) -> ComplexArray:
        return np.full_like(s, self.d, dtype=np.complex128)

    def describe(self) -> str:
        return f"d({self.d:.4g})"


@dataclass(frozen=True)
class Inerter(Network):
    """Inerter of inertance ``b`` [kg]: ``Y = b s`` (Table 2.3, Eq 2.17)."""

    b: float

    def admittance(self, s: ComplexArray) -> ComplexArray:
        return np.asarray(self.b * s, dtype=np.complex128)

    def describe(self) -> str:
        return f"b({self.b:.4g})"


@dataclass(frozen=True)
class Parallel(Network):
    """Elements sharing the same relative velocity: admittances add (Eq 2.18a)."""

    parts: tuple[Network, ...]

    def admittance(self, s: ComplexArray) -> ComplexArray:
        total = np.zeros_like(s, dtype=np.complex128)
        for part in self.parts:
            total = total + part.admittance(s)
        return total

    def __or__(self, other: Network) -> Network:
        return Parallel((*self.parts, other))

    def describe(self) -> str:
        return "(" + " | ".join(p.describe() for p in self.parts) + ")"


@dataclass(frozen=True)
class Series(Network):
    """Elements carrying the same force: reciprocal admittances add (Eq 2.18b).

    Every part needs a finite, non-zero admittance on the evaluated ``s`` (give a rigid link or
    an open circuit as a very large or very small parameter instead).
    """

    parts: tuple[Network, ...]

    def admittance(self, s: ComplexArray) -> ComplexArray:
        inverse = np.zeros_like(s, dtype=np.complex128)
        for part in self.parts:
            inverse = inverse + 1.0 / part.admittance(s)
        return np.asarray(1.0 / inverse, dtype=np.complex128)

    def __add__(self, other: Network) -> Network:
        return Series((*self.parts, other))

    def describe(self) -> str:
        return "(" + " + ".join(p.describe() for p in self.parts) + ")"


def parallel(parts: Iterable[Network]) -> Network:
    """All ``parts`` in parallel (Eq 2.18a)."""
    return Parallel(tuple(parts))


def series(parts: Iterable[Network]) -> Network:
    """All ``parts`` in series (Eq 2.18b)."""
    return Series(tuple(parts))


def resistor(ohm: float) -> Network:
    """Electrical resistor R [ohm] as a network element (admittance 1/R, Table 2.2)."""
    return Damper(1.0 / ohm)


def capacitor(farad: float) -> Network:
    """Electrical capacitor C [F] as a network element (admittance C s, Table 2.2)."""
    return Inerter(farad)


def inductor(henry: float) -> Network:
    """Electrical inductor L [H] as a network element (admittance 1/(L s), Table 2.2)."""
    return Spring(1.0 / henry)


@dataclass(frozen=True)
class MotorScrew:
    """Rotary motor and ball screw constants (thesis Table 3.3 by default)."""

    rotor_inertia: float = 1.515e-4  # Jm [kg m^2], including the screw
    torque_constant: float = 0.214  # Ki [N m/A]
    back_emf_constant: float = 0.214  # Ke [V s/rad]
    inductance: float = 4.58e-4  # Le [H]
    resistance: float = 1.06  # Re [ohm]
    viscous_damping: float = 1.012e-4  # dm [N m s/rad]
    lead: float = 0.02  # l [m/rev]

    @property
    def ratio_sq(self) -> float:
        """``(2 pi / l)^2`` [rad^2/m^2]: rotary quantities seen at the strut (Eq 3.28)."""
        return (2.0 * math.pi / self.lead) ** 2


THESIS_MOTOR = MotorScrew()


@dataclass(frozen=True)
class ShuntedMotor(Network):
    """Motor and screw with a shunt network across the terminals (the strut part of Eq 3.28).

    ``Y = (2 pi/l)^2 (Jm s + dm + Ki Ke / (Re + Le s + Z(s)))`` with ``Z = 1/Y_shunt`` of the
    electrical ``shunt`` network; the parallel main spring kp is added by the caller.
    """

    shunt: Network
    motor: MotorScrew = THESIS_MOTOR

    def admittance(self, s: ComplexArray) -> ComplexArray:
        m = self.motor
        z_shunt = 1.0 / self.shunt.admittance(s)
        electrical = (
            m.torque_constant * m.back_emf_constant / (m.resistance + m.inductance * s + z_shunt)
        )
        y = m.ratio_sq * (m.rotor_inertia * s + m.viscous_damping + electrical)
        return np.asarray(y, dtype=np.complex128)

    def describe(self) -> str:
        return f"motor[Z = 1/{self.shunt.describe()}]"
