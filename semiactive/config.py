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
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, Literal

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


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=False)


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
    ] = "adaptive"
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
    estimator: EstimatorConfig = Field(default_factory=EstimatorConfig)

    @model_validator(mode="after")
    def _lqr_weights(self) -> ControllerConfig:
        if self.kind == "lqr" and self.lqr_accel_weight <= 0.0:
            raise ValueError("lqr_accel_weight must be > 0 (it makes the force weight positive)")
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
        elif "input" in e and e["type"] not in ("value_error",):
            inp = e["input"]
            if not isinstance(inp, Mapping | list):
                msg = f"{msg} (got {inp!r})"
        msg = msg.removeprefix("Value error, ")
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


def read_text(path: Path, expected: str = "a YAML file", error: type[UserError] = UserError) -> str:
    """A text file's contents; a missing, unreadable or not-a-file path is a one-line
    ``error`` naming it (``expected`` says what it should have been)."""
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(f"{path}: file not found") from None
    except IsADirectoryError:
        raise error(f"{path}: is a directory, expected {expected}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise error(f"{path}: cannot read: {exc}") from None


def load_yaml(path: str | Path) -> Any:
    """Read a YAML file, turning every failure into a :class:`ConfigError` naming the file."""
    p = Path(path)
    text = read_text(p, "a YAML file", ConfigError)
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise ConfigError(f"{p}: invalid YAML{where}: {problem}") from None


def load_config(path: str | Path) -> Config:
    """Load and validate a vehicle/controller config file."""
    return parse_config(load_yaml(path), source=str(path))


def builtin_config_path() -> Path:
    """The shipped thesis configuration (Cadillac STS corner of Table 4.1 at all four corners)."""
    return Path(__file__).parent / "data" / "sts.yaml"
