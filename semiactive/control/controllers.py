"""Semi-active control laws of thesis sections 2.7 and 4.4 on one corner's estimated state.

Every law returns a :class:`Demand`: either a damper force [N] (thesis sign, force on the sprung
mass) that the inverse damper map turns into a current, or a coil current [A] directly.
Force laws pass through :func:`passive_clip` (``Fd * rattle_velocity <= 0``, else 0), also the
ones that are passive by construction, so no law can ask for an active force.

=====================  =========================================================  ==========
kind                   law                                                         thesis
=====================  =========================================================  ==========
passive                constant ``passive_current``                                 sec 5.4
constant_current       constant ``constant_current``                                 -
current_schedule       steps of ``schedule``, repeating (see :class:`CurrentSchedule`)  -
skyhook                ``-d_sky zs'`` if ``zs' (zs'-zu') >= 0`` else 0             Eq 2.29
skyhook_onoff          ``-d (zs'-zu')``, d = d_max if ``zs' (zs'-zu') >= 0`` else d_min   Eq 2.30
groundhook             ``d_gnd zu'`` if ``zu' (zs'-zu') <= 0`` else 0              Eq 2.31
rakheja_sankar         ``kp (zs-zu)`` if ``(zs-zu)(zs'-zu') <= 0`` else 0          Eq 2.32
rakheja_sankar_onoff   ``-d (zs'-zu')``, d = d_max if ``(zs-zu)(zs'-zu') <= 0`` else d_min Eq 2.33
adaptive               ``kp (zs-zu) - alpha mu zu''``, passivity-clipped           Eq 4.10/4.11
linear                 ``-linear_damping (zs'-zu')`` (a passive linear damper)      sec 4.2
=====================  =========================================================  ==========

The adaptive law is the handling law Eq 4.8 (``-mu zu'' + kp (zs-zu)``) at alpha = 1 and R-S
(Eq 2.32/4.9) at alpha = 0; alpha comes from :class:`~semiactive.control.adaptation.AlphaAdaptation`
fed with the estimated tire force (section 4.4.1).

Delay compensation of the adaptive law (docs/control.md, "Delay compensation"): the estimated
``zu''`` reaches the law through the estimator low-pass (~8 ms at wheel hop) and the force it asks
for is produced through the coil lag (10 ms), ~18 ms in all, i.e. ~70 degrees at the ~11 Hz wheel
hop. Fed back that late, ``-mu zu''`` damps the wheel negatively (Eq 4.8 is an algebraic loop:
``mu zu'' = kp (zs-zu) - Fd + Ftire``). So the handling term uses the first-order prediction
``zu''(t + T_h) ~ zu'' + T_h d/dt zu''`` (``AdaptiveConfig.handling_lead``), and the inverse map is
evaluated at the predicted rattle velocity ``v + T_v d/dt v`` (``velocity_lead``,
:meth:`ForceController.map_velocity`). A first-order prediction advances a sinusoid of angular
frequency w by ``atan(w T)``, so cancelling a delay d needs ``T ~ tan(w d) / w`` (~40 ms for
18 ms at 11 Hz), more than d itself. The passivity check keeps the measured rattle velocity.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from semiactive.config import ControllerConfig, CornerConfig, ScheduleStep
from semiactive.control.adaptation import AlphaAdaptation
from semiactive.control.estimator import CornerState

NAN = math.nan


@dataclass(frozen=True, slots=True)
class Demand:
    """One controller output: ``force`` [N] (nan if a current is commanded) or ``current`` [A]
    (nan if a force is demanded)."""

    force: float
    current: float

    @property
    def is_force(self) -> bool:
        return self.force == self.force


@runtime_checkable
class Controller(Protocol):
    name: str

    def command(self, state: CornerState, t: float) -> Demand: ...


def passive_clip(force: float, rattle_velocity: float) -> float:
    """Passivity constraint: the force if ``force * rattle_velocity <= 0``, else 0 [N]."""
    return 0.0 if force * rattle_velocity > 0.0 else force


def skyhook_force(state: CornerState, d_sky: float) -> float:
    """Eq 2.29: ``-d_sky zs'`` when ``zs' (zs' - zu') >= 0``, else 0."""
    # with d_sky > 0 the condition is exactly the passivity constraint of the force
    return passive_clip(-d_sky * state.sprung_velocity, state.rattle_velocity)


def skyhook_onoff_force(state: CornerState, d_min: float, d_max: float) -> float:
    """Eq 2.30: damping ``d_max`` when ``zs' (zs' - zu') >= 0``, else ``d_min``."""
    rv = state.rattle_velocity
    return -(d_max if state.sprung_velocity * rv >= 0.0 else d_min) * rv


def groundhook_force(state: CornerState, d_gnd: float) -> float:
    """Eq 2.31: ``d_gnd zu'`` when ``zu' (zs' - zu') <= 0``, else 0."""
    return passive_clip(d_gnd * state.unsprung_velocity, state.rattle_velocity)


def rakheja_sankar_force(state: CornerState, kp: float) -> float:
    """Eq 2.32: ``kp (zs - zu)`` when ``(zs - zu)(zs' - zu') <= 0``, else 0."""
    return passive_clip(kp * state.travel, state.rattle_velocity)


def rakheja_sankar_onoff_force(state: CornerState, d_min: float, d_max: float) -> float:
    """Eq 2.33: damping ``d_max`` when ``(zs - zu)(zs' - zu') <= 0``, else ``d_min``."""
    rv = state.rattle_velocity
    return -(d_max if state.travel * rv <= 0.0 else d_min) * rv


def handling_force(state: CornerState, kp: float, mu: float) -> float:
    """Eq 4.8: ``-mu zu'' + kp (zs - zu)`` (tire force -> 0), passivity-clipped."""
    return passive_clip(kp * state.travel - mu * state.unsprung_accel, state.rattle_velocity)


def adaptive_force(state: CornerState, kp: float, mu: float, alpha: float) -> float:
    """Eq 4.10/4.11: ``kp (zs - zu) - alpha mu zu''``, passivity-clipped."""
    return passive_clip(
        kp * state.travel - alpha * mu * state.unsprung_accel, state.rattle_velocity
    )


class ForceController:
    """Base of the force laws: :meth:`force` gives the passivity-clipped demand [N]."""

    __slots__ = ("name",)

    def __init__(self, name: str) -> None:
        self.name = name

    def force(self, state: CornerState, t: float) -> float:
        raise NotImplementedError

    def command(self, state: CornerState, t: float) -> Demand:
        return Demand(self.force(state, t), NAN)

    def map_velocity(self, state: CornerState) -> float:
        """Rattle velocity [m/s] at which the inverse damper map turns the demand into a
        current: the estimate itself, unless the law predicts it (:class:`Adaptive`)."""
        return state.rattle_velocity

    def reset(self) -> None:
        """Forget internal state (only the adaptive law has any)."""


class CurrentController:
    """Base of the laws that command a coil current directly (the state is ignored)."""

    __slots__ = ("name",)

    def __init__(self, name: str) -> None:
        self.name = name

    def current(self, t: float) -> float:
        raise NotImplementedError

    def command(self, state: CornerState, t: float) -> Demand:
        return Demand(NAN, self.current(t))

    def reset(self) -> None:
        """Forget internal state (the schedule restarts)."""


class ConstantCurrent(CurrentController):
    """A fixed current [A]: ``passive`` (thesis section 5.4: 2 A) and ``constant_current``."""

    __slots__ = ("_demand", "value")

    def __init__(self, name: str, current: float) -> None:
        super().__init__(name)
        if not current >= 0.0:
            raise ValueError(f"current must be >= 0 A (got {current})")
        self.value = float(current)
        self._demand = Demand(NAN, self.value)

    def current(self, t: float) -> float:
        return self.value

    def command(self, state: CornerState, t: float) -> Demand:
        return self._demand


class CurrentSchedule(CurrentController):
    """Piecewise-constant current from ``ControllerConfig.schedule``.

    Time counts from the first :meth:`command` after construction or :meth:`reset` (so the
    caller's clock origin does not matter). With ``repeat=True`` (what ``make_controller``
    uses) the schedule starts over after its last step, so a sweep runs for as long as the
    controller runs; with ``repeat=False`` the last step's current is held.
    """

    __slots__ = ("_currents", "_ends", "_t0", "period", "repeat")

    def __init__(self, name: str, steps: Sequence[ScheduleStep], *, repeat: bool = True) -> None:
        super().__init__(name)
        if not steps:
            raise ValueError("a current schedule needs at least one step")
        self._currents = [float(s.current) for s in steps]
        ends: list[float] = []
        total = 0.0
        for s in steps:
            total += float(s.duration)
            ends.append(total)
        self._ends = ends
        self.period = total
        self.repeat = repeat
        self._t0: float | None = None

    def reset(self) -> None:
        self._t0 = None

    def current(self, t: float) -> float:
        if self._t0 is None:
            self._t0 = t
        tau = t - self._t0
        if tau < 0.0:
            tau = 0.0
        if tau >= self.period:
            if not self.repeat:
                return self._currents[-1]
            tau = math.fmod(tau, self.period)
        k = bisect_right(self._ends, tau)
        return self._currents[min(k, len(self._currents) - 1)]


class Skyhook(ForceController):
    __slots__ = ("d_sky",)

    def __init__(self, d_sky: float) -> None:
        super().__init__("skyhook")
        self.d_sky = float(d_sky)

    def force(self, state: CornerState, t: float) -> float:
        return skyhook_force(state, self.d_sky)


class SkyhookOnOff(ForceController):
    __slots__ = ("d_max", "d_min")

    def __init__(self, d_min: float, d_max: float) -> None:
        super().__init__("skyhook_onoff")
        self.d_min = float(d_min)
        self.d_max = float(d_max)

    def force(self, state: CornerState, t: float) -> float:
        f = skyhook_onoff_force(state, self.d_min, self.d_max)
        return passive_clip(f, state.rattle_velocity)


class Groundhook(ForceController):
    __slots__ = ("d_gnd",)

    def __init__(self, d_gnd: float) -> None:
        super().__init__("groundhook")
        self.d_gnd = float(d_gnd)

    def force(self, state: CornerState, t: float) -> float:
        return groundhook_force(state, self.d_gnd)


class RakhejaSankar(ForceController):
    __slots__ = ("kp",)

    def __init__(self, kp: float) -> None:
        super().__init__("rakheja_sankar")
        self.kp = float(kp)

    def force(self, state: CornerState, t: float) -> float:
        return rakheja_sankar_force(state, self.kp)


class RakhejaSankarOnOff(ForceController):
    __slots__ = ("d_max", "d_min")

    def __init__(self, d_min: float, d_max: float) -> None:
        super().__init__("rakheja_sankar_onoff")
        self.d_min = float(d_min)
        self.d_max = float(d_max)

    def force(self, state: CornerState, t: float) -> float:
        f = rakheja_sankar_onoff_force(state, self.d_min, self.d_max)
        return passive_clip(f, state.rattle_velocity)


def linear_force(state: CornerState, damping: float) -> float:
    """Linear viscous damper ``-c (zs' - zu')`` [N] (the passive optimum of section 4.2)."""
    return -damping * state.rattle_velocity


class Linear(ForceController):
    """Emulation of a linear damper of ``damping`` [N s/m] by the MR damper: the force goes
    through the inverse map like every force law, so where the map cannot reach ``-c v`` the
    current saturates (0 A or ``i_max``)."""

    __slots__ = ("damping",)

    def __init__(self, damping: float) -> None:
        super().__init__("linear")
        if not damping > 0.0:
            raise ValueError(f"linear_damping must be > 0 N s/m (got {damping})")
        self.damping = float(damping)

    def force(self, state: CornerState, t: float) -> float:
        return passive_clip(linear_force(state, self.damping), state.rattle_velocity)


class Adaptive(ForceController):
    """Eq 4.10/4.11 with alpha from section 4.4.1; ``alpha_f``, ``alpha_s``, ``alpha`` hold the
    values used in the last step (for logging).

    ``handling_lead`` [s] predicts the ``zu''`` of the handling term (backward difference over
    one cycle, none on the first cycle after construction/reset or after a NaN);
    ``velocity_lead`` [s] predicts the rattle velocity for the inverse map
    (``v + velocity_lead * rattle_accel``). Both 0 give the literal Eq 4.10.
    """

    __slots__ = (
        "_lead_gain",
        "_prev_unsprung_accel",
        "adaptation",
        "alpha",
        "alpha_f",
        "alpha_s",
        "handling_lead",
        "kp",
        "mu",
        "velocity_lead",
    )

    def __init__(
        self,
        adaptation: AlphaAdaptation,
        kp: float,
        mu: float,
        *,
        handling_lead: float = 0.0,
        velocity_lead: float = 0.0,
    ) -> None:
        super().__init__("adaptive")
        if not (handling_lead >= 0.0 and velocity_lead >= 0.0):
            raise ValueError("handling_lead and velocity_lead must be >= 0 s")
        self.adaptation = adaptation
        self.kp = float(kp)
        self.mu = float(mu)
        self.handling_lead = float(handling_lead)
        self.velocity_lead = float(velocity_lead)
        self._lead_gain = self.handling_lead / adaptation.dt
        self._prev_unsprung_accel = NAN
        self.alpha_f = 0.0
        self.alpha_s = 0.0
        self.alpha = 0.0

    def reset(self) -> None:
        self.adaptation.reset()
        self._prev_unsprung_accel = NAN
        self.alpha_f = self.alpha_s = self.alpha = 0.0

    def predicted_unsprung_accel(self, unsprung_accel: float) -> float:
        """``zu''(t + handling_lead)`` from this and the previous cycle's estimate [m/s^2];
        advances the history, so call it once per cycle (``force`` does)."""
        prev = self._prev_unsprung_accel
        self._prev_unsprung_accel = unsprung_accel
        if prev != prev:  # first cycle (or after a NaN): no slope yet
            return unsprung_accel
        return unsprung_accel + self._lead_gain * (unsprung_accel - prev)

    def force(self, state: CornerState, t: float) -> float:
        self.alpha_f, self.alpha_s, alpha = self.adaptation.update(state.tire_force)
        self.alpha = alpha
        au = self.predicted_unsprung_accel(state.unsprung_accel)
        return passive_clip(self.kp * state.travel - alpha * self.mu * au, state.rattle_velocity)

    def map_velocity(self, state: CornerState) -> float:
        return state.rattle_velocity + self.velocity_lead * state.rattle_accel


AnyController = ForceController | CurrentController


def make_controller(cfg: ControllerConfig, corner: CornerConfig, dt: float) -> AnyController:
    """The controller ``cfg.kind`` for one corner, sampled every ``dt`` seconds."""
    kind = cfg.kind
    if kind == "passive":
        return ConstantCurrent("passive", cfg.passive_current)
    if kind == "constant_current":
        return ConstantCurrent("constant_current", cfg.constant_current)
    if kind == "current_schedule":
        return CurrentSchedule("current_schedule", cfg.schedule, repeat=True)
    if kind == "skyhook":
        return Skyhook(cfg.sky_damping)
    if kind == "skyhook_onoff":
        return SkyhookOnOff(cfg.onoff_min_damping, cfg.onoff_max_damping)
    if kind == "groundhook":
        return Groundhook(cfg.ground_damping)
    if kind == "rakheja_sankar":
        return RakhejaSankar(corner.spring_stiffness)
    if kind == "rakheja_sankar_onoff":
        return RakhejaSankarOnOff(cfg.onoff_min_damping, cfg.onoff_max_damping)
    if kind == "linear":
        return Linear(cfg.linear_damping)
    if kind == "adaptive":
        adaptation = AlphaAdaptation(cfg.adaptive, corner.static_tire_force, dt)
        return Adaptive(
            adaptation,
            corner.spring_stiffness,
            corner.unsprung_mass,
            handling_lead=cfg.adaptive.handling_lead,
            velocity_lead=cfg.adaptive.velocity_lead,
        )
    raise ValueError(f"unknown controller kind {kind!r}")
