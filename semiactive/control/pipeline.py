"""One control cycle: estimator -> controller -> inverse damper map, per corner and per vehicle.

:class:`CornerPipeline` is the quarter car (the offline quarter-car simulator uses it directly);
:class:`VehicleController` runs four of them from the CoG IMU (Eq 5.1) in the order of
:data:`semiactive.config.CORNERS`. Both are pure: numbers in, numbers out, time only as the
argument ``t`` [s] (used by schedule controllers).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from semiactive.config import CORNERS, Config, ConfigError, ControllerConfig, CornerConfig
from semiactive.control.clipped_optimal import ClippedOptimal
from semiactive.control.controllers import (
    Adaptive,
    AnyController,
    ForceController,
    make_controller,
)
from semiactive.control.damper_map import DamperMap
from semiactive.control.estimator import (
    BodyRateDifferentiator,
    CornerEstimator,
    CornerState,
    Position,
    corner_accelerations,
)
from semiactive.control.kalman import KalmanEstimator
from semiactive.control.preview import RoadPreview

NAN = math.nan

MODEL_BASED: tuple[str, ...] = ("lqr", "clipped_optimal")
"""Controller kinds that feed back the corner model's states: they always run on the Kalman
filter of that model, whatever ``estimator.kind`` says (docs/control.md, "Baselines")."""


@dataclass(slots=True)
class CornerResult:
    """Everything one corner produced in one cycle (the daemon logs it)."""

    state: CornerState
    alpha_f: float
    """Fast adaptation parameter (0 unless the controller is adaptive)."""
    alpha_s: float
    """Slow adaptation parameter (0 unless adaptive)."""
    alpha: float
    """Weighting parameter of Eq 4.10 (0 unless adaptive)."""
    force_demand: float
    """Passivity-clipped damper force demand [N]; nan for current controllers."""
    current: float
    """Coil current command [A], always in ``[0, damper_map.i_max]``, never nan."""


def coil_inverse(target: float, coil: float, gain: float, i_max: float) -> float:
    """Command [A] that brings a first-order coil from ``coil`` to ``target`` in one cycle.

    The coil follows ``i+ = i + g (u - i)`` with ``g = 1 - exp(-dt/tau)`` (zero-order hold,
    exact); solving for ``u`` gives ``u = i + (target - i) / g``. Clipped to ``[0, i_max]``
    like the amplifier, so a large step is driven at the limit for as many cycles as it takes
    (the fastest the hardware can do).
    """
    u = coil + (target - coil) / gain
    return 0.0 if not u > 0.0 else (i_max if u > i_max else u)


class CornerPipeline:
    """Estimator -> controller -> inverse map for one corner (sampled every ``dt`` s)."""

    __slots__ = (
        "_adaptive",
        "_coil",
        "_coil_gain",
        "_commanded",
        "_force_law",
        "_map_velocity",
        "_optimal",
        "controller",
        "corner",
        "dmap",
        "dt",
        "estimator",
        "known_road_rise",
    )

    def __init__(
        self,
        corner: CornerConfig,
        controller_cfg: ControllerConfig,
        damper_map: DamperMap,
        dt: float,
        coil_time_constant: float = 0.010,
        *,
        preview_horizon: float = 0.0,
    ) -> None:
        """``coil_time_constant`` [s] is the amplifier's (``amplifier.coil_time_constant``):
        the ``kalman`` estimator predicts the coil current from the commands with it, and the
        ``clipped_optimal`` design models it. ``preview_horizon`` [s]: the preview taps of
        ``clipped_optimal`` (a rear corner of a full car with ``preview: true``)."""
        self.corner = corner
        self.dt = float(dt)
        est_cfg = controller_cfg.estimator
        self.estimator: CornerEstimator | KalmanEstimator
        self._commanded = None
        # the clipped-optimal LQR feeds back the model's states: it always runs on the Kalman
        # filter of that model (docs/control.md, "Baselines")
        if est_cfg.kind == "kalman" or controller_cfg.kind in MODEL_BASED:
            kf = KalmanEstimator(corner, est_cfg, dt, coil_time_constant)
            self.estimator = kf
            self._commanded = kf.commanded
        else:
            self.estimator = CornerEstimator(corner, est_cfg, dt)
        # exact inverse of the coil lag (docs/control.md, "Delay compensation"): the coil
        # moves by g = 1 - exp(-dt/tau) of the way to the command per cycle
        self._coil_gain = 0.0
        self._coil = 0.0
        if controller_cfg.coil_compensation == "inverse" and coil_time_constant > 0.0:
            self._coil_gain = -math.expm1(-self.dt / coil_time_constant)
        self.controller: AnyController = make_controller(
            controller_cfg, corner, dt, coil_time_constant, preview_horizon=preview_horizon
        )
        self.known_road_rise = 0.0
        """Road rise [m] under this wheel over the coming cycle if known (wheelbase preview:
        the Kalman prediction takes it as an input), else 0; set before each step."""
        self._optimal: ClippedOptimal | None = None
        if isinstance(self.controller, ClippedOptimal):
            self._optimal = self.controller
            self.controller.bind_force_source(self.estimator)
        self.dmap = damper_map
        ctl = self.controller
        self._force_law = None
        self._map_velocity = None
        if isinstance(ctl, ForceController):
            self._force_law = ctl.force
            # a law that maps at the estimated rattle velocity itself needs no call per cycle
            if type(ctl).map_velocity is not ForceController.map_velocity:
                self._map_velocity = ctl.map_velocity
        self._adaptive = ctl if isinstance(ctl, Adaptive) else None

    def set_damper_map(self, dmap: DamperMap) -> None:
        """Use ``dmap`` from the next step on."""
        self.dmap = dmap

    def reset(self) -> None:
        """Forget filter and adaptation states (as after construction)."""
        self._coil = 0.0
        self.estimator.reset()
        self.controller.reset()

    def step(
        self, sprung_accel: float, travel: float, t: float, fresh: bool = True
    ) -> CornerResult:
        """One cycle: corner sprung acceleration [m/s^2] and travel [m] at time ``t`` [s];
        ``fresh`` False if no new sensor sample arrived since the last cycle (the values are
        the held last ones): the estimator then predicts instead of correcting."""
        return self.step_with_map(sprung_accel, travel, t, self.dmap, fresh)

    def step_with_map(
        self,
        sprung_accel: float,
        travel: float,
        t: float,
        dmap: DamperMap,
        fresh: bool = True,
    ) -> CornerResult:
        """:meth:`step` with an explicit map (lets a vehicle use one map for all corners)."""
        state = self.estimator.update(sprung_accel, travel, fresh)
        law = self._force_law
        if law is not None:
            force = law(state, t)
            map_velocity = self._map_velocity
            v = state.rattle_velocity if map_velocity is None else map_velocity(state)
            current = dmap.current_for(v, force)
            g = self._coil_gain
            if g > 0.0:
                current = coil_inverse(current, self._coil, g, dmap.i_max)
                self._coil += g * (current - self._coil)
        else:
            force = NAN
            current = self.controller.command(state, t).current
            if not current > 0.0:  # also catches nan
                current = 0.0
            elif current > dmap.i_max:
                current = dmap.i_max
        commanded = self._commanded
        if commanded is not None:
            rise = self.known_road_rise
            if rise:
                commanded(current, dmap, rise)
            else:
                commanded(current, dmap)
        a = self._adaptive
        if a is not None:
            return CornerResult(state, a.alpha_f, a.alpha_s, a.alpha, force, current)
        o = self._optimal
        if o is not None:  # alpha: the gain blend, 0 = comfort end, 1 = road-holding end
            return CornerResult(state, 0.0, o.roughness, o.blend, force, current)
        return CornerResult(state, 0.0, 0.0, 0.0, force, current)


class VehicleController:
    """Four :class:`CornerPipeline` fed from the CoG IMU through Eq 5.1.

    ``step`` takes the CoG vertical acceleration (gravity removed) [m/s^2], roll and pitch rates
    [rad/s] (ISO 8855: about +x and +y) and the four travels [m] in the order fl, fr, rl, rr;
    roll/pitch accelerations come from :class:`BodyRateDifferentiator`.
    """

    __slots__ = (
        "_dmap",
        "_front_kt",
        "_positions",
        "_preview_rear",
        "_rates",
        "cfg",
        "corners",
        "dt",
        "pipelines",
        "preview",
    )

    def __init__(self, cfg: Config, damper_map: DamperMap, dt: float | None = None) -> None:
        self.cfg = cfg
        self.dt = float(dt) if dt is not None else 1.0 / cfg.controller.rate_hz
        self.corners = cfg.vehicle.corner_list()
        self.pipelines: list[CornerPipeline] = []
        co = cfg.controller.clipped_optimal
        with_preview = cfg.controller.kind == "clipped_optimal" and co.preview
        for name, c in zip(CORNERS, self.corners, strict=True):
            rear = name in ("rl", "rr")
            try:
                pipe = CornerPipeline(
                    c,
                    cfg.controller,
                    damper_map,
                    self.dt,
                    cfg.amplifier.coil_time_constant,
                    preview_horizon=co.preview_horizon if (with_preview and rear) else 0.0,
                )
            except (ValueError, ArithmeticError) as exc:  # numpy's LinAlgError is a ValueError
                # numbers the schema takes one by one but no design solves for (the Kalman
                # gain's Riccati equation without a finite solution, an overflowing model)
                est = cfg.controller.estimator.kind
                raise ConfigError(
                    f"{cfg.source}: vehicle.corners.{name}: the {cfg.controller.kind} controller "
                    f"with the {est} estimator cannot be designed for this corner: "
                    f"{' '.join(str(exc).split())}"
                ) from None
            self.pipelines.append(pipe)
        self._positions = [Position(float(c.x), float(c.y)) for c in self.corners]
        self._rates = BodyRateDifferentiator(cfg.controller.estimator.lowpass_hz, self.dt)
        self._dmap = damper_map
        # wheelbase preview (docs/control.md, "Wheelbase preview"): fl -> rl, fr -> rr
        self.preview: RoadPreview | None = None
        self._preview_rear: list[ClippedOptimal] = []
        self._front_kt = (
            float(self.corners[0].tire_stiffness),
            float(self.corners[1].tire_stiffness),
        )
        if with_preview:
            fl, fr, rl, rr = self.corners
            try:
                self.preview = RoadPreview(
                    (float(fl.x - rl.x), float(fr.x - rr.x)), self.dt, co.min_preview_speed
                )
            except ValueError as exc:
                raise ConfigError(
                    f"{cfg.source}: controller.clipped_optimal.preview: {exc}"
                ) from None
            self._preview_rear = [
                p.controller for p in self.pipelines[2:] if isinstance(p.controller, ClippedOptimal)
            ]

    @property
    def damper_map(self) -> DamperMap:
        return self._dmap

    def set_damper_map(self, dmap: DamperMap) -> None:
        """Swap the map for all corners at once: one reference assignment, read once per
        :meth:`step`, so a cycle never mixes two maps (safe from a signal handler)."""
        self._dmap = dmap
        for p in self.pipelines:
            p.set_damper_map(dmap)

    def reset(self) -> None:
        self._rates.reset()
        for p in self.pipelines:
            p.reset()
        if self.preview is not None:
            self.preview.reset()

    def step(
        self,
        heave_accel: float,
        roll_rate: float,
        pitch_rate: float,
        travel: Sequence[float],
        t: float,
        speed: float | None = None,
        fresh: bool = True,
    ) -> list[CornerResult]:
        """One control cycle for the whole vehicle; results in the order fl, fr, rl, rr.

        ``speed`` [m/s] is the VEHICLE_SPEED sample (None = not known); only the wheelbase
        preview uses it, and without a valid one there is no preview. ``fresh`` False: no new
        IMU/travel sample since the last cycle (see :meth:`CornerPipeline.step`)."""
        pipelines = self.pipelines
        if len(travel) != len(pipelines):
            raise ValueError(f"expected {len(pipelines)} travels, got {len(travel)}")
        roll_accel, pitch_accel = self._rates.update(roll_rate, pitch_rate, fresh)
        accels = corner_accelerations(heave_accel, roll_accel, pitch_accel, self._positions)
        dmap = self._dmap
        preview = self.preview
        if preview is None:
            # lengths checked above (zip's strict check costs more than a corner's arithmetic)
            return [
                p.step_with_map(a, tr, t, dmap, fresh)
                for p, a, tr in zip(pipelines, accels, travel)  # noqa: B905
            ]
        p_fl, p_fr, p_rl, p_rr = pipelines
        r_fl = p_fl.step_with_map(accels[0], travel[0], t, dmap, fresh)
        r_fr = p_fr.step_with_map(accels[1], travel[1], t, dmap, fresh)
        s_fl, s_fr = r_fl.state, r_fr.state
        kt_l, kt_r = self._front_kt
        known = preview.update(
            speed,
            (s_fl.unsprung_velocity, -s_fl.tire_force / kt_l),
            (s_fr.unsprung_velocity, -s_fr.tire_force / kt_r),
        )
        dt = self.dt
        for side, (ctl, pipe) in enumerate(zip(self._preview_rear, (p_rl, p_rr), strict=False)):
            if known:
                ctl.set_preview(preview.rises(side, ctl.preview_step, ctl.preview_blocks))
                # the rear filter predicts with the road it is about to meet
                now = preview.rises(side, dt, 1)
                pipe.known_road_rise = now[0] if now else 0.0
            else:
                ctl.feedforward = 0.0
                pipe.known_road_rise = 0.0
        r_rl = p_rl.step_with_map(accels[2], travel[2], t, dmap, fresh)
        r_rr = p_rr.step_with_map(accels[3], travel[3], t, dmap, fresh)
        return [r_fl, r_fr, r_rl, r_rr]
