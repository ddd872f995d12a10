"""The strut designs of thesis chapter 3 as parametrised networks (Eq 3.18-3.22, 3.28-3.30).

Each :class:`StrutDesign` names its free parameters, their physical bounds (the search space of
the optimiser, in log space) and builds the strut network, main spring ``kp`` included, from
parameter values. Adding a design is one entry in :data:`STRUTS`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from semiactive.analysis.network import (
    THESIS_MOTOR,
    Damper,
    Inerter,
    MotorScrew,
    Network,
    ShuntedMotor,
    Spring,
    capacitor,
    resistor,
)
from semiactive.errors import UserError

Values = Sequence[float] | npt.NDArray[np.float64]
"""Parameter values in SI units, in a design's parameter order."""


@dataclass(frozen=True)
class Parameter:
    """One free parameter of a strut: name, unit and the box the optimiser searches."""

    name: str
    unit: str
    lower: float
    upper: float
    description: str


DP = Parameter("dp", "N s/m", 10.0, 1e5, "damping")
BP = Parameter("bp", "kg", 1e-3, 1e5, "inertance")
K2 = Parameter("k2", "N/m", 1e3, 1e10, "second spring stiffness")
R = Parameter("R", "ohm", 1e-3, 1e4, "shunt resistance")
C = Parameter("C", "F", 1e-7, 1e2, "shunt capacitance")


@dataclass(frozen=True)
class StrutDesign:
    """A strut layout with free parameters; ``build(kp, values)`` gives its network."""

    name: str
    equation: str
    parameters: tuple[Parameter, ...]
    _build: Callable[[float, Values], Network]
    summary: str

    def build(self, kp: float, values: Values) -> Network:
        """Network of this strut with main spring ``kp`` [N/m] and parameter ``values`` (SI)."""
        if len(values) != len(self.parameters):
            raise ValueError(f"{self.name} takes {len(self.parameters)} parameters")
        return self._build(kp, values)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Names of the free parameters, in the order ``build`` takes them."""
        return tuple(p.name for p in self.parameters)


def _y1(kp: float, v: Values) -> Network:
    return Spring(kp) | Damper(v[0])


def _y2(kp: float, v: Values) -> Network:
    return Spring(kp) | Damper(v[0]) | Inerter(v[1])


def _y3(kp: float, v: Values) -> Network:
    return Spring(kp) | (Damper(v[0]) + Inerter(v[1]))


def _y4(kp: float, v: Values) -> Network:
    return Spring(kp) | (Spring(v[2]) + (Inerter(v[1]) | Damper(v[0])))


def _y5(kp: float, v: Values) -> Network:
    return Spring(kp) | (Spring(v[2]) + Damper(v[0]) + Inerter(v[1]))


def _mechatronic(
    shunt: Callable[[float, float], Network], motor: MotorScrew = THESIS_MOTOR
) -> Callable[[float, Values], Network]:
    def build(kp: float, v: Values) -> Network:
        return Spring(kp) | ShuntedMotor(shunt(v[0], v[1]), motor)

    return build


STRUTS: dict[str, StrutDesign] = {
    d.name: d
    for d in (
        StrutDesign("Y1", "Eq 3.18", (DP,), _y1, "spring | damper"),
        StrutDesign("Y2", "Eq 3.19", (DP, BP), _y2, "spring | damper | inerter"),
        StrutDesign("Y3", "Eq 3.20", (DP, BP), _y3, "spring | (damper + inerter)"),
        StrutDesign("Y4", "Eq 3.21", (DP, BP, K2), _y4, "spring | (k2 + (inerter | damper))"),
        StrutDesign("Y5", "Eq 3.22", (DP, BP, K2), _y5, "spring | (k2 + damper + inerter)"),
        StrutDesign(
            "YS1",
            "Eq 3.28, 3.29",
            (R, C),
            _mechatronic(lambda r, c: resistor(r) | capacitor(c)),
            "spring | motor+screw shunted by R | C",
        ),
        StrutDesign(
            "YS2",
            "Eq 3.28, 3.30",
            (R, C),
            _mechatronic(lambda r, c: resistor(r) + capacitor(c)),
            "spring | motor+screw shunted by R + C",
        ),
    )
}


def strut(name: str) -> StrutDesign:
    """The design called ``name`` (case-insensitive), or a :class:`UserError` listing them."""
    key = name.strip().upper()
    if key not in STRUTS:
        raise UserError(f"unknown strut {name!r}: expected one of {', '.join(STRUTS)}")
    return STRUTS[key]
