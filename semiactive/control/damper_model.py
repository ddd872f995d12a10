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
ratio at low speed (the tanh "yield"), and in compression (``v < 0``) is ``compression_ratio``
of the rebound force at the same ``|v|``.

Named variants (:data:`DAMPER_VARIANTS`, :func:`damper_variant`); docs/hil_sim.md has the
derivation point by point:

* ``thesis`` (default): re-derived from section 5.3 only. At 1 m/s 0.95 kN at 1.26 A (Fig
  5.4a, force axis +-1 kN), 2.6 kN at 3.36 A (Fig 5.4b, axis +-3 kN), 3.0 kN at 4.2 A and
  1.5 m/s (Fig 5.5, axis +-3 kN), symmetric (the thesis gives no rebound/compression
  difference). Those three anchors fix ``p = 2.8``, ``i_sat = 2.0 A``: the force rises faster
  than linearly from 1.26 to 3.36 A and flattens towards 4.2 A, so the Fig 5.5 curves at
  2.52, 3.36 and 4.2 A lie within 0.45 kN of each other at 1 m/s.
* ``thesis_asym``: the same current dependence with compression at 0.85 of rebound, scaled so
  that the mean of the two sides meets the same anchors (the uncertainty the thesis leaves).
* ``thesis_hysteretic``: the ``thesis`` curve as the backbone of a stateful
  :class:`HystereticMRDamper` (force-velocity loop; its nominal map is the backbone's).
* ``first``: the project's first model (``p = 1``, ``i_sat = 3 A``, compression 0.85), kept for
  comparison; it does **not** fit the thesis ranges (1.49 kN at 1.26 A and 1 m/s, 3.55 kN at
  4.2 A and 1.5 m/s). A saturating-from-0-A (concave) current dependence cannot meet Fig 5.4a
  and 5.4b together.

The model shipped before the ``thesis`` variant (``p = 4``, ``i_sat = 1.6 A``, 2 A at 91 % of
the yield span) is not kept: it does not fit Fig 5.4a/5.5 either (1.22 kN at 1.26 A and 1 m/s,
3.55 kN at 4.2 A and 1.5 m/s in rebound).

``python -m semiactive.damper_file`` regenerates ``semiactive/data/default_damper.yaml`` (the
nominal map of :data:`DEFAULT_DAMPER_VARIANT`, see
:func:`semiactive.damper_file.default_damper_yaml`); a unit test checks the shipped file equals
that output.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise
from typing import Protocol

import numpy as np
import numpy.typing as npt

from semiactive.control.damper_map import DamperMap

FloatArray = npt.NDArray[np.float64]


class DamperCharacteristicLike(Protocol):
    """Anything with ``force(rattle_velocity [m/s], current [A]) -> Fd [N]`` (thesis sign)."""

    def force(self, rattle_velocity: float, current: float) -> float: ...


@dataclass(frozen=True, slots=True)
class MRDamperParameters:
    """Parameters of :class:`MRDamperCharacteristic` (SI units); the defaults are the ``thesis``
    variant (docs/hil_sim.md, "MR damper from thesis 5.3")."""

    yield_force_0: float = 120.0
    """Yield-like force at 0 A [N]."""
    yield_force_span: float = 1980.0
    """Extra yield force at ``reference_current`` [N]."""
    saturation_current: float = 2.0
    """Current scale of the magnetic saturation of the yield force [A]."""
    saturation_exponent: float = 2.8
    """Shape ``p`` of the yield force's current dependence (1 = saturating from 0 A, > 1 = S)."""
    reference_current: float = 4.2
    """Current at which the yield span is reached (the amplifier limit) [A]."""
    viscous_0: float = 250.0
    """Viscous coefficient at 0 A [N s/m]."""
    viscous_span: float = 350.0
    """Extra viscous coefficient at ``reference_current`` [N s/m]."""
    v0: float = 0.08
    """Velocity scale of the tanh yield transition [m/s]."""
    compression_ratio: float = 1.0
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


class HystereticMRDamper:
    """MR damper with force-velocity hysteresis; its backbone is an :class:`MRDamperCharacteristic`.

    The yield term's ``tanh(v / v0)`` becomes a state ``z`` that follows it over the relative
    displacement (a Dahl / Bouc-Wen-type, rate-independent pre-yield)::

        Fd = -k(v) (Fy(i) z + c(i) v),     dz/dx = (tanh(v / v0) - z) / x_h,  dx = |v| dt

    At a constant velocity ``z -> tanh(v / v0)`` and the force is the backbone's exactly; after
    a reversal the yield force follows the new direction only over ``x_h`` of stroke, so the
    force-velocity curve is a loop (energy dissipated per cycle > 0). It is *not* passive at
    every instant: just after a reversal the pre-yield force still has its old sign (the
    fluid's stored elastic energy), as measured MR loops do.

    Stateful: ``force(v, i)`` reads the state (the plant may call it several times per step),
    :meth:`advance` moves it once per plant step. One instance per corner.
    """

    __slots__ = ("_b", "_x_h", "z")

    def __init__(self, backbone: MRDamperCharacteristic, hysteresis_displacement: float) -> None:
        if not hysteresis_displacement > 0.0:
            raise ValueError("hysteresis_displacement must be > 0 m")
        self._b = backbone
        self._x_h = hysteresis_displacement
        self.z = 0.0  # yield state in [-1, 1]: tanh(v / v0) at steady state

    @property
    def backbone(self) -> MRDamperCharacteristic:
        return self._b

    def force(self, rattle_velocity: float, current: float) -> float:
        """Damper force [N] at ``rattle_velocity`` [m/s], ``current`` [A] and the present state."""
        b = self._b
        i = current if current > 0.0 else 0.0
        fy = b._fy0 + b._fys * (1.0 - math.exp(-((i / b._isat) ** b._pow))) * b._norm
        c = b._c0 + b._cs * i
        k = 1.0 - b._comp * (1.0 - math.tanh(rattle_velocity / b._v0))
        return -k * (fy * self.z + c * rattle_velocity)

    def advance(self, dt: float, rattle_velocity: float, current: float) -> None:
        """Move the state over a step of ``dt`` [s] at ``rattle_velocity`` [m/s] (exact for a
        constant velocity over the step, so stable at any step)."""
        target = math.tanh(rattle_velocity / self._b._v0)
        g = math.exp(-abs(rattle_velocity) * dt / self._x_h)
        self.z = target + (self.z - target) * g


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


# --- named variants ---------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class DamperVariant:
    """A named damper: the plant's true characteristic and the controller's nominal map."""

    name: str
    description: str
    params: MRDamperParameters
    fits_thesis: bool
    """Whether its backbone meets every entry of :data:`THESIS_RANGES` (a unit test checks)."""
    hysteresis_displacement: float | None = None
    """``x_h`` [m] of :class:`HystereticMRDamper`; None = no hysteresis."""

    def backbone(self) -> MRDamperCharacteristic:
        """The steady (constant-velocity) characteristic: the map's source."""
        return MRDamperCharacteristic(self.params)

    def characteristic(self) -> MRDamperCharacteristic | HystereticMRDamper:
        """A new instance of the true damper (``.force(v, i)``); a hysteretic one is stateful
        (``.advance(dt, v, i)``, called by the plants once per step)."""
        if self.hysteresis_displacement is None:
            return MRDamperCharacteristic(self.params)
        return HystereticMRDamper(self.backbone(), self.hysteresis_displacement)

    def nominal_map(self) -> DamperMap:
        """The controller's map: the backbone tabulated on the default grids (like
        ``builtin:default``, forces rounded to 0.001 N)."""
        dmap = map_from_model(self.backbone(), default_velocity_grid(), default_current_grid())
        dmap.source = f"variant:{self.name}"
        return dmap


_THESIS = MRDamperParameters()
HYSTERESIS_DISPLACEMENT = 0.001
"""x_h [m] of ``thesis_hysteretic``: the order of the pre-yield stroke of published MR-damper
loops; the thesis fits its curves through peak values and shows no loop."""
_ASYM_RATIO = 0.85
# both sides' mean equals the symmetric thesis force: rebound x 2 / (1 + r), compression x r of it
_ASYM_SCALE = 2.0 / (1.0 + _ASYM_RATIO)

DAMPER_VARIANTS: dict[str, DamperVariant] = {
    v.name: v
    for v in (
        DamperVariant(
            "thesis",
            "re-derived from thesis 5.3 (Fig 5.4/5.5): 0.95 kN at 1.26 A and 2.6 kN at 3.36 A "
            "at 1 m/s, 3.0 kN at 4.2 A and 1.5 m/s, symmetric; p = 2.8, i_sat = 2.0 A",
            _THESIS,
            True,
        ),
        DamperVariant(
            "thesis_asym",
            "the thesis variant with compression at 0.85 of rebound, mean of both sides on "
            "the same anchors (rebound 1.03 / 2.81 / 3.24 kN)",
            MRDamperParameters(
                yield_force_0=_THESIS.yield_force_0 * _ASYM_SCALE,
                yield_force_span=_THESIS.yield_force_span * _ASYM_SCALE,
                saturation_current=_THESIS.saturation_current,
                saturation_exponent=_THESIS.saturation_exponent,
                viscous_0=_THESIS.viscous_0 * _ASYM_SCALE,
                viscous_span=_THESIS.viscous_span * _ASYM_SCALE,
                v0=_THESIS.v0,
                compression_ratio=_ASYM_RATIO,
            ),
            True,
        ),
        DamperVariant(
            "first",
            "the project's first model: p = 1, i_sat = 3 A (saturating from 0 A), yield span "
            "2 kN, viscous 250-950 N s/m, compression 0.85; above Fig 5.4a/5.5 (1.49 kN at "
            "1.26 A and 1 m/s)",
            MRDamperParameters(
                yield_force_span=2000.0,
                saturation_current=3.0,
                saturation_exponent=1.0,
                viscous_span=700.0,
                compression_ratio=0.85,
            ),
            False,
        ),
        DamperVariant(
            "thesis_hysteretic",
            "the thesis variant as backbone with Dahl/Bouc-Wen-type force-velocity hysteresis: "
            "the yield force follows a reversal over 1 mm of stroke (not a thesis figure)",
            _THESIS,
            True,
            hysteresis_displacement=HYSTERESIS_DISPLACEMENT,
        ),
    )
}
DEFAULT_DAMPER_VARIANT = "thesis"


def damper_variant(name: str) -> DamperVariant:
    """The variant called ``name``; ValueError naming the known ones otherwise."""
    try:
        return DAMPER_VARIANTS[name]
    except KeyError:
        known = ", ".join(DAMPER_VARIANTS)
        raise ValueError(f"unknown damper variant {name!r} (known: {known})") from None


# --- what thesis section 5.3 says, as checkable ranges -------------------------------------


@dataclass(frozen=True, slots=True)
class ThesisRange:
    """One statement of thesis 5.3 as a force range at one current, both signs of ``v``.

    ``|Fd(+-velocity, current)| >= low`` and ``|Fd(v, current)| <= high`` for every
    ``|v| <= velocity`` (the figure's axis bounds what was measured up to that speed)."""

    source: str
    statement: str
    current: float
    """[A]"""
    velocity: float
    """[m/s]"""
    low: float
    """[N]"""
    high: float
    """[N]"""


THESIS_RANGES: tuple[ThesisRange, ...] = (
    ThesisRange(
        "Fig 5.4a",
        "1.26 A: force axis +-1000 N for velocities up to +-1 m/s (about 1 kN)",
        1.26,
        1.0,
        700.0,
        1100.0,
    ),
    ThesisRange(
        "Fig 5.4b",
        "3.36 A: force axis +-3000 N for velocities up to +-1 m/s (between 2 and 3 kN)",
        3.36,
        1.0,
        2200.0,
        3200.0,
    ),
    ThesisRange(
        "Fig 5.5",
        "4.2 A (top curve): about +-3 kN at +-1.5 m/s, the force axis +-3000 N",
        4.2,
        1.5,
        2700.0,
        3300.0,
    ),
)
FIG_5_5_CURRENTS: tuple[float, ...] = (0.0, 1.68, 2.52, 3.36, 4.2)
"""The currents of the five curves of thesis Fig 5.5 [A]."""


def thesis_misfits(damper: DamperCharacteristicLike) -> list[str]:
    """Every way ``damper`` (any ``.force(v, i)``) departs from thesis 5.3; [] if it fits.

    Checks :data:`THESIS_RANGES` and the qualitative statements: the force opposes the
    velocity; it grows with current at every speed (Fig 5.5 curves and the 1.26 A of Fig
    5.4a in order); the 0 A curve is the lowest and clearly apart (at most half the 1.68 A
    force at 1 m/s); the force/velocity ratio is higher at low speed (0.1 m/s against 1 m/s)
    for each Fig 5.5 curve.
    """
    out: list[str] = []
    speeds = [k * 0.01 for k in range(1, 151)]
    for r in THESIS_RANGES:
        for sign in (1.0, -1.0):
            lo = abs(damper.force(sign * r.velocity, r.current))
            hi = max(abs(damper.force(sign * v, r.current)) for v in speeds if v <= r.velocity)
            side = "rebound" if sign > 0 else "compression"
            if lo < r.low:
                out.append(
                    f"{r.source}: {side} {lo:.0f} N at {r.velocity:g} m/s, {r.current:g} A "
                    f"< {r.low:.0f} N ({r.statement})"
                )
            if hi > r.high:
                out.append(
                    f"{r.source}: {side} up to {hi:.0f} N at {r.current:g} A, |v| <= "
                    f"{r.velocity:g} m/s > {r.high:.0f} N ({r.statement})"
                )
    currents = sorted({*FIG_5_5_CURRENTS, 1.26})
    for v in (-1.5, -1.0, -0.3, -0.05, 0.05, 0.3, 1.0, 1.5):
        forces = [damper.force(v, i) for i in currents]
        if any(f * v >= 0.0 for f in forces):
            out.append(f"passivity: Fd * v >= 0 at {v:g} m/s")
        mags = [abs(f) for f in forces]
        if any(b <= a for a, b in pairwise(mags)):
            out.append(f"Fig 5.5: |Fd| not increasing with current at {v:g} m/s")
        if mags[0] > 0.5 * abs(damper.force(v, 1.68)) and abs(v) >= 1.0:
            out.append(f"Fig 5.5: 0 A curve not apart from 1.68 A at {v:g} m/s")
    for i in FIG_5_5_CURRENTS:
        for sign in (1.0, -1.0):
            low = abs(damper.force(sign * 0.1, i)) / 0.1
            high = abs(damper.force(sign * 1.0, i)) / 1.0
            if not low > high:
                out.append(
                    f"section 5.3: |Fd|/|v| at 0.1 m/s ({low:.0f} N s/m) not above 1 m/s "
                    f"({high:.0f} N s/m) at {i:g} A"
                )
    return out
