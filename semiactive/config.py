"""Vehicle, controller and service configuration: YAML in, typed and validated objects out.

Every layer reads its settings from these objects; none of them parses YAML itself. Errors are
raised as :class:`ConfigError` with one line per problem naming the file and the key path
(``config/sts.yaml: vehicle.corners.fl.sprung_mass: must be > 0 (got -3)``), so the CLI can print
them without a traceback.

Coordinates (ISO 8855, origin at the sprung-mass centre of gravity): x forward, y left, z up.
Roll rate p is about +x, pitch rate q about +y. A corner at (x, y) then moves vertically by
``z_cg + y*phi - x*theta`` (small angles), which is thesis Eq 5.1 written in this frame.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import UnionType
from typing import TYPE_CHECKING, Annotated, Any, Literal, Union, get_args, get_origin

import yaml
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from semiactive.errors import UserError
from semiactive.fileio import read_regular_text

CornerName = Literal["fl", "fr", "rl", "rr"]
CORNERS: tuple[CornerName, ...] = ("fl", "fr", "rl", "rr")
"""Corner order used everywhere (arrays, CAN signals, logs): front-left, front-right, rear-left,
rear-right."""

BUILTIN_PREFIX = "builtin:"
"""Prefix of a file shipped inside the package (``builtin:default``, ``builtin:semiactive``).
The one definition: the DBC and damper map loaders ask :func:`builtin_name`."""

GRAVITY = 9.81
"""Standard gravity [m/s^2] used for static wheel loads (Fstat = (ms + mu) g)."""

Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]


class ConfigError(UserError):
    """A configuration file is missing, unreadable or invalid; ``str()`` is the user message."""


def _scalar_kind(annotation: Any) -> str | None:
    """``"bool"``, ``"number"`` or None for a field's type, Optional/Annotated unwrapped."""
    if annotation is bool:
        return "bool"
    if annotation in (int, float):
        return "number"
    args = [a for a in get_args(annotation) if a is not type(None)]
    if get_origin(annotation) in (Union, UnionType) and len(args) == 1:
        return _scalar_kind(args[0])
    return None


def _item_annotation(annotation: Any) -> Any:
    """The item type of ``list[X]`` / ``tuple[X, ...]``, else None."""
    if get_origin(annotation) in (list, tuple):
        args = get_args(annotation)
        return args[0] if args else None
    return None


def check_scalar(kind: str | None, value: Any) -> None:
    """Refuse what YAML and pydantic's lax mode would silently convert: ``true`` as a number
    (it would become 1), a number as a switch (``1`` as true), text as a number (``"1000"``)."""
    if kind == "number" and isinstance(value, bool):
        raise ValueError(f"must be a number, not {str(value).lower()}")
    if kind == "number" and isinstance(value, str):
        raise ValueError(f"must be a number, not text ({value!r})")
    if kind == "bool" and not isinstance(value, bool):
        raise ValueError(f"must be true or false (got {value!r})")


class FieldProblem(ValueError):
    """A model-level check's finding about one field: :func:`_format_errors` appends
    ``field`` to the error's key path, so it reads like a field validator's."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(message)
        self.field = field


class StrictModel(BaseModel):
    """Base of every model read from a user's YAML (config, scenario, faults): unknown keys
    refused, no inf/nan, booleans never taken as numbers nor numbers as booleans, text never as
    a number. Whole numbers stay accepted for floats and whole floats (``1e6``) for ints."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    @model_validator(mode="before")
    @classmethod
    def _no_silent_conversion(cls, data: Any) -> Any:
        # a model-level hook (not a field one): pydantic forbids "before" validators on the
        # discriminator fields of tagged unions (the scenario's road segments)
        if not isinstance(data, Mapping):
            return data
        for name, field in cls.model_fields.items():
            key = field.alias if field.alias is not None and field.alias in data else name
            if key not in data:
                continue
            value = data[key]
            try:
                check_scalar(_scalar_kind(field.annotation), value)
                item = _item_annotation(field.annotation)
                if item is not None and isinstance(value, list | tuple):
                    kind = _scalar_kind(item)
                    for k, v in enumerate(value):
                        try:
                            check_scalar(kind, v)
                        except ValueError as exc:
                            raise FieldProblem(f"{key}.{k}", str(exc)) from None
            except FieldProblem:
                raise
            except ValueError as exc:
                raise FieldProblem(key, str(exc)) from None
        return data


class _Strict(StrictModel):
    pass


class CornerConfig(_Strict):
    """One suspension corner: quarter-car parameters (thesis Table 4.1) and its position."""

    sprung_mass: Positive = Field(description="quarter sprung mass ms [kg]")
    unsprung_mass: Positive = Field(description="unsprung mass mu [kg]")
    spring_stiffness: Positive = Field(description="suspension spring kp [N/m]")
    tire_stiffness: Positive = Field(description="tire stiffness kt [N/m]")
    x: float = Field(description="longitudinal position of the corner from the CoG [m], + forward")
    y: float = Field(description="lateral position of the corner from the CoG [m], + left")
    # End stops (not in the thesis): typical passenger-car wheel travel, ~200 mm in all, about
    # 80 mm of it in compression to the jounce bumper and 100 mm in extension to the rebound
    # stop, from the static ride height (docs/hil_sim.md, "End stops").
    bump_stop_compression: Positive = Field(
        0.080,
        description="free travel in compression from static equilibrium before the jounce "
        "bumper touches [m] (contact while zs - zu < -this)",
    )
    bump_stop_extension: Positive = Field(
        0.100,
        description="free travel in extension from static equilibrium before the rebound stop "
        "engages [m] (contact while zs - zu > this)",
    )
    bump_stop_stiffness: Positive = Field(
        50_000.0,
        description="initial stiffness k of both stops [N/m]; the stop force at a deflection d "
        "beyond the free travel is k d (1 + (d / bump_stop_progression)^2)",
    )
    bump_stop_progression: Positive = Field(
        0.020,
        description="deflection at which the stop's secant stiffness has doubled [m] (the "
        "progression of an elastomer bumper)",
    )

    @property
    def static_tire_force(self) -> float:
        """Static wheel load Fstat = (ms + mu) g [N] (thesis Eq 4.13)."""
        return (self.sprung_mass + self.unsprung_mass) * GRAVITY


class BodyConfig(_Strict):
    """Rigid-body properties of the sprung mass for the full-car model (thesis Fig 6.1)."""

    roll_inertia: Positive = Field(description="Ixx about the CoG [kg m^2]")
    pitch_inertia: Positive = Field(description="Iyy about the CoG [kg m^2]")
    cog_height: NonNegative = Field(0.55, description="CoG height above ground [m]")


class VehicleConfig(_Strict):
    name: str = "vehicle"
    corners: dict[CornerName, CornerConfig]
    body: BodyConfig
    damper_map: str = Field(
        "builtin:default",
        description="calibration file (path relative to this config file) or builtin:default",
    )

    @field_validator("corners")
    @classmethod
    def _all_corners(
        cls, corners: dict[CornerName, CornerConfig]
    ) -> dict[CornerName, CornerConfig]:
        missing = [c for c in CORNERS if c not in corners]
        if missing:
            raise ValueError(f"corner {', '.join(missing)} missing (need fl, fr, rl, rr)")
        return corners

    def corner(self, name: str) -> CornerConfig:
        return self.corners[name]  # type: ignore[index]  # str from callers, checked by validator

    def corner_list(self) -> list[CornerConfig]:
        """Corners in the order of :data:`CORNERS`."""
        return [self.corner(c) for c in CORNERS]

    @property
    def wheelbase(self) -> float:
        """Front-to-rear axle distance [m] (mean of the left and right sides)."""
        c = self.corners
        return 0.5 * ((c["fl"].x - c["rl"].x) + (c["fr"].x - c["rr"].x))


class EstimatorConfig(_Strict):
    """State estimator: the thesis Fig 4.5 filters (``fig45``) or a steady-state Kalman filter
    on the corner model (``kalman``, docs/control.md "Kalman estimator")."""

    kind: Literal["fig45", "kalman"] = Field(
        "fig45", description="fig45 = HP/LP filters of Fig 4.5; kalman = corner-model filter"
    )
    highpass_hz: Positive = Field(0.5, description="high-pass before integrating acceleration")
    lowpass_hz: Positive = Field(30.0, description="low-pass before differentiating travel")
    road_class: Literal["A", "B", "C", "D", "E", "F", "G", "H"] = Field(
        "C", description="kalman: ISO 8608 class of the road-velocity process noise (Eq 2.27)"
    )
    road_speed: Positive = Field(
        15.0, description="kalman: vehicle speed of the road-velocity process noise [m/s]"
    )
    accel_noise_rms: NonNegative = Field(
        0.05, description="kalman: accelerometer noise rms [m/s^2] (sensor spec)"
    )
    accel_resolution: NonNegative = Field(
        0.002, description="kalman: accelerometer resolution [m/s^2] (DBC scale)"
    )
    travel_noise_rms: NonNegative = Field(
        1e-4, description="kalman: travel sensor noise rms [m] (sensor spec)"
    )
    travel_resolution: NonNegative = Field(
        1e-4, description="kalman: travel sensor resolution [m] (DBC scale)"
    )
    force_error_fraction: Positive = Field(
        1.0,
        description="kalman: damper-force model error (random walk) reached within one "
        "wheel-hop period, as a fraction of the static wheel load",
    )

    @model_validator(mode="after")
    def _some_measurement_noise(self) -> EstimatorConfig:
        if self.accel_noise_rms + self.accel_resolution <= 0.0:
            raise ValueError("accel_noise_rms and accel_resolution cannot both be 0")
        if self.travel_noise_rms + self.travel_resolution <= 0.0:
            raise ValueError("travel_noise_rms and travel_resolution cannot both be 0")
        return self


class AdaptiveConfig(_Strict):
    """Alpha adaptation of thesis section 4.4.1 (Fig 4.7/4.8)."""

    fast_threshold: Positive = Field(0.8, description="|Ftire|/Fstat where h(u) starts rising")
    fast_full: Positive = Field(1.0, description="|Ftire|/Fstat where h(u) reaches 1")
    tau_f: Positive = Field(0.05, description="low-pass time constant of alpha_f [s]")
    rms_window: Positive = Field(0.5, description="window T of the running RMS [s]")
    slow_target: Positive = Field(1.0 / 6.0, description="RMS(Ftire)/Fstat threshold (6 sigma)")
    slow_gain: Positive = Field(5.0, description="integrator gain of e_s [1/s]")
    handling_lead: NonNegative = Field(
        0.04,
        description="prediction horizon of zu'' in the handling term of Eq 4.10 [s]; compensates "
        "the estimator low-pass and coil lag (docs/control.md, delay compensation); 0 = literal",
    )
    velocity_lead: NonNegative = Field(
        0.04,
        description="prediction horizon of the rattle velocity at which the adaptive law's "
        "force demand is turned into a current [s] (coil lag + estimator delay); 0 = none",
    )

    loop: Literal["literal", "solved"] = Field(
        "literal",
        description="literal = Eq 4.10 with the estimated zu''; solved = Eq 4.10 with its "
        "algebraic loop mu zu'' = kp q - Fd + Ftire solved for Fd: "
        "kp q - alpha/(1-alpha) Ftire(t + horizon) (docs/control.md)",
    )
    tire_horizon: NonNegative = Field(
        0.0,
        description="solved loop: prediction horizon of the tire force [s], "
        "Ftire + horizon d/dt Ftire with d/dt Ftire = -kt zu' (0 = none)",
    )

    @model_validator(mode="after")
    def _ordered(self) -> AdaptiveConfig:
        if self.fast_full <= self.fast_threshold:
            raise ValueError("fast_full must be greater than fast_threshold")
        return self


class ClippedOptimalConfig(_Strict):
    """The default law ``clipped_optimal`` (docs/control.md, "The default controller"):
    discrete LQR on the corner model with the coil lag as a state, clipped to the dissipative
    set, the gain scheduled by the estimated road roughness, optional wheelbase preview."""

    accel_weight: Positive = Field(1.0, description="weight of zs''^2 [1/(m/s^2)^2] (comfort)")
    tire_weights: list[Positive] = Field(
        default_factory=lambda: [1.0 / 1500.0**2, 1.0 / 600.0**2],
        min_length=1,
        max_length=8,
        description="weights of Ftire^2 [1/N^2], one gain each, in the order of `roughness`",
    )
    roughness: list[NonNegative] = Field(
        default_factory=lambda: [0.2, 0.45],
        min_length=1,
        max_length=8,
        description="estimated RMS(Ftire)/Fstat at which each tire weight's gain applies "
        "fully (increasing; linear blend of the gains between, the end gains outside)",
    )
    travel_weight: NonNegative = Field(
        1.0 / 0.03**2, description="weight of (zs - zu)^2 [1/m^2] (suspension travel)"
    )
    force_weight: Positive = Field(
        1.0,
        description="weight of the force demand u^2 as a fraction of accel_weight/ms^2 (the "
        "demand is the lag input, not the force: a small price keeps the Riccati regular)",
    )
    model_coil_lag: bool = Field(
        True,
        description="design on the model with the first-order coil lag as a force state "
        "(amplifier.coil_time_constant); false = the lag-free quarter car",
    )
    roughness_window: Positive = Field(
        5.0,
        description="time constant of the running mean of min(1, (Ftire/Fstat)^2) [s] (long: "
        "a road class, not a single event, moves the gain)",
    )
    preview: bool = Field(
        False,
        description="full car: rear corners feed forward the road the front corners crossed, "
        "delayed by wheelbase / VEHICLE_SPEED (no speed: no preview)",
    )
    preview_horizon: Positive = Field(
        0.1, description="preview: longest look-ahead used [s] (at most wheelbase / speed)"
    )
    preview_step: Positive = Field(
        0.005, description="preview: road sampled every this many seconds ahead [s]"
    )
    min_preview_speed: Positive = Field(
        1.0, description="preview: slower than this [m/s] (or no speed) = no preview"
    )

    @model_validator(mode="after")
    def _schedule(self) -> ClippedOptimalConfig:
        if len(self.tire_weights) != len(self.roughness):
            raise ValueError("tire_weights and roughness need the same number of entries")
        if any(b <= a for a, b in zip(self.roughness, self.roughness[1:], strict=False)):
            raise ValueError("roughness must be strictly increasing")
        if self.preview_step > self.preview_horizon:
            raise ValueError("preview_step must not exceed preview_horizon")
        return self


class ScheduleStep(_Strict):
    current: NonNegative = Field(description="coil current [A]")
    duration: Positive = Field(description="how long to hold it [s]")


class ControllerConfig(_Strict):
    kind: Literal[
        "passive",
        "constant_current",
        "current_schedule",
        "skyhook",
        "skyhook_onoff",
        "groundhook",
        "rakheja_sankar",
        "rakheja_sankar_onoff",
        "adaptive",
        "linear",
        "skyhook_groundhook",
        "skyhook_add",
        "lqr",
        "clipped_optimal",
    ] = "clipped_optimal"
    rate_hz: Positive = Field(1000.0, description="control cycle rate [Hz]")
    trigger: Literal["timer", "imu", "sync"] = "timer"
    passive_current: NonNegative = Field(2.0, description="current of 'passive' [A]")
    constant_current: NonNegative = Field(2.0, description="current of 'constant_current' [A]")
    schedule: list[ScheduleStep] = Field(default_factory=list)
    sky_damping: Positive = Field(2500.0, description="d_sky of Eq 2.29 [N s/m]")
    ground_damping: Positive = Field(2500.0, description="d_gnd of Eq 2.31 [N s/m]")
    onoff_min_damping: NonNegative = Field(300.0, description="d_min of Eq 2.30/2.33 [N s/m]")
    onoff_max_damping: Positive = Field(4000.0, description="d_max of Eq 2.30/2.33 [N s/m]")
    linear_damping: Positive = Field(
        2500.0, description="c of the linear-damper emulation 'linear', F = -c v [N s/m]"
    )
    hybrid_weight: Annotated[float, Field(ge=0, le=1)] = Field(
        0.5,
        description="skyhook_groundhook: weight of skyhook (1) against groundhook (0); the "
        "gains are sky_damping and ground_damping",
    )
    add_crossover_hz: Positive = Field(
        3.5,
        description="skyhook_add: crossover frequency [Hz] between skyhook (below) and ADD "
        "(above); default the log-midpoint of the body and wheel modes",
    )
    lqr_accel_weight: NonNegative = Field(
        1.0, description="lqr: weight of zs''^2 [1/(m/s^2)^2] (comfort)"
    )
    lqr_tire_weight: NonNegative = Field(
        1.0 / 300.0**2, description="lqr: weight of Ftire^2 [1/N^2] (road holding)"
    )
    lqr_travel_weight: NonNegative = Field(
        1.0 / 0.03**2, description="lqr: weight of (zs - zu)^2 [1/m^2] (travel)"
    )
    coil_compensation: Literal["none", "inverse"] = Field(
        "none",
        description="force laws: 'inverse' commands the current through the exact inverse of "
        "the first-order coil lag (amplifier.coil_time_constant), docs/control.md",
    )
    adaptive: AdaptiveConfig = Field(default_factory=AdaptiveConfig)
    clipped_optimal: ClippedOptimalConfig = Field(default_factory=ClippedOptimalConfig)
    estimator: EstimatorConfig = Field(default_factory=EstimatorConfig)

    @model_validator(mode="after")
    def _lqr_weights(self) -> ControllerConfig:
        if self.kind == "lqr" and self.lqr_accel_weight <= 0.0:
            raise ValueError("lqr_accel_weight must be > 0 (it makes the force weight positive)")
        return self

    @model_validator(mode="after")
    def _one_lag_compensation(self) -> ControllerConfig:
        co = self.clipped_optimal
        if (
            self.kind == "clipped_optimal"
            and co.model_coil_lag
            and self.coil_compensation != "none"
        ):
            raise ValueError(
                "clipped_optimal with model_coil_lag: true already designs for the coil lag: "
                "coil_compensation must be none (or model_coil_lag: false)"
            )
        return self

    @model_validator(mode="after")
    def _schedule_present(self) -> ControllerConfig:
        if self.kind == "current_schedule" and not self.schedule:
            raise ValueError("kind current_schedule needs a non-empty schedule")
        return self


class CornerAmplifier(_Strict):
    """Duty <-> current of one amplifier channel: current = gain * duty + offset."""

    gain: Positive = Field(4.2, description="A per unit duty (duty 0..1)")
    offset: float = Field(0.0, description="current at zero duty [A]")


class AmplifierConfig(_Strict):
    max_current: Positive = Field(4.2, description="coil current limit [A]")
    command_timeout: Positive = Field(
        0.02, description="fallback after this long without commands [s]"
    )
    fallback_duty: Annotated[float, Field(ge=0, le=1)] = Field(
        2.0 / 4.2, description="duty the amplifier applies after the timeout (2 A default)"
    )
    coil_time_constant: Positive = Field(0.010, description="coil current lag [s]")
    corners: dict[CornerName, CornerAmplifier] = Field(
        default_factory=lambda: {c: CornerAmplifier() for c in CORNERS}
    )


class SafetyConfig(_Strict):
    failsafe_current: NonNegative = Field(2.0, description="current in FAILSAFE/DEGRADED [A]")
    stale_cycles: Annotated[int, Field(ge=1)] = Field(
        3, description="a message is stale after this many of its cycle times without a valid frame"
    )
    valid_after: Annotated[int, Field(ge=1)] = Field(
        3, description="consecutive good frames before a message is valid"
    )
    invalid_after: Annotated[int, Field(ge=1)] = Field(
        3, description="consecutive bad frames before a message is invalid"
    )
    counter_max_step: Annotated[int, Field(ge=1)] = Field(
        3, description="largest accepted rolling-counter jump (1 = no frame may be lost)"
    )
    # Degradation (semiactive.daemon.health, docs/daemon.md "Degradation"): how long a missing
    # sensor is bridged, when it is a fault, how a fault clears, how currents change over.
    hold_periods: Annotated[int, Field(ge=1, le=10_000)] = Field(
        5,
        description="the newest valid IMU/TRAVEL sample is used for control while it is at most "
        "this many of its DBC cycle times old (late, lost or rejected frames are bridged)",
    )
    timeout_periods: Annotated[int, Field(ge=1, le=10_000)] = Field(
        10,
        description="a message is lost (FAILSAFE/DEGRADED) once its newest valid frame is older "
        "than this many of its DBC cycle times (opendbc's CANParser: 10); >= hold_periods",
    )
    recover_cycles: Annotated[int, Field(ge=1, le=1_000_000)] = Field(
        10,
        description="control cycles in a row with a lost signal (or a cleared fault) valid again "
        "before it counts as recovered",
    )
    current_ramp_rate: Annotated[float, Field(gt=0, allow_inf_nan=False)] = Field(
        100.0,
        description="rate limit [A/s] of a corner's current while it changes over between its "
        "failsafe and its controlled value (no mode change is a step)",
    )
    estimator_warmup: Annotated[float, Field(ge=0, le=10.0, allow_inf_nan=False)] = Field(
        0.025,
        description="s after the estimator restarts during which its outputs do not drive the "
        "currents (the failsafe current is held, then the ramp starts)",
    )

    @model_validator(mode="after")
    def _degradation_ordered(self) -> SafetyConfig:
        if self.timeout_periods < self.hold_periods:
            raise ValueError(
                f"timeout_periods ({self.timeout_periods}) must be >= hold_periods "
                f"({self.hold_periods}): a sample cannot be held past the timeout"
            )
        return self


class BusConfig(_Strict):
    interface: str = "socketcan"
    channel: str = "can0"
    bitrate: Annotated[int, Field(gt=0)] = 1_000_000
    fd: bool = False
    options: dict[str, Any] = Field(default_factory=dict, description="extra python-can kwargs")
    reopen_backoff_max: Positive = Field(5.0, description="longest wait between reopen tries [s]")


class SecurityConfig(_Strict):
    """SecOC authentication of messages on CAN FD (docs/security.md). The key itself is never
    in the config: a key file's path, or the name of a systemd credential."""

    authenticate: list[str] = Field(
        default_factory=list,
        description="messages sent and accepted only as their SecOC CAN FD variant (IMU, "
        "DAMPER_COMMAND); empty: off",
    )
    key_file: str = Field(
        "",
        description="AES-128 key file (16 raw bytes or 32 hex digits, no group/other access), "
        "relative to this config; empty: $CREDENTIALS_DIRECTORY/<key_credential>",
    )
    key_credential: str = Field(
        "semiactive-secoc-key", description="systemd LoadCredential= name of the key"
    )
    freshness_file: str = Field(
        "",
        description="where the daemon keeps its freshness values across restarts, relative "
        "to this config; empty: $STATE_DIRECTORY/secoc-freshness.json (systemd), else nowhere",
    )
    acceptance_window: Annotated[int, Field(ge=1)] | None = Field(
        None,
        description="largest accepted freshness step [PDUs]; default the whole truncated range",
    )
    resync_window: Annotated[int, Field(ge=1, le=65535)] | None = Field(
        None,
        description="accept a restarted sender (freshness back at 1) after 3 consecutive "
        "authentic PDUs within its first this many [PDUs]; null: off (docs/security.md, "
        "Restarts: a recorded sender start could then be replayed)",
    )

    @field_validator("authenticate")
    @classmethod
    def _no_repeats(cls, v: list[str]) -> list[str]:
        repeated = sorted({n for n in v if v.count(n) > 1})
        if repeated:
            raise ValueError(f"message named twice: {', '.join(repeated)}")
        return v

    @field_validator("key_credential")
    @classmethod
    def _plain_name(cls, v: str) -> str:
        if not v or "/" in v or v in (".", ".."):
            raise ValueError(f"must be a credential name, not a path (got {v!r})")
        return v


class LoggingConfig(_Strict):
    directory: str = Field("/var/log/semiactive", description="MCAP output directory")
    rotate_bytes: Annotated[int, Field(gt=0)] = 256 * 1024 * 1024
    rotate_seconds: Positive = 3600.0
    queue_size: Annotated[int, Field(gt=0)] = 100_000
    close_timeout: Positive = Field(
        2.0,
        description="s the writer may spend on the queued backlog at stop; what is still queued "
        "then is dropped and counted, so stop stays well inside systemd's TimeoutStopSec",
    )
    enabled: bool = True
    message_index: bool = Field(
        True,
        description="write MCAP message indexes: Foxglove's indexed reader needs them; false "
        "makes a log ~40 % smaller and Foxglove then refuses it (docs/recording.md, Indexes)",
    )
    decoded: list[str] = Field(
        default_factory=list,
        description="DBC messages (e.g. AMPLIFIER_STATUS, WHEEL_LOAD, VEHICLE_SPEED) also "
        "logged and served live decoded, as /can/decoded/<MESSAGE> with one field per signal "
        "(physical value): what Foxglove plots (docs/recording.md)",
    )
    # Retention (issue 14 item 9): ~2 GB per hour of driving, so without it the disk fills.
    # Applied at start and at each rotation; only files named like the daemon's own
    # (semiactive-YYYYmmddTHHMMSSZ-NNNN.mcap) that no process holds open are deleted, oldest
    # first (docs/daemon.md "Files on the vehicle").
    retention_max_bytes: Annotated[int, Field(gt=0)] | None = Field(
        32 * 1024**3,
        description="bytes all the daemon's log files in the directory may take together "
        "(the open ones count, only closed ones are deleted); null = no size limit",
    )
    retention_max_age_seconds: Positive | None = Field(
        30 * 86400.0,
        description="closed log files last modified longer ago than this are deleted [s]; "
        "null = no age limit",
    )
    retention_min_free_bytes: Annotated[int, Field(ge=0)] | None = Field(
        None,
        description="closed log files are deleted while the log's file system has less than "
        "this free [bytes]; null (the default) = no free-space rule. Off by default: on a "
        "RAM-backed or shared file system (the systemd tier's tmpfs overlay) it would delete "
        "every closed log at each start",
    )

    @model_validator(mode="after")
    def _retention_keeps_a_whole_file(self) -> LoggingConfig:
        # a budget below one file would delete each file the moment it is closed
        if self.retention_max_bytes is not None and self.retention_max_bytes < self.rotate_bytes:
            raise ValueError(
                f"retention_max_bytes ({self.retention_max_bytes}) is smaller than rotate_bytes "
                f"({self.rotate_bytes}): the log directory could not keep one whole file"
            )
        return self


class RealtimeConfig(_Strict):
    sched_fifo_priority: Annotated[int, Field(ge=0, le=99)] = Field(
        0, description="SCHED_FIFO priority, 0 = leave the scheduler alone"
    )
    cpu_affinity: list[int] = Field(default_factory=list)
    gc_freeze: bool = True
    lock_memory: bool = False


class Config(_Strict):
    vehicle: VehicleConfig
    controller: ControllerConfig = Field(default_factory=ControllerConfig)
    amplifier: AmplifierConfig = Field(default_factory=AmplifierConfig)
    safety: SafetyConfig = Field(default_factory=SafetyConfig)
    bus: BusConfig = Field(default_factory=BusConfig)
    logging: LoggingConfig = Field(default_factory=LoggingConfig)
    realtime: RealtimeConfig = Field(default_factory=RealtimeConfig)
    security: SecurityConfig = Field(default_factory=SecurityConfig)
    dbc: str = Field(
        "builtin:semiactive", description="DBC path (relative to this file) or builtin"
    )

    source: str = Field("<memory>", exclude=True, description="where this config came from")

    @model_validator(mode="after")
    def _consistent(self) -> Config:
        # the rules that tie sections together (rate, amplifier range, geometry); the first
        # broken one is reported, naming its key (docs/daemon.md, "What --check checks")
        for problem in config_problems(self):
            raise problem
        return self

    @model_validator(mode="after")
    def _secured_needs_fd(self) -> Config:
        if self.security.authenticate and not self.bus.fd:
            raise ValueError(
                "security.authenticate needs bus.fd: true (SecOC PDUs are CAN FD frames)"
            )
        return self

    def resolve_path(self, value: str) -> Path:
        """A path given in this config, relative to the config file's directory."""
        p = Path(value)
        if p.is_absolute() or self.source.startswith("<"):
            return p
        return Path(self.source).parent / p

    def resolve_ref(self, value: str, *, absolute: bool = False) -> str:
        """A file reference of this config (``dbc``, ``damper_map``): ``builtin:NAME`` as it is,
        a path resolved against the config file's directory (made absolute if ``absolute``).

        The only resolver of config file references: the loaders
        (:func:`semiactive.firmware_interface.codec.database_for`,
        :func:`semiactive.control.damper_map.damper_map_for`) take what it returns and never
        resolve again, so a relative reference is joined to the config's directory once."""
        if builtin_name(value) is not None:
            return value
        p = self.resolve_path(value)
        return str(p.resolve() if absolute else p)


MIN_ROTATE_BYTES = 1024 * 1024
"""Smallest ``logging.rotate_bytes``: four MCAP chunks (256 KiB each, semiactive.recording);
below it a log at ~0.5 MB/s (issue 14) rotates every second or faster."""
MIN_ROTATE_SECONDS = 1.0
"""Smallest ``logging.rotate_seconds``."""
MAX_CLOSE_TIMEOUT_S = 10.0
"""Largest ``logging.close_timeout``: the shipped unit's TimeoutStopSec (systemd/)."""
MAX_STOP_RAMP_S = 1.0
"""Longest stop ramp across the amplifier's range (``max_current / safety.current_ramp_rate``):
the ramp runs before the log closes, both inside the unit's TimeoutStopSec (docs/daemon.md)."""
MAX_REOPEN_BACKOFF_S = 60.0
"""Largest ``bus.reopen_backoff_max``: a bus back after a transient is used within a minute
(and asyncio's timer cannot wait arbitrarily long)."""
MAX_CLASSIC_BITRATE = 1_000_000
"""Highest nominal (arbitration) bit rate of ISO 11898-1, classic and FD [bit/s]."""
MAX_WINDOW_SAMPLES = 1_000_000
"""Most samples of a sliding window (``adaptive.rms_window * rate_hz``): 8 MB per corner."""
_BUS_KWARGS = frozenset({"interface", "channel", "bitrate", "fd"})


MAX_CORNER_OFFSET_M = 10.0
"""Largest |x| or |y| of a corner from the CoG [m] (an articulated bus is ~18 m long)."""

MIN_FRAME_BITS = 47
"""Shortest classic CAN frame: 11-bit ID, no data, no stuff bits, with the 3-bit interframe
space (semiactive.firmware_interface.busload counts the worst case)."""

MIN_CUTOFF_FRACTION = 1e-6
"""Lowest filter corner as a fraction of the rate: a biquad's DC gain term 1 + a1 + a2 is
~(2 pi f dt)^2, which must stay far above double precision (1e-16)."""


def wheel_hop_hz(corner: CornerConfig) -> float:
    """Wheel-hop natural frequency sqrt((kp + kt) / mu) / 2 pi [Hz] (quarter car, body still)."""
    return math.sqrt((corner.spring_stiffness + corner.tire_stiffness) / corner.unsprung_mass) / (
        2.0 * math.pi
    )


def body_mode_period(corner: CornerConfig) -> float:
    """Natural period of the sprung mass on its spring, 2 pi sqrt(ms / kp) [s] (quarter car,
    tire rigid): the slowest motion a prediction horizon may extrapolate over."""
    return 2.0 * math.pi * math.sqrt(corner.sprung_mass / corner.spring_stiffness)


def amplifier_range(amp: AmplifierConfig, corner: CornerName) -> tuple[float, float]:
    """Coil currents [A] the amplifier can drive on ``corner``: gain * duty + offset for duty in
    [0, 1], clipped to [0, max_current] (semiactive.firmware_interface.amplifier)."""
    ch = amp.corners[corner]
    return max(0.0, ch.offset), min(amp.max_current, ch.gain + ch.offset)


@dataclass(frozen=True)
class PhysicalRange:
    """The values a vehicle engineer would accept for one quantity (issue 25 item 8: a sprung
    mass of 1e30 kg or a 1e308 A coil passed every check). Wide on purpose: a motorcycle's
    corner to a lorry's, every damper technology; what is outside is a typo or a unit error."""

    lo: float
    hi: float
    unit: str
    why: str

    def problem(self, value: float) -> str | None:
        """None if ``value`` is in the range, else the message (the range, its unit, why)."""
        if self.lo <= value <= self.hi:
            return None
        unit = f" {self.unit}" if self.unit else ""
        return (
            f"{value:g}{unit} is outside {self.lo:g}..{self.hi:g}{unit} ({self.why}; "
            f'docs/daemon.md, "Physical ranges")'
        )


PHYSICAL_RANGES: dict[str, PhysicalRange] = {
    # config keys ("*" = each corner); documented in docs/daemon.md, "Physical ranges" (a test
    # checks the table there against this one)
    "vehicle.corners.*.sprung_mass": PhysicalRange(
        10.0, 5000.0, "kg", "the sprung mass on one corner, a motorcycle's to a lorry's"
    ),
    "vehicle.corners.*.unsprung_mass": PhysicalRange(
        2.0, 1000.0, "kg", "a wheel, hub, brake and a share of the axle"
    ),
    "vehicle.corners.*.spring_stiffness": PhysicalRange(
        1e3, 1e7, "N/m", "a suspension spring at the wheel"
    ),
    "vehicle.corners.*.tire_stiffness": PhysicalRange(
        1e4, 1e8, "N/m", "a pneumatic tire's vertical stiffness"
    ),
    "vehicle.body.roll_inertia": PhysicalRange(1.0, 1e6, "kg m^2", "a road vehicle body"),
    "vehicle.body.pitch_inertia": PhysicalRange(1.0, 1e7, "kg m^2", "a road vehicle body"),
    "vehicle.body.cog_height": PhysicalRange(0.0, 5.0, "m", "above the ground"),
    "amplifier.max_current": PhysicalRange(
        0.01, 50.0, "A", "a damper coil driver; MR dampers take 0-5 A"
    ),
    "amplifier.coil_time_constant": PhysicalRange(1e-5, 1.0, "s", "a damper coil's L/R"),
    "safety.current_ramp_rate": PhysicalRange(
        0.01, 1e5, "A/s", "a coil current slew rate; 1e5 A/s is 4 A in 40 us"
    ),
    "controller.adaptive.rms_window": PhysicalRange(
        0.001, 600.0, "s", "a running RMS of road and body motion"
    ),
    "logging.queue_size": PhysicalRange(
        1, 10_000_000, "records", "10 s of a 1 kHz log is ~30 000 records; 1e7 is gigabytes"
    ),
    # simulation runs (semiactive.hil_sim.evaluate: sim front, campaigns) and analyze's car
    "perturbation.latency": PhysicalRange(
        0.0, 1.0, "s", "sampling to actuation; 1 s is ten body-mode periods"
    ),
    "perturbation.noise_scale": PhysicalRange(0.0, 1000.0, "x", "times every sensor's noise rms"),
    "perturbation.sensor_rate_hz": PhysicalRange(
        1.0, 100_000.0, "Hz", "an IMU's or a travel sensor's output rate"
    ),
    "run setting: current": PhysicalRange(0.0, 50.0, "A", "a damper coil current"),
    "run setting: damping": PhysicalRange(1.0, 1e6, "N s/m", "a linear damper at the wheel"),
    "run seed": PhysicalRange(0, 2**63 - 1, "", "numpy seeds are >= 0"),
    "scenario bump height": PhysicalRange(
        -0.5, 0.5, "m", "a speed hump is 0.05-0.1 m, a kerb 0.15 m; negative: a pothole"
    ),
    "analyze --ms": PhysicalRange(10.0, 5000.0, "kg", "quarter-car sprung mass"),
    "analyze --mu": PhysicalRange(2.0, 1000.0, "kg", "quarter-car unsprung mass"),
    "analyze --kt": PhysicalRange(1e4, 1e8, "N/m", "tire stiffness"),
    "analyze --speed": PhysicalRange(0.1, 100.0, "m/s", "forward speed, up to 360 km/h"),
}


def range_problem(name: str, value: float) -> str | None:
    """:meth:`PhysicalRange.problem` of the quantity ``name`` of :data:`PHYSICAL_RANGES`."""
    return PHYSICAL_RANGES[name].problem(value)


def _config_values(cfg: Config, key: str) -> list[tuple[str, float]]:
    """(key path, value) of a :data:`PHYSICAL_RANGES` config key, ``*`` over the corners."""
    head, _, tail = key.partition(".*.")
    if tail:
        corners = _get(cfg, head)
        return [(f"{head}.{c}.{tail}", float(_get(corners[c], tail))) for c in corners]
    return [(key, float(_get(cfg, key)))]


def _get(obj: Any, dotted: str) -> Any:
    for part in dotted.split("."):
        obj = getattr(obj, part)
    return obj


def config_problems(cfg: Config) -> list[FieldProblem]:
    """Every cross-field rule ``cfg`` breaks (empty = consistent): physics, the control rate,
    the amplifier's range. What needs the DBC or this host (bus capacity, CPUs) is checked by
    the daemon (:func:`semiactive.daemon.daemon.prepare`)."""
    out: list[FieldProblem] = []
    ctl, amp, est = cfg.controller, cfg.amplifier, cfg.controller.estimator
    rate = ctl.rate_hz
    nyquist = 0.5 * rate

    def bad(field: str, message: str) -> None:
        out.append(FieldProblem(field, message))

    # quantities first: a rule below computed from a sprung mass of 1e30 kg says nothing
    for key in PHYSICAL_RANGES:
        if key.split(".")[0] not in Config.model_fields:
            continue  # a run's or a command's quantity, not a config key
        for path, value in _config_values(cfg, key):
            problem = range_problem(key, value)
            if problem is not None:
                bad(path, problem)
    if out:
        return out

    # geometry (ISO 8855: x forward, y left): a swapped corner flips the sign of roll/pitch
    c = cfg.vehicle.corners
    for name, quarter in c.items():
        for axis in ("x", "y"):
            offset = getattr(quarter, axis)
            if abs(offset) > MAX_CORNER_OFFSET_M:
                bad(
                    f"vehicle.corners.{name}.{axis}",
                    f"{offset:g} m from the centre of gravity: a road vehicle's wheels are "
                    f"within {MAX_CORNER_OFFSET_M:g} m",
                )
    for front, rear in (("fl", "rl"), ("fr", "rr")):
        if not c[front].x > c[rear].x:  # type: ignore[index]
            bad(f"vehicle.corners.{front}.x", f"must be ahead of {rear} (x forward)")
    for left, right in (("fl", "fr"), ("rl", "rr")):
        if not c[left].y > c[right].y:  # type: ignore[index]
            bad(f"vehicle.corners.{left}.y", f"must be left of {right} (y left)")
    # the rate: one frame per cycle must fit the bus at all (the DBC's real load is checked by
    # the daemon), every filter below Nyquist, windows and horizons that fit it
    if rate > cfg.bus.bitrate / MIN_FRAME_BITS:
        bad(
            "controller.rate_hz",
            f"{rate:g} Hz: not even an empty CAN frame per cycle fits the "
            f"{cfg.bus.bitrate} bit/s bus (at most {cfg.bus.bitrate / MIN_FRAME_BITS:.0f} Hz)",
        )
        return out
    for field, hz in (
        ("controller.estimator.highpass_hz", est.highpass_hz),
        ("controller.estimator.lowpass_hz", est.lowpass_hz),
        ("controller.add_crossover_hz", ctl.add_crossover_hz),
    ):
        if not hz < nyquist:
            bad(field, f"{hz:g} Hz must be below Nyquist of controller.rate_hz ({nyquist:g} Hz)")
        elif hz < MIN_CUTOFF_FRACTION * rate:
            bad(
                field,
                f"{hz:g} Hz is below {MIN_CUTOFF_FRACTION:g} x controller.rate_hz: the digital "
                "filter's coefficients would round to those of no filter",
            )
    for name, quarter in zip(CORNERS, cfg.vehicle.corner_list(), strict=True):
        hop = wheel_hop_hz(quarter)
        if not hop < nyquist:
            bad(
                f"vehicle.corners.{name}.unsprung_mass",
                f"wheel-hop mode at {hop:.3g} Hz is not below Nyquist of controller.rate_hz "
                f"({nyquist:g} Hz): the controller cannot see the wheel move",
            )
    samples = ctl.adaptive.rms_window * rate
    if samples > MAX_WINDOW_SAMPLES:
        bad(
            "controller.adaptive.rms_window",
            f"{ctl.adaptive.rms_window:g} s at {rate:g} Hz is {samples:.3g} samples "
            f"(at most {MAX_WINDOW_SAMPLES})",
        )
    slowest = min(body_mode_period(k) for k in cfg.vehicle.corner_list())
    for horizon in ("handling_lead", "velocity_lead", "tire_horizon"):
        lead = getattr(ctl.adaptive, horizon)
        if lead > slowest:
            bad(
                f"controller.adaptive.{horizon}",
                f"{lead:g} s is longer than the body-mode period ({slowest:.3g} s): a "
                "prediction that far ahead is not a prediction",
            )
    if not amp.command_timeout > 1.0 / rate:
        bad(
            "amplifier.command_timeout",
            f"{amp.command_timeout:g} s is not longer than one control period "
            f"({1.0 / rate:g} s at {rate:g} Hz): the amplifier would fall back between commands",
        )
    for k, step in enumerate(ctl.schedule):
        if step.duration < 1.0 / rate:
            bad(f"controller.schedule.{k}.duration", "shorter than one control period")
    if ctl.onoff_max_damping < ctl.onoff_min_damping:
        bad("controller.onoff_max_damping", "must be >= onoff_min_damping")
    # the amplifier: four channels, each able to drive some current
    missing = [k for k in CORNERS if k not in amp.corners]
    if missing:
        bad("amplifier.corners", f"corner {', '.join(missing)} missing (need fl, fr, rl, rr)")
        return out
    for corner in CORNERS:
        lo, hi = amplifier_range(amp, corner)
        if not hi > lo:
            bad(
                f"amplifier.corners.{corner}",
                f"gain and offset leave no current between 0 and max_current {amp.max_current:g} A",
            )
    if out:
        return out
    # currents the controller commands must be ones the amplifier can drive
    currents = [
        ("safety.failsafe_current", cfg.safety.failsafe_current),
        ("controller.passive_current", ctl.passive_current),
        ("controller.constant_current", ctl.constant_current),
        *((f"controller.schedule.{k}.current", s.current) for k, s in enumerate(ctl.schedule)),
    ]
    for field, current in currents:
        for corner in CORNERS:
            lo, hi = amplifier_range(amp, corner)
            if not lo - 1e-9 <= current <= hi + 1e-9:
                bad(
                    field,
                    f"{current:g} A is outside the amplifier's range on {corner} "
                    f"({lo:g}..{hi:g} A: gain, offset, max_current)",
                )
                break
    stop_ramp = amp.max_current / cfg.safety.current_ramp_rate
    if stop_ramp > MAX_STOP_RAMP_S:
        bad(
            "safety.current_ramp_rate",
            f"{cfg.safety.current_ramp_rate:g} A/s takes {stop_ramp:.3g} s across the amplifier's "
            f"range (max_current {amp.max_current:g} A); at stop the ramp to the failsafe "
            f"current must take at most {MAX_STOP_RAMP_S:g} s: at least "
            f"{amp.max_current / MAX_STOP_RAMP_S:g} A/s",
        )
    # bus, log, realtime
    if cfg.bus.bitrate > MAX_CLASSIC_BITRATE:
        bad("bus.bitrate", f"at most {MAX_CLASSIC_BITRATE} bit/s nominal (ISO 11898-1)")
    if not cfg.bus.interface.strip() or not cfg.bus.channel.strip():
        bad("bus.interface" if not cfg.bus.interface.strip() else "bus.channel", "is empty")
    clash = sorted(_BUS_KWARGS & set(cfg.bus.options))
    if clash:
        bad(f"bus.options.{clash[0]}", f"set bus.{clash[0]} itself, not as an option")
    if cfg.bus.reopen_backoff_max > MAX_REOPEN_BACKOFF_S:
        bad("bus.reopen_backoff_max", f"at most {MAX_REOPEN_BACKOFF_S:g} s")
    lg = cfg.logging
    if lg.rotate_bytes < MIN_ROTATE_BYTES:
        bad("logging.rotate_bytes", f"at least {MIN_ROTATE_BYTES} (1 MiB: four MCAP chunks)")
    if lg.rotate_seconds < MIN_ROTATE_SECONDS:
        bad("logging.rotate_seconds", f"at least {MIN_ROTATE_SECONDS:g} s")
    if lg.close_timeout > MAX_CLOSE_TIMEOUT_S:
        bad(
            "logging.close_timeout",
            f"at most {MAX_CLOSE_TIMEOUT_S:g} s (the unit's TimeoutStopSec)",
        )
    if not lg.directory.strip():
        bad("logging.directory", "is empty")
    for field, ref in (("dbc", cfg.dbc), ("vehicle.damper_map", cfg.vehicle.damper_map)):
        if not ref.strip():
            bad(field, "is empty (a file path relative to this config, or builtin:NAME)")
    cpus = cfg.realtime.cpu_affinity
    for k, cpu in enumerate(cpus):
        if cpu < 0:
            bad(f"realtime.cpu_affinity.{k}", f"CPU numbers start at 0 (got {cpu})")
        elif cpus.index(cpu) != k:
            bad(f"realtime.cpu_affinity.{k}", f"CPU {cpu} listed twice")
    return out


def builtin_name(ref: str) -> str | None:
    """``NAME`` of a ``builtin:NAME`` reference, None for a file path."""
    return ref.removeprefix(BUILTIN_PREFIX) if ref.startswith(BUILTIN_PREFIX) else None


def builtin_file(
    ref: str, files: Mapping[str, Path], what: str, error: type[UserError]
) -> Path | None:
    """The shipped file a ``builtin:NAME`` reference names (None for a path); an unknown NAME
    is an ``error`` listing the known ones."""
    name = builtin_name(ref)
    if name is None:
        return None
    if name not in files:
        known = ", ".join(BUILTIN_PREFIX + k for k in files)
        raise error(f"{ref}: unknown built-in {what} (available: {known})")
    return files[name]


def _format_errors(source: str, err: ValidationError) -> str:
    lines = []
    for e in err.errors():
        loc = ".".join(str(p) for p in e["loc"]) or "(top level)"
        msg = e["msg"]
        if e["type"] == "extra_forbidden":
            msg = "unknown key"
        elif e["type"] == "missing":
            msg = "required key missing"
        elif e["type"] == "finite_number":
            msg = f"must be a finite number (got {e.get('input')})"
        elif "input" in e and e["type"] not in ("value_error",):
            inp = e["input"]
            if not isinstance(inp, Mapping | list):
                msg = f"{msg} (got {inp!r})"
        msg = msg.removeprefix("Value error, ")
        problem = e.get("ctx", {}).get("error")
        if isinstance(problem, FieldProblem):
            loc = f"{loc}.{problem.field}" if e["loc"] else problem.field
        lines.append(f"{source}: {loc}: {msg}")
    return "\n".join(lines)


def parse_config(data: Any, source: str = "<memory>") -> Config:
    """Validate an already-parsed YAML document."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"{source}: (top level): expected a mapping, got {type(data).__name__}")
    try:
        cfg = Config.model_validate({**data, "source": source})
    except ValidationError as err:
        raise ConfigError(_format_errors(source, err)) from None
    _check_finite(cfg, source)
    return cfg


def _check_finite(cfg: BaseModel, source: str, prefix: str = "") -> None:
    for name, value in cfg:
        path = f"{prefix}{name}"
        if isinstance(value, float) and not math.isfinite(value):
            raise ConfigError(f"{source}: {path}: must be a finite number (got {value})")
        if isinstance(value, BaseModel):
            _check_finite(value, source, path + ".")
        elif isinstance(value, dict):
            for k, v in value.items():
                if isinstance(v, BaseModel):
                    _check_finite(v, source, f"{path}.{k}.")


YAML_MAX_BYTES = 1024 * 1024
"""Largest YAML file any command reads [bytes]. The biggest legitimate ones (a fitted damper map
with a fine grid: the shipped one is 40 kB) are far below; a 60 MB file took > 25 s to parse,
a 4 MiB one still ~5 s of CPU (and 450 MB) on this project's loader."""

YAML_MAX_DEPTH = 32
"""Deepest nesting of mappings/lists accepted (configs and maps need <= 5): deeper documents
are refused before the parser's recursion or pydantic's is exhausted."""

YAML_MAX_NODES = 1_000_000
"""Most values a document may expand to (aliases counted at every use), so an alias bomb
(``a: &a [1,1,..]``, ``b: [*a,*a,..]``, ...) is refused instead of validated for minutes."""


def read_text(
    path: Path,
    expected: str = "a YAML file",
    error: type[UserError] = UserError,
    max_bytes: int = YAML_MAX_BYTES,
) -> str:
    """A text file's contents; a missing, unreadable, not-regular (FIFO, device, directory:
    the open never blocks), larger than ``max_bytes`` or not UTF-8 path is a one-line ``error``
    naming it (``expected`` says what it should have been). One reader for every file the tool
    depends on: :func:`semiactive.fileio.read_regular_text`."""
    return read_regular_text(path, expected, error, max_bytes=max_bytes)


class _YamlRefused(Exception):
    """A structural limit of the shared loader; ``mark`` (a yaml Mark or None) says where."""

    def __init__(self, message: str, mark: Any = None) -> None:
        super().__init__(message)
        self.mark = mark


_YAML_BASE: type[yaml.SafeLoader] = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
"""libyaml's parser where available (~10x faster, refuses > 1000 levels itself)."""

_FLOAT_EXPONENT = r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9][0-9_]*)[eE][-+]?[0-9]+$"
"""YAML 1.2 floats with an exponent that YAML 1.1 reads as text (``1e6``, ``1.5e3``, ``2e-3``)."""


if TYPE_CHECKING:
    _Checked = yaml.SafeLoader  # what the checks extend (typing only; the MRO picks the parser)
else:
    _Checked = object


class _LoaderChecks(_Checked):
    """Safe loader of every YAML the tool reads: duplicate keys refused, nesting and alias
    expansion bounded, ``1e6`` / ``1e-3`` read as numbers (YAML 1.2; YAML 1.1 makes them text,
    which then reached pydantic's lax number parsing)."""

    _depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:  # pure-Python composer only
        self._depth += 1
        try:
            if self._depth > YAML_MAX_DEPTH:
                raise _YamlRefused(
                    f"nested deeper than {YAML_MAX_DEPTH} levels", self.peek_event().start_mark
                )
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        if isinstance(node, yaml.MappingNode):
            seen: dict[Any, Any] = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.get(key)
                except TypeError:  # an unhashable key: the base constructor says so
                    continue
                if first is not None:
                    raise _YamlRefused(
                        f"duplicate key {key!r} (first at line {first.line + 1})",
                        key_node.start_mark,
                    )
                seen[key] = key_node.start_mark
        return super().construct_mapping(node, deep=deep)

    def get_single_data(self) -> Any:
        node = self.get_single_node()
        if node is None:
            return None
        _check_shape(node)
        return self.construct_document(node)


class _Loader(_LoaderChecks, _YAML_BASE):  # type: ignore[misc, valid-type]
    """The shared loader on libyaml's parser (where the build has it)."""


class _PyLoader(_LoaderChecks, yaml.SafeLoader):
    """The shared loader on PyYAML's pure-Python parser (builds without libyaml)."""


for _cls in (_Loader, _PyLoader):
    _cls.add_implicit_resolver(
        "tag:yaml.org,2002:float", re.compile(_FLOAT_EXPONENT), list("-+0123456789.")
    )


def _check_shape(root: Any) -> None:
    """Depth and expanded size of a composed document, iteratively (no recursion to exhaust)."""
    stack = [(root, 1)]
    count = 0
    while stack:
        node, depth = stack.pop()
        count += 1
        if count > YAML_MAX_NODES:
            raise _YamlRefused(f"more than {YAML_MAX_NODES} values (aliases expanded)")
        if depth > YAML_MAX_DEPTH:
            raise _YamlRefused(f"nested deeper than {YAML_MAX_DEPTH} levels", node.start_mark)
        if isinstance(node, yaml.SequenceNode):
            stack.extend((child, depth + 1) for child in node.value)
        elif isinstance(node, yaml.MappingNode):
            for key, value in node.value:
                stack.append((key, depth + 1))
                stack.append((value, depth + 1))


def parse_yaml(
    text: str, source: str, error: type[UserError] = UserError, *, pure_python: bool = False
) -> Any:
    """Parse YAML ``text`` read from ``source`` with the shared safe loader; every failure
    (syntax, duplicate key, too deep, too many values) is one line ``error`` naming the source
    and, where known, the line and column. ``pure_python``: PyYAML's own parser (tests)."""
    try:
        loader = _PyLoader if pure_python else _Loader
        return yaml.load(text, Loader=loader)
    except _YamlRefused as exc:
        mark = exc.mark
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise error(f"{source}: refused YAML{where}: {exc}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise error(f"{source}: invalid YAML{where}: {' '.join(str(problem).split())}") from None
    except RecursionError:  # a parser without the depth hook: still one clear line
        raise error(f"{source}: refused YAML: nested too deeply") from None


def load_yaml(
    path: str | Path, error: type[UserError] = ConfigError, expected: str = "a YAML file"
) -> Any:
    """Read a YAML file: the one loader of every YAML the tool reads (configs, scenarios,
    damper maps, campaigns). Size (:data:`YAML_MAX_BYTES`), depth, alias expansion and
    duplicate keys are checked; every failure is a one-line ``error`` naming the file."""
    p = Path(path)
    return parse_yaml(read_text(p, expected, error), str(p), error)


def load_config(path: str | Path) -> Config:
    """Load and validate a vehicle/controller config file."""
    return parse_config(load_yaml(path), source=str(path))


def builtin_config_path() -> Path:
    """The shipped thesis configuration (Cadillac STS corner of Table 4.1 at all four corners)."""
    return Path(__file__).parent / "data" / "sts.yaml"
