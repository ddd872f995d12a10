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
skyhook_groundhook     ``w F_sky + (1-w) F_gnd`` (hybrid, Ahmadian)                  Eq 2.29/2.31
skyhook_add            1-sensor mixed skyhook-ADD (Savaresi & Spelta): d_max where
                       ``zs''^2 <= (2 pi f_c)^2 zs'^2`` else d_min                     -
lqr                    clipped-optimal: ``-K x`` of the quarter-car LQR, clipped       -
clipped_optimal        the default: discrete LQR with the coil lag as a state, clipped,
                       gain scheduled by the road roughness, optional preview
                       (:mod:`semiactive.control.clipped_optimal`)                    -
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
Measured with the lag-free Kalman estimator and the exact coil inverse (docs/control.md), the
handling lead acts mainly as wheel damping (``mu T_h w_u^2 zu'``, a groundhook term) rather
than as a delay compensation. ``AdaptiveConfig.loop = "solved"`` is Eq 4.10 with the loop
``mu zu'' = kp q - Fd + Ftire`` solved for Fd: ``kp q - alpha/(1-alpha) Ftire``.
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


def skyhook_groundhook_force(
    state: CornerState, weight: float, d_sky: float, d_gnd: float
) -> float:
    """Hybrid skyhook-groundhook: ``w F_sky(d_sky) + (1 - w) F_gnd(d_gnd)`` (Eq 2.29/2.31), each
    part passivity-clipped, so the sum is passive too."""
    return weight * skyhook_force(state, d_sky) + (1.0 - weight) * groundhook_force(state, d_gnd)


def skyhook_add_force(state: CornerState, crossover: float, d_min: float, d_max: float) -> float:
    """Savaresi & Spelta's mixed skyhook-ADD in its 1-sensor form: damping ``d_max`` while the
    body motion is dominated by frequencies below the crossover ``crossover`` [rad/s]
    (``zs''^2 <= crossover^2 zs'^2``: skyhook region), ``d_min`` above (ADD region, where the
    acceleration-driven damper keeps the damper soft); passive by construction."""
    a = state.sprung_accel
    v = state.sprung_velocity
    d = d_max if a * a <= crossover * crossover * v * v else d_min
    return -d * state.rattle_velocity


def lqr_gain(corner: CornerConfig, accel_w: float, tire_w: float, travel_w: float) -> list[float]:
    """State feedback ``Fd = -K x``, ``x = [zs - zu, zs', zu - zr, zu']``, minimising
    ``int accel_w zs''^2 + tire_w Ftire^2 + travel_w (zs - zu)^2 dt`` on the linear quarter car
    (Eq 4.1/4.2) with the damper force as an active input (continuous ARE with the cross term of
    ``zs'' = (-kp q + Fd)/ms``)."""
    import numpy as np
    from scipy.linalg import solve_continuous_are

    ms, mu = float(corner.sprung_mass), float(corner.unsprung_mass)
    kp, kt = float(corner.spring_stiffness), float(corner.tire_stiffness)
    a = np.array(
        [
            [0.0, 1.0, 0.0, -1.0],
            [-kp / ms, 0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
            [kp / mu, 0.0, -kt / mu, 0.0],
        ]
    )
    b = np.array([[0.0], [1.0 / ms], [0.0], [-1.0 / mu]])
    # performance outputs z = Cz x + Dz u: zs'', Ftire = -kt d, travel
    cz = np.array([[-kp / ms, 0.0, 0.0, 0.0], [0.0, 0.0, -kt, 0.0], [1.0, 0.0, 0.0, 0.0]])
    dz = np.array([[1.0 / ms], [0.0], [0.0]])
    w = np.diag([accel_w, tire_w, travel_w])
    q = cz.T @ w @ cz
    n = cz.T @ w @ dz
    r = dz.T @ w @ dz
    p = solve_continuous_are(a, b, q, r, s=n)
    k = np.linalg.solve(r, b.T @ p + n.T)
    return [float(v) for v in k.ravel()]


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


class SkyhookGroundhook(ForceController):
    __slots__ = ("d_gnd", "d_sky", "weight")

    def __init__(self, weight: float, d_sky: float, d_gnd: float) -> None:
        super().__init__("skyhook_groundhook")
        if not 0.0 <= weight <= 1.0:
            raise ValueError(f"hybrid weight must be in [0, 1] (got {weight})")
        self.weight, self.d_sky, self.d_gnd = float(weight), float(d_sky), float(d_gnd)

    def force(self, state: CornerState, t: float) -> float:
        f = skyhook_groundhook_force(state, self.weight, self.d_sky, self.d_gnd)
        return passive_clip(f, state.rattle_velocity)


class SkyhookADD(ForceController):
    __slots__ = ("crossover", "d_max", "d_min")

    def __init__(self, crossover_hz: float, d_min: float, d_max: float) -> None:
        super().__init__("skyhook_add")
        if not crossover_hz > 0.0:
            raise ValueError(f"crossover frequency must be > 0 Hz (got {crossover_hz})")
        self.crossover = 2.0 * math.pi * float(crossover_hz)
        self.d_min, self.d_max = float(d_min), float(d_max)

    def force(self, state: CornerState, t: float) -> float:
        f = skyhook_add_force(state, self.crossover, self.d_min, self.d_max)
        return passive_clip(f, state.rattle_velocity)


class ClippedLQR(ForceController):
    """Clipped-optimal control: the LQR force of :func:`lqr_gain` on the estimated state
    (travel, ``zs'``, tire deflection ``-Ftire/kt``, ``zu'``), set to 0 where it would be
    active (Fd v > 0), the semi-active damper's best approximation of it."""

    __slots__ = ("gain", "kt")

    def __init__(self, corner: CornerConfig, accel_w: float, tire_w: float, travel_w: float):
        super().__init__("lqr")
        self.gain = lqr_gain(corner, accel_w, tire_w, travel_w)
        self.kt = float(corner.tire_stiffness)

    def force(self, state: CornerState, t: float) -> float:
        k0, k1, k2, k3 = self.gain
        d = -state.tire_force / self.kt
        f = -(
            k0 * state.travel + k1 * state.sprung_velocity + k2 * d + k3 * state.unsprung_velocity
        )
        return passive_clip(f, state.rattle_velocity)


class Adaptive(ForceController):
    """Eq 4.10/4.11 with alpha from section 4.4.1; ``alpha_f``, ``alpha_s``, ``alpha`` hold the
    values used in the last step (for logging).

    ``handling_lead`` [s] predicts the ``zu''`` of the handling term (backward difference over
    one cycle, none on the first cycle after construction/reset or after a NaN);
    ``velocity_lead`` [s] predicts the rattle velocity for the inverse map
    (``v + velocity_lead * rattle_accel``). Both 0 give the literal Eq 4.10.
    """

    __slots__ = (
        "_kt_horizon",
        "_lead_gain",
        "_prev_unsprung_accel",
        "adaptation",
        "alpha",
        "alpha_f",
        "alpha_s",
        "handling_lead",
        "kp",
        "mu",
        "solved",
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
        solved: bool = False,
        tire_stiffness: float = 0.0,
        tire_horizon: float = 0.0,
    ) -> None:
        super().__init__("adaptive")
        self.solved = bool(solved)
        self._kt_horizon = float(tire_stiffness) * float(tire_horizon)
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
        if self.solved:
            return self._solved_force(state, alpha)
        au = self.predicted_unsprung_accel(state.unsprung_accel)
        return passive_clip(self.kp * state.travel - alpha * self.mu * au, state.rattle_velocity)

    def _solved_force(self, state: CornerState, alpha: float) -> float:
        """Eq 4.10 with the plant's ``mu zu'' = kp q - Fd + Ftire`` substituted and solved for
        ``Fd``: ``Fd = kp q - alpha/(1 - alpha) Ftire``, the tire force predicted over
        ``tire_horizon`` with the model (``d/dt Ftire = -kt zu'``, the road velocity being
        zero-mean white noise, Eq 2.27). At alpha = 1 the gain is unbounded: the damper then
        pushes the tire force towards 0 as hard as passivity and the map allow."""
        ftire = state.tire_force - self._kt_horizon * state.unsprung_velocity
        if alpha >= 1.0:
            demand = -math.copysign(1e9, ftire) if ftire != 0.0 else 0.0
        else:
            demand = -alpha / (1.0 - alpha) * ftire
        return passive_clip(self.kp * state.travel + demand, state.rattle_velocity)

    def map_velocity(self, state: CornerState) -> float:
        return state.rattle_velocity + self.velocity_lead * state.rattle_accel


AnyController = ForceController | CurrentController


def make_controller(
    cfg: ControllerConfig,
    corner: CornerConfig,
    dt: float,
    coil_time_constant: float = 0.010,
    *,
    preview_horizon: float = 0.0,
) -> AnyController:
    """The controller ``cfg.kind`` for one corner, sampled every ``dt`` seconds;
    ``coil_time_constant`` [s] (``amplifier.coil_time_constant``) enters the design of
    ``clipped_optimal``, ``preview_horizon`` [s] its preview taps (rear corners)."""
    kind = cfg.kind
    if kind == "clipped_optimal":
        from semiactive.control.clipped_optimal import ClippedOptimal

        return ClippedOptimal(
            corner,
            cfg.clipped_optimal,
            cfg.clipped_optimal.accel_weight,
            dt,
            coil_time_constant,
            preview_horizon=preview_horizon,
        )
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
    if kind == "skyhook_groundhook":
        return SkyhookGroundhook(cfg.hybrid_weight, cfg.sky_damping, cfg.ground_damping)
    if kind == "skyhook_add":
        return SkyhookADD(cfg.add_crossover_hz, cfg.onoff_min_damping, cfg.onoff_max_damping)
    if kind == "lqr":
        return ClippedLQR(corner, cfg.lqr_accel_weight, cfg.lqr_tire_weight, cfg.lqr_travel_weight)
    if kind == "adaptive":
        adaptation = AlphaAdaptation(cfg.adaptive, corner.static_tire_force, dt)
        return Adaptive(
            adaptation,
            corner.spring_stiffness,
            corner.unsprung_mass,
            handling_lead=cfg.adaptive.handling_lead,
            velocity_lead=cfg.adaptive.velocity_lead,
            solved=cfg.adaptive.loop == "solved",
            tire_stiffness=corner.tire_stiffness,
            tire_horizon=cfg.adaptive.tire_horizon,
        )
    raise ValueError(f"unknown controller kind {kind!r}")
