"""State estimator of thesis section 4.3 (Fig 4.5) and the corner kinematics of Eq 5.1.

Inputs per corner and control cycle: the sprung-mass vertical acceleration at the corner
``zs''`` (gravity removed, [m/s^2]) and the suspension travel ``zs - zu`` measured from the static
equilibrium ([m], + = extension). Outputs (:class:`CornerState`) are the quantities the
controllers of section 2.7 / 4.4 need.

Branches (filters in :mod:`semiactive.control.filters`, second-order Butterworth, Tustin):

* sprung velocity ``zs'``: high-pass at ``highpass_hz`` then integrate, one section ``HP(s)/s``;
* rattle velocity and acceleration: low-pass at ``lowpass_hz`` then differentiate once/twice,
  sections ``s LP(s)`` and ``s^2 LP(s)`` sharing their states;
* the sprung acceleration entering the unsprung acceleration and the tire force goes through the
  same ``LP(s)`` as the travel, so that ``zu'' = LP(zs'') - s^2 LP(travel)`` and
  ``Ftire = ms LP(zs'') + mu zu''`` (Eq 4.4) are the exact low-passed tire force instead of a
  sum of two signals with different lags (which at wheel hop, ~11 Hz, would leave a large error);
* ``zu' = zs' - rattle_velocity`` (section 4.3).

``CornerState.sprung_accel`` itself is the unfiltered input.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple, Protocol

from semiactive.config import CornerConfig, EstimatorConfig
from semiactive.control.filters import (
    Biquad1,
    LowpassDerivatives,
    highpass_integrator_biquad,
)


@dataclass(slots=True)
class CornerState:
    """Estimator outputs for one corner, SI units, thesis signs (docs/architecture.md)."""

    sprung_accel: float
    """zs'' at the corner as measured [m/s^2]."""
    travel: float
    """zs - zu [m], + = extension."""
    sprung_velocity: float
    """zs' [m/s]: high-pass (~0.5 Hz) then integrate (Fig 4.5)."""
    rattle_velocity: float
    """d/dt(zs - zu) [m/s]: low-pass (~30 Hz) then differentiate."""
    rattle_accel: float
    """d2/dt2(zs - zu) [m/s^2]."""
    unsprung_velocity: float
    """zu' = zs' - rattle_velocity [m/s]."""
    unsprung_accel: float
    """zu'' = zs'' - rattle_accel [m/s^2] (zs'' low-passed like the travel)."""
    tire_force: float
    """Dynamic tire force ms zs'' + mu zu'' [N] (Eq 4.3/4.4), + = extra compression."""


class CornerEstimator:
    """Fig 4.5 estimator for one corner: ``update(zs'', zs - zu) -> CornerState``.

    The first sample after construction or :meth:`reset` primes every filter as if that input
    had been constant forever, so a non-zero start value causes no derivative spike.

    The three filters (travel ``LP``/``s LP``/``s^2 LP``, sprung acceleration ``LP``, both with
    the same poles, and ``HP/s``) run fused in :meth:`update` on local floats; their states
    are one tuple ``(w1, w2)`` travel, ``(w1, w2)`` acceleration, ``(s1, s2)`` high-pass, and
    the coefficients another (this runs 4x per control cycle).
    """

    __slots__ = (
        "_coef",
        "_coef_by_gap",
        "_hp",
        "_last",
        "_lp",
        "_max_gap",
        "_since",
        "_state",
        "dt",
        "estimator",
        "ms",
        "mu",
    )

    def __init__(self, corner: CornerConfig, estimator: EstimatorConfig, dt: float) -> None:
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0 (got {dt})")
        self.dt = float(dt)
        self.estimator = estimator
        self.ms = float(corner.sprung_mass)
        self.mu = float(corner.unsprung_mass)
        self._lp = LowpassDerivatives(estimator.lowpass_hz, dt)
        self._hp = Biquad1(highpass_integrator_biquad(estimator.highpass_hz, dt))
        self._coef = self._coefficients(1)
        self._coef_by_gap: dict[int, tuple[float, ...]] = {1: self._coef}
        self._max_gap = max_sample_gap(estimator.lowpass_hz, self.dt)
        self._state: tuple[float, float, float, float, float, float] | None = None
        self._since = 0
        self._last: CornerState | None = None

    def _coefficients(self, gap: int) -> tuple[float, ...]:
        """The filters designed for a sample interval of ``gap`` cycles."""
        lp = LowpassDerivatives(self.estimator.lowpass_hz, gap * self.dt)
        hp = Biquad1(highpass_integrator_biquad(self.estimator.highpass_hz, gap * self.dt))
        return (
            lp.a1, lp.a2, lp.g0, lp.g1, lp.g2, hp.b0, hp.b1, hp.b2, hp.a1, hp.a2, self.ms, self.mu
        )  # fmt: skip

    def reset(self) -> None:
        """Forget all filter states (next sample primes them again)."""
        self._state = None
        self._since = 0
        self._last = None

    def _rest_state(
        self, sprung_accel: float, travel: float
    ) -> tuple[float, float, float, float, float, float]:
        """The filter states of inputs constant forever (priming)."""
        wt = self._lp.rest_state(travel)
        wa = self._lp.rest_state(sprung_accel)
        s1, s2 = self._hp.rest_state(sprung_accel)
        return wt, wt, wa, wa, s1, s2

    def update(self, sprung_accel: float, travel: float, fresh: bool = True) -> CornerState:
        """One cycle: sprung acceleration [m/s^2] and travel [m] in, estimated state out.

        ``fresh`` False: no new sample arrived this cycle (a slower sensor, a lost frame): the
        last estimate is held, and the next fresh sample runs the filters designed for the
        actual interval (so a 200 Hz staircase is not differentiated as steps at 1 kHz)."""
        last = self._last
        if not fresh and last is not None:
            self._since += 1
            return last
        gap = self._since + 1
        self._since = 0
        coef = self._coef
        if gap > 1:
            gap = min(gap, self._max_gap)
            coef = self._coef_by_gap.get(gap) or self._coef_by_gap.setdefault(
                gap, self._coefficients(gap)
            )
        state = self._state
        if state is None:
            state = self._rest_state(sprung_accel, travel)
        wt1, wt2, wa1, wa2, s1, s2 = state
        a1, a2, g0, g1, g2, b0, b1, b2, c1, c2, ms, mu = coef
        # travel: LP, s LP, s^2 LP (direct form II, shared states)
        wt = travel - a1 * wt1 - a2 * wt2
        rattle_velocity = g1 * (wt - wt2)
        rattle_accel = g2 * (wt - 2.0 * wt1 + wt2)
        # sprung acceleration: the same LP
        wa = sprung_accel - a1 * wa1 - a2 * wa2
        accel_lp = g0 * (wa + 2.0 * wa1 + wa2)
        # sprung velocity: HP(s)/s (transposed direct form II)
        sprung_velocity = b0 * sprung_accel + s1
        self._state = (
            wt,
            wt1,
            wa,
            wa1,
            b1 * sprung_accel - c1 * sprung_velocity + s2,
            b2 * sprung_accel - c2 * sprung_velocity,
        )
        unsprung_accel = accel_lp - rattle_accel
        out = CornerState(
            sprung_accel,
            travel,
            sprung_velocity,
            rattle_velocity,
            rattle_accel,
            sprung_velocity - rattle_velocity,
            unsprung_accel,
            ms * accel_lp + mu * unsprung_accel,
        )
        self._last = out
        return out


def max_sample_gap(cutoff_hz: float, dt: float) -> int:
    """Longest sample interval [cycles] the ``cutoff_hz`` filters are designed for: the
    low-pass corner stays below 0.4 of the Nyquist frequency (longer gaps use this design)."""
    return max(1, int(0.2 / (cutoff_hz * dt)))


class CornerPosition(Protocol):
    """Anything with the corner position of :class:`CornerConfig` (x forward, y left) [m]."""

    @property
    def x(self) -> float: ...
    @property
    def y(self) -> float: ...


def corner_accelerations(
    heave_accel: float,
    roll_accel: float,
    pitch_accel: float,
    corners: Sequence[CornerPosition],
) -> list[float]:
    """Vertical sprung acceleration at each corner from the CoG motion (Eq 5.1).

    ISO 8855 frame of docs/architecture.md (x forward, y left, z up, roll phi about +x, pitch
    theta about +y), small angles: ``z_i'' = z'' + y_i phi'' - x_i theta''``. The thesis writes the
    same relation in its SAE-like frame as ``zs_LF'' = zs_CoG'' - X_F beta'' - Y_L alpha''``.
    Units: m/s^2 and rad/s^2 in, m/s^2 out, in the order of ``corners``.
    """
    return [heave_accel + c.y * roll_accel - c.x * pitch_accel for c in corners]


class Position(NamedTuple):
    """A plain (x, y) corner position [m]: cheaper to read per cycle than the config model."""

    x: float
    y: float


class BodyRateDifferentiator:
    """Roll and pitch angular acceleration [rad/s^2] from IMU rates [rad/s].

    A filtered derivative ``s LP(s)`` with the estimator's low-pass (default 30 Hz, 2nd-order
    Butterworth, Tustin), the same section that turns travel into rattle velocity, so the
    corner accelerations of Eq 5.1 carry the same lag in their rotational part as the rattle
    signals. The first sample primes the filter (no start-up spike).
    """

    __slots__ = ("_by_gap", "_cutoff", "_dt", "_last", "_lp", "_max_gap", "_since", "_state")

    def __init__(self, cutoff_hz: float, dt: float) -> None:
        self._lp = LowpassDerivatives(cutoff_hz, dt)
        self._cutoff, self._dt = float(cutoff_hz), float(dt)
        self._by_gap: dict[int, LowpassDerivatives] = {1: self._lp}
        self._max_gap = max_sample_gap(cutoff_hz, dt)
        self._state: tuple[float, float, float, float] | None = None
        self._since = 0
        self._last = (0.0, 0.0)

    def reset(self) -> None:
        self._state = None
        self._since = 0

    def update(
        self, roll_rate: float, pitch_rate: float, fresh: bool = True
    ) -> tuple[float, float]:
        """Rates in, (roll_accel, pitch_accel) out; ``fresh`` False holds the last output
        and the next fresh sample is differentiated over the actual interval."""
        if not fresh and self._state is not None:
            self._since += 1
            return self._last
        gap = min(self._since + 1, self._max_gap)
        self._since = 0
        lp = self._lp
        if gap > 1:
            lp = self._by_gap.get(gap) or self._by_gap.setdefault(
                gap, LowpassDerivatives(self._cutoff, gap * self._dt)
            )
        state = self._state
        if state is None:
            r = lp.rest_state(roll_rate)
            p = lp.rest_state(pitch_rate)
            state = (r, r, p, p)
        r1, r2, p1, p2 = state
        a1, a2 = lp.a1, lp.a2
        wr = roll_rate - a1 * r1 - a2 * r2
        wp = pitch_rate - a1 * p1 - a2 * p2
        self._state = (wr, r1, wp, p1)
        g1 = lp.g1
        out = (g1 * (wr - r2), g1 * (wp - p2))
        self._last = out
        return out
