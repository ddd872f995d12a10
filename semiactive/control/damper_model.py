"""Analytic MR damper: the "true" plant of the simulator and the source of the default map.

A smooth Bingham-like characteristic shaped after thesis Fig 5.4/5.5 (section 5.3)::

    Fd(v, i) = -k(v) * (Fy(i) * tanh(v / v0) + c(i) * v)         [N], thesis sign
    Fy(i)    = yield_force_0 + yield_force_span * g(i)
    g(i)     = (1 - exp(-(i / i_sat)^p)) / (1 - exp(-(i_ref / i_sat)^p))
               (i_sat = saturation_current, i_ref = reference_current, p = saturation_exponent)
    c(i)     = viscous_0 + viscous_span * i / reference_current
    k(v)     = 1 - (1 - compression_ratio) * (1 - tanh(v / v0)) / 2

``v`` is the rattle velocity d/dt(zs - zu) [m/s] (+ = extension/rebound) and ``i`` the coil
current [A]. The force opposes the velocity (``Fd * v <= 0``, zero at ``v = 0``), is strictly
increasing in ``|Fd|`` with current (``Fy`` and ``c`` both rise), has a higher force/velocity
ratio at low speed (the tanh "yield"), and is weaker in compression (``v < 0``) than in rebound by
``compression_ratio``.

``g`` is S-shaped for ``p > 1``: the yield stress of an MR fluid grows faster than linearly with
the field at low field and saturates with the magnetic circuit, which is how the thesis's damper
behaves: at 1 m/s about 1 kN at 1.26 A and 3 kN at 3.36 A (Fig 5.4), curves at 2.52, 3.36 and
4.2 A bunched (Fig 5.5). The defaults (``p = 4``, ``i_sat = 1.6 A``) give at 1 m/s rebound
0.37, 1.22, 2.06, 2.53, 2.79, 2.93 and 3.07 kN at 0, 1.26, 1.68, 2, 2.52, 3.36 and 4.2 A: the
2 A "passive" setting of section 5.4 is a firm one (91 % of the yield span). The first default
(``p = 1``, ``i_sat = 3 A``: 1.49 kN at 1.26 A, 2 A at 65 % of the span) put 2 A next to the
tire-force optimum of the Table 4.1 quarter car, so no semi-active law could show the Table 5.1
margins against it; docs/control.md has the measurements.

``python -m semiactive.damper_file`` regenerates ``semiactive/data/default_damper.yaml`` from this
model (see :func:`semiactive.damper_file.default_damper_yaml`); a unit test checks the shipped
file equals that output.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from semiactive.control.damper_map import DamperMap

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class MRDamperParameters:
    """Parameters of :class:`MRDamperCharacteristic` (SI units)."""

    yield_force_0: float = 120.0
    """Yield-like force at 0 A [N]."""
    yield_force_span: float = 2000.0
    """Extra yield force at ``reference_current`` [N]."""
    saturation_current: float = 1.6
    """Current scale of the magnetic saturation of the yield force [A]."""
    saturation_exponent: float = 4.0
    """Shape ``p`` of the yield force's current dependence (1 = saturating from 0 A, > 1 = S)."""
    reference_current: float = 4.2
    """Current at which the yield span is reached (the amplifier limit) [A]."""
    viscous_0: float = 250.0
    """Viscous coefficient at 0 A [N s/m]."""
    viscous_span: float = 700.0
    """Extra viscous coefficient at ``reference_current`` [N s/m]."""
    v0: float = 0.08
    """Velocity scale of the tanh yield transition [m/s]."""
    compression_ratio: float = 0.85
    """Compression (v < 0) force relative to rebound at the same |v| (0 < r <= 1)."""

    def __post_init__(self) -> None:
        for name in ("saturation_current", "saturation_exponent", "reference_current", "v0"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be > 0")
        for name in ("yield_force_0", "yield_force_span", "viscous_0", "viscous_span"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"{name} must be >= 0")
        if self.yield_force_span + self.viscous_span <= 0.0:
            raise ValueError("the force must depend on the current (a span must be > 0)")
        if not 0.0 < self.compression_ratio <= 1.0:
            raise ValueError("compression_ratio must be in (0, 1]")


class MRDamperCharacteristic:
    """``Fd(rattle_velocity, current)`` of the analytic MR damper (thesis sign, see module doc).

    Currents below 0 are treated as 0 (the coil cannot be driven negative by the amplifier).
    """

    __slots__ = (
        "_c0",
        "_comp",
        "_cs",
        "_fy0",
        "_fys",
        "_isat",
        "_norm",
        "_pow",
        "_v0",
        "params",
    )

    def __init__(self, params: MRDamperParameters | None = None) -> None:
        p = params or MRDamperParameters()
        self.params = p
        self._fy0 = p.yield_force_0
        self._fys = p.yield_force_span
        self._isat = p.saturation_current
        self._pow = p.saturation_exponent
        self._norm = 1.0 / (
            1.0 - math.exp(-((p.reference_current / p.saturation_current) ** p.saturation_exponent))
        )
        self._c0 = p.viscous_0
        self._cs = p.viscous_span / p.reference_current
        self._v0 = p.v0
        self._comp = 0.5 * (1.0 - p.compression_ratio)

    def force(self, rattle_velocity: float, current: float) -> float:
        """Damper force [N] on the sprung mass at ``rattle_velocity`` [m/s] and ``current`` [A]."""
        i = current if current > 0.0 else 0.0
        t = math.tanh(rattle_velocity / self._v0)
        fy = self._fy0 + self._fys * (1.0 - math.exp(-((i / self._isat) ** self._pow))) * self._norm
        c = self._c0 + self._cs * i
        k = 1.0 - self._comp * (1.0 - t)
        return -k * (fy * t + c * rattle_velocity)

    def force_array(self, rattle_velocity: npt.ArrayLike, current: npt.ArrayLike) -> FloatArray:
        """Vectorised :meth:`force` (numpy broadcasting of velocity and current arrays)."""
        v = np.asarray(rattle_velocity, dtype=float)
        i = np.maximum(np.asarray(current, dtype=float), 0.0)
        t = np.tanh(v / self._v0)
        fy = self._fy0 + self._fys * (1.0 - np.exp(-((i / self._isat) ** self._pow))) * self._norm
        c = self._c0 + self._cs * i
        k = 1.0 - self._comp * (1.0 - t)
        return np.asarray(-k * (fy * t + c * v), dtype=float)


def default_velocity_grid() -> list[float]:
    """Velocity grid of the default map [m/s]: 0.01 m/s steps to 0.2, then 0.05 to 1.5.

    Fine near zero where the tanh yield bends the curve, 93 points in all, symmetric, with 0.
    """
    inner = [round(0.01 * k, 10) for k in range(1, 21)]
    outer = [round(0.2 + 0.05 * k, 10) for k in range(1, 27)]
    pos = inner + outer
    return [-v for v in reversed(pos)] + [0.0] + pos


def default_current_grid(i_max: float = 4.2, steps: int = 40) -> list[float]:
    """Current grid of the default map [A]: 0 to ``i_max`` in ``steps`` equal steps (0.105 A).

    Fine enough that bilinear interpolation stays within 1.5 % (or 5 N) of the model where the
    S-shaped current dependence bends most (0.5-2 A)."""
    return [round(i_max * k / steps, 10) for k in range(steps + 1)]


def map_from_model(
    model: MRDamperCharacteristic,
    velocity_grid: Sequence[float],
    current_grid: Sequence[float],
    *,
    decimals: int = 3,
) -> DamperMap:
    """Tabulate ``model`` on the grids; forces rounded to ``decimals`` (what the file stores)."""
    v = np.asarray(velocity_grid, dtype=float)
    i = np.asarray(current_grid, dtype=float)
    table = np.round(model.force_array(v[None, :], i[:, None]), decimals) + 0.0  # no -0.0
    table[:, v == 0.0] = 0.0
    return DamperMap(v, i, table, source="MRDamperCharacteristic")
