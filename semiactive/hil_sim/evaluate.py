"""One simulation run as a pure task: a :class:`RunSpec` in, a flat row of metrics out.

This is the unit of work of the passive front (``semiactive sim front``) and of campaigns
(``semiactive sim campaign``): everything that decides a run's outcome is in the spec
(scenario, vehicle, true damper, controller preset and its setting, seed, perturbations), so
a run can be executed anywhere (a worker process, another machine) and its result stored under
the spec's hash (:meth:`RunSpec.key`).

Controller presets (:data:`CONTROLLER_PRESETS`) name what a user can pick:

* the passive settings of the front: ``constant_current`` (setting = current [A]) and
  ``linear`` (setting = damping c [N s/m]: the MR damper emulating ``F = -c v`` through the
  inverse map);
* ``passive`` (the config's ``passive_current``, 2 A: the thesis's Table 5.1 baseline);
* ``clipped_optimal_reference``: the oracle of the ride bound (the clipped LQR on the true
  states of a quarter car, :mod:`semiactive.hil_sim.reference`; not a product controller);
* every other controller kind of :class:`~semiactive.config.ControllerConfig` under its own
  name with the shipped settings (``clipped_optimal`` is the default law), ``adaptive_thesis``
  (Eq 4.10/4.11 with the delay compensation of docs/control.md, the same as ``adaptive``),
  ``adaptive_thesis_literal`` (Eq 4.10/4.11 with both leads 0; old name ``adaptive_literal``) and
  ``adaptive_kalman`` (Eq 4.10/4.11 on the Kalman estimator with the coil lag inverted, no
  leads: the derived alternative to the empirical leads).

Perturbations (:class:`Perturbation`) the controller is never told about: latency between
sampling and actuation, sensor noise scale, IMU/travel sample rate, sprung mass scale of the
plant, and the true damper's force relative to the controller's map.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field, fields, replace
from itertools import pairwise
from pathlib import Path
from typing import Any, get_args

import numpy as np

from semiactive import __version__
from semiactive.config import (
    CORNERS,
    Config,
    ControllerConfig,
    builtin_config_path,
    load_config,
    range_problem,
)
from semiactive.hil_sim.plant import DamperCharacteristic
from semiactive.hil_sim.scenario import (
    ProfileSegment,
    Scenario,
    ScenarioError,
    load_scenario,
    resolve_scenario_path,
)
from semiactive.hil_sim.sensors import SensorConfig, StreamConfig
from semiactive.hil_sim.simulate import SimResult, VehicleKind, simulate, with_controller

Row = dict[str, float | str]

VEHICLES: tuple[VehicleKind, ...] = ("quarter", "full")


MAX_SCALE = 100.0
"""Largest factor (and 1 / smallest) of ``sprung_mass_scale`` and ``map_scale``."""


@dataclass(frozen=True)
class Perturbation:
    """What differs between the car the controller was designed for and the one it drives."""

    latency: float = 0.0
    """Delay between sampling and actuation [s], rounded to whole control periods."""
    noise_scale: float = 1.0
    """Factor on every sensor's noise rms (0 = noise-free, bias and quantization kept)."""
    sensor_rate_hz: float | None = None
    """IMU and travel sample rate [Hz]; None = the CAN matrix's 1 kHz."""
    sprung_mass_scale: float = 1.0
    """Factor on every corner's sprung mass (and the body inertias) of the plant only."""
    map_scale: float = 1.0
    """True damper force / the force of the controller's (nominal) map."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.latency) and self.latency >= 0.0):
            raise ValueError(f"perturbation latency must be >= 0 s (got {self.latency})")
        if not (math.isfinite(self.noise_scale) and self.noise_scale >= 0.0):
            raise ValueError(f"perturbation noise_scale must be >= 0 (got {self.noise_scale})")
        rate = self.sensor_rate_hz
        if rate is not None and not (math.isfinite(rate) and rate > 0.0):
            raise ValueError(f"perturbation sensor_rate_hz must be > 0 Hz (got {rate})")
        for name in ("latency", "noise_scale", "sensor_rate_hz"):
            value = getattr(self, name)
            problem = None if value is None else range_problem(f"perturbation.{name}", value)
            if problem is not None:  # issue 25 item 8: a latency of 1e9 s, noise x1e300
                raise ValueError(f"perturbation {name}: {problem}")
        for name in ("sprung_mass_scale", "map_scale"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"perturbation {name} must be > 0 (got {value})")
            if not 1.0 / MAX_SCALE <= value <= MAX_SCALE:
                # a hundredfold error is a different car, not a perturbation (and far beyond,
                # the sensors' quantisation of the forces overflows)
                raise ValueError(
                    f"perturbation {name} must be within {1.0 / MAX_SCALE:g}..{MAX_SCALE:g} "
                    f"(got {value:g})"
                )

    def is_nominal(self) -> bool:
        return self == Perturbation()

    def label(self) -> str:
        """Short text of what differs from nominal (``nominal`` if nothing)."""
        changed = [
            f"{f.name}={getattr(self, f.name):g}"
            for f in fields(self)
            if getattr(self, f.name) != f.default
        ]
        return ",".join(changed) or "nominal"

    def changes_plant(self) -> bool:
        """True if the plant itself differs (a passive damper feels it too)."""
        return self.sprung_mass_scale != 1.0 or self.map_scale != 1.0


@dataclass(frozen=True)
class RunSpec:
    """Everything that decides one simulation run (JSON-able, hashable)."""

    scenario: str
    """Scenario name in scenarios/ or a YAML path."""
    vehicle: str
    """``quarter`` or ``full``."""
    damper: str
    """True damper variant (``semiactive.control.damper_model``), or ``default``."""
    controller: str
    """Preset name (:data:`CONTROLLER_PRESETS`)."""
    setting: float | None
    """The preset's parameter (current [A], damping [N s/m]) or None."""
    seed: int
    """Seed of the road and the sensor noise (replaces the scenario's)."""
    perturbation: Perturbation = field(default_factory=Perturbation)
    config: str | None = None
    """Vehicle/controller config path; None = the shipped config/sts.yaml."""
    corner: str = "all"
    """Corner whose metrics are reported; ``all`` pools the corners of a full car (RMS over
    the corners' RMS values); a quarter car always simulates the config's fl corner unless a
    corner is named."""

    def __post_init__(self) -> None:
        if self.vehicle not in VEHICLES:
            raise ValueError(f"vehicle must be quarter or full (got {self.vehicle!r})")
        if self.controller not in CONTROLLER_PRESETS:
            raise ValueError(
                f"unknown controller preset {self.controller!r}: expected one of "
                + ", ".join(sorted(CONTROLLER_PRESETS))
            )
        if self.corner != "all" and self.corner not in CORNERS:
            raise ValueError(f"corner must be all, fl, fr, rl or rr (got {self.corner!r})")
        needs = _PRESET_SETTING.get(self.controller)
        if needs is not None and self.setting is None:
            raise ValueError(f"controller preset {self.controller!r} needs a setting ({needs})")
        if self.setting is not None and not math.isfinite(self.setting):
            raise ValueError(f"setting must be a finite number (got {self.setting})")
        quantity = _SETTING_RANGE.get(self.controller)
        if quantity is not None and self.setting is not None:
            problem = range_problem(quantity, self.setting)
            if problem is not None:  # issue 25 item 8: a constant current of 1e9 A
                raise ValueError(f"{self.controller} setting: {problem}")
        problem = range_problem("run seed", self.seed)
        if problem is not None:  # a negative seed failed every run of a campaign, exit 0
            raise ValueError(f"seed: {problem}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RunSpec:
        d = dict(data)
        pert = d.pop("perturbation", None) or {}
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"unknown run spec keys: {', '.join(unknown)}")
        return cls(perturbation=Perturbation(**pert), **d)

    def batch_key(self) -> str | None:
        """Runs with the same key share a road, a seed, a car, a damper and a perturbation and
        have a controller the batched simulator implements (:mod:`.batch`): a campaign sends
        them to a worker together. None: a controller it lacks (the run goes alone)."""
        from semiactive.hil_sim.batch_layout import CONTROLLER_IDS

        if self.controller not in CONTROLLER_IDS:
            return None
        d = self.to_dict()
        del d["controller"], d["setting"]
        return json.dumps(d, sort_keys=True, default=str)

    def key(self) -> str:
        """sha256 of the canonical JSON of the spec, the package version, the code and the
        contents of the files the run reads (scenario, its road files, config): an edited
        scenario or a changed controller never reuses a stored row (docs/campaign.md)."""
        text = json.dumps(
            {
                "spec": self.to_dict(),
                "version": __version__,
                "code": code_digest(),
                "inputs": input_digest(self.scenario, self.config),
            },
            sort_keys=True,
            default=str,
        )
        return hashlib.sha256(text.encode("utf-8")).hexdigest()


# ---------------------------------------------------------------------------------------------
# what a run's result depends on besides its spec


@functools.lru_cache(maxsize=1)
def code_digest() -> str:
    """sha256 over the package's Python sources (once per process): the code that computes a
    row is part of its key, so a store never answers for code that has changed since."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()


@functools.lru_cache(maxsize=4096)
def _file_digest(path: str, mtime_ns: int, size: int) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def file_digest(path: Path) -> str:
    """sha256 of a file's bytes (cached per path, mtime and size); ``missing`` if unreadable."""
    try:
        st = path.stat()
        return _file_digest(str(path.resolve()), st.st_mtime_ns, st.st_size)
    except OSError:
        return "missing"


@functools.lru_cache(maxsize=1024)
def _scenario_files(path: str, mtime_ns: int) -> tuple[str, ...]:
    try:
        scenario = load_scenario(path)
    except Exception:  # an unloadable scenario fails in its run, with its own message
        return (path,)
    profiles = [
        str(scenario.profile_path(seg))
        for seg in scenario.road.segments
        if isinstance(seg, ProfileSegment)
    ]
    return (path, *profiles)


def input_digest(scenario: str, config: str | None) -> str:
    """Digest of the scenario file, the road files it reads and the config file."""
    try:
        spath = resolve_scenario_path(scenario)
        files = list(_scenario_files(str(spath), spath.stat().st_mtime_ns))
    except (OSError, ScenarioError):
        files = [scenario]
    files.append(str(config or builtin_config_path()))
    h = hashlib.sha256()
    for f in files:
        h.update(f.encode())
        h.update(file_digest(Path(f)).encode())
    return h.hexdigest()


# ---------------------------------------------------------------------------------------------
# controller presets


def _kind(kind: str) -> Callable[[Config, float | None], Config]:
    def apply(cfg: Config, setting: float | None) -> Config:
        return with_controller(cfg, kind)

    return apply


def _constant_current(cfg: Config, setting: float | None) -> Config:
    return with_controller(cfg, "constant_current", constant_current=float(setting or 0.0))


def _linear(cfg: Config, setting: float | None) -> Config:
    return with_controller(cfg, "linear", linear_damping=float(setting or 0.0))


def _adaptive_literal(cfg: Config, setting: float | None) -> Config:
    adaptive = cfg.controller.adaptive.model_copy(
        update={"handling_lead": 0.0, "velocity_lead": 0.0}
    )
    return with_controller(cfg, "adaptive", adaptive=adaptive)


def _adaptive_kalman(cfg: Config, setting: float | None) -> Config:
    """Eq 4.10/4.11 on the Kalman states with the coil lag inverted instead of the empirical
    leads (docs/control.md, "Derived compensation with the Kalman states")."""
    ctl = cfg.controller
    adaptive = ctl.adaptive.model_copy(update={"handling_lead": 0.0, "velocity_lead": 0.0})
    estimator = ctl.estimator.model_copy(update={"kind": "kalman"})
    return with_controller(
        cfg, "adaptive", adaptive=adaptive, estimator=estimator, coil_compensation="inverse"
    )


REFERENCE_PRESET = "clipped_optimal_reference"
"""The oracle of the ride bound (hil_sim.reference): the clipped LQR on the TRUE states;
setting = its tire weight ``lqr_tire_weight`` [1/N^2]; None = the weight whose (active) LQR has
the tire force of a 2000 N s/m linear damper (analysis.ride_bound.reference_tire_weight)."""


def _clipped_optimal_reference(cfg: Config, setting: float | None) -> Config:
    """The LQR (tire weight ``setting``, else matched to the 2000 N s/m compromise; the config's
    travel weight) with the exact inverse of the coil lag: the best the actuator allows a law
    that knows the state."""
    if setting is None:
        from semiactive.analysis.ride_bound import reference_tire_weight

        ctl = cfg.controller
        setting = reference_tire_weight(
            cfg.vehicle.corner("fl"), travel_weight=ctl.lqr_travel_weight
        )
    if not setting > 0.0:
        raise ValueError(f"{REFERENCE_PRESET} needs a tire weight > 0 1/N^2 (got {setting})")
    return with_controller(
        cfg, "lqr", lqr_accel_weight=1.0, lqr_tire_weight=float(setting),
        coil_compensation="inverse",
    )  # fmt: skip


_CONTROLLER_KINDS: tuple[str, ...] = get_args(ControllerConfig.model_fields["kind"].annotation)


def _clipped_optimal_preview(cfg: Config, setting: float | None) -> Config:
    """The default law with the wheelbase preview (full car: the rear corners use the road the
    front corners crossed, docs/control.md "Wheelbase preview")."""
    co = cfg.controller.clipped_optimal.model_copy(update={"preview": True})
    return with_controller(cfg, "clipped_optimal", clipped_optimal=co)


def _adaptive_thesis(cfg: Config, setting: float | None) -> Config:
    """Eq 4.10/4.11 with the delay compensation of docs/control.md (the config's leads)."""
    return with_controller(cfg, "adaptive")


CONTROLLER_PRESETS: dict[str, Callable[[Config, float | None], Config]] = {
    **{k: _kind(k) for k in _CONTROLLER_KINDS if k not in ("current_schedule",)},
    "constant_current": _constant_current,
    "clipped_optimal_preview": _clipped_optimal_preview,
    "adaptive_thesis": _adaptive_thesis,
    "adaptive_thesis_literal": _adaptive_literal,
    # the names of earlier rounds, kept for stored campaigns and scripts
    "adaptive_literal": _adaptive_literal,
    "adaptive_kalman": _adaptive_kalman,
    REFERENCE_PRESET: _clipped_optimal_reference,
}
if "linear" in _CONTROLLER_KINDS:
    CONTROLLER_PRESETS["linear"] = _linear

_SETTING_RANGE: dict[str, str] = {
    "constant_current": "run setting: current",
    "linear": "run setting: damping",
}
"""The :data:`semiactive.config.PHYSICAL_RANGES` quantity of a preset's setting."""

_PRESET_SETTING: dict[str, str] = {
    "constant_current": "coil current [A]",
    "linear": "damping [N s/m]",
}

PASSIVE_PRESETS: tuple[str, ...] = ("constant_current", "linear")
"""The presets that are passive dampers (the front's settings)."""


# ---------------------------------------------------------------------------------------------
# building a run


def load_spec_config(spec: RunSpec) -> Config:
    return load_config(spec.config or builtin_config_path())


def spec_scenario(spec: RunSpec) -> Scenario:
    scenario = load_scenario(spec.scenario)
    return scenario.model_copy(update={"seed": int(spec.seed)})


class ScaledDamper:
    """A true damper whose force is ``scale`` times another's (map error perturbation); a
    stateful (hysteretic) damper keeps advancing its own state."""

    def __init__(self, damper: DamperCharacteristic, scale: float) -> None:
        self.scaled_damper = damper
        """The damper whose force is scaled (the batched kernel reads its model)."""
        self._force = damper.force
        self.scale = float(scale)
        advance = getattr(damper, "advance", None)
        if callable(advance):
            self.advance = advance

    def force(self, rattle_velocity: float, current: float) -> float:
        return self.scale * self._force(rattle_velocity, current)


def _damper_pair(name: str, cfg: Config) -> tuple[DamperCharacteristic | None, Any]:
    """(true damper, controller's map) of a variant; ``default`` = the config's map and the
    simulator's default model."""
    if name == "default":
        return None, None
    from semiactive.control import damper_model

    variant = damper_model.damper_variant(name)
    return variant.characteristic(), variant.nominal_map()


def _scaled_vehicle(cfg: Config, scale: float) -> Config:
    if scale == 1.0:
        return cfg
    v = cfg.vehicle
    corners = {
        name: c.model_copy(update={"sprung_mass": c.sprung_mass * scale})
        for name, c in v.corners.items()
    }
    body = v.body.model_copy(
        update={
            "roll_inertia": v.body.roll_inertia * scale,
            "pitch_inertia": v.body.pitch_inertia * scale,
        }
    )
    vehicle = v.model_copy(update={"corners": corners, "body": body})
    return cfg.model_copy(update={"vehicle": vehicle})


def _sensor_config(p: Perturbation) -> SensorConfig:
    base = SensorConfig()

    def stream(s: StreamConfig, fast: bool) -> StreamConfig:
        rate = p.sensor_rate_hz if (fast and p.sensor_rate_hz is not None) else s.rate_hz
        return replace(s, rate_hz=rate, noise_rms=s.noise_rms * p.noise_scale)

    return SensorConfig(
        accel=stream(base.accel, True),
        gyro=stream(base.gyro, True),
        travel=stream(base.travel, True),
        wheel_load=stream(base.wheel_load, False),
        current=stream(base.current, False),
    )


def simulation_args(
    spec: RunSpec, cfg: Config | None = None, scenario: Scenario | None = None
) -> dict[str, Any]:
    """The arguments of the ``simulate()`` call of ``spec`` (``cfg``/``scenario``: the spec's,
    already loaded), as keywords (``cfg``, ``scenario``, ``vehicle``, ...)."""
    cfg = cfg if cfg is not None else load_spec_config(spec)
    ctl_cfg = CONTROLLER_PRESETS[spec.controller](cfg, spec.setting)
    scenario = scenario if scenario is not None else spec_scenario(spec)
    p = spec.perturbation
    true_damper, dmap = _damper_pair(spec.damper, cfg)
    if p.map_scale != 1.0:
        if true_damper is None:
            from semiactive.control.damper_model import MRDamperCharacteristic

            true_damper = MRDamperCharacteristic()
        true_damper = ScaledDamper(true_damper, p.map_scale)
    delay = round(p.latency * ctl_cfg.controller.rate_hz)
    corner = "fl" if spec.corner == "all" else spec.corner
    return {
        "cfg": ctl_cfg,
        "scenario": scenario,
        "vehicle": spec.vehicle,
        "corner": corner,
        "damper": true_damper,
        "damper_map": dmap,
        "sensor_config": _sensor_config(p),
        "actuation_delay": delay,
        "plant_cfg": _scaled_vehicle(cfg, p.sprung_mass_scale),
    }


def run_simulation(spec: RunSpec) -> SimResult:
    """Simulate ``spec`` and return the time histories."""
    args = simulation_args(spec)
    return simulate(
        args.pop("cfg"),
        args.pop("scenario"),
        **args,
        true_state_reference=spec.controller == REFERENCE_PRESET,
    )


# ---------------------------------------------------------------------------------------------
# metrics


def segment_windows(scenario: Scenario) -> list[tuple[float, float]]:
    """Time window [s] of each road segment, cut to the scenario's metrics window."""
    start, end = scenario.metrics_window()
    t = np.linspace(0.0, scenario.total_duration, max(2, round(scenario.total_duration * 1000)))
    s = scenario.distance_at(t)
    bounds = np.cumsum([0.0, *scenario.segment_lengths()])
    out: list[tuple[float, float]] = []
    for a, b in pairwise(bounds):
        ta = float(np.interp(a, s, t))
        tb = float(np.interp(b, s, t))
        out.append((max(ta, start), min(tb, end)))
    return out


def _pooled(values: list[float], how: str) -> float:
    if how == "max":
        return max(values)
    if how == "sum":
        return float(sum(values))
    return math.sqrt(sum(v * v for v in values) / len(values))


_POOL = {
    "accel_peak": "max",
    "tire_force_peak": "max",
    "travel_max": "max",
    "end_stop_force_peak": "max",
    "lift_off_time": "sum",
    "end_stop_time": "sum",
}


REAR_CORNERS: tuple[str, ...] = ("rl", "rr")
"""The full car's rear corners: their pooled metrics are the ``rear_<metric>`` columns (the
corners a wheelbase preview helps)."""


def result_metrics(
    res: SimResult, corner: str | tuple[str, ...], window: tuple[float, float]
) -> dict[str, float]:
    """Table 5.1 metrics over ``window`` [s], of one corner, pooled over all (``"all"``) or over
    a tuple of corners."""
    names: tuple[str | int, ...]
    if isinstance(corner, tuple):
        names = corner
    else:
        names = res.corners if corner == "all" else (corner if res.vehicle == "full" else 0,)
    per = [res.metrics(c, window).as_dict() for c in names]
    return {k: _pooled([p[k] for p in per], _POOL.get(k, "rms")) for k in per[0]}


def evaluate(spec: RunSpec) -> Row:
    """Run ``spec``; the row has the whole metrics window's figures and, for a road of several
    segments, ``seg{k}_<metric>`` per segment. A run that blows up gives NaN metrics."""
    return metrics_row(spec, run_simulation(spec), spec_scenario(spec))


ALPHA_CONTROLLERS: tuple[str, ...] = ("adaptive", "clipped_optimal")
"""Controller (preset) prefixes whose row carries ``alpha_mean`` (the adaptation parameter, or
the default law's gain blend)."""


def metrics_row(spec: RunSpec, res: SimResult, scenario: Scenario) -> Row:
    """The row of :func:`evaluate` from the run's histories ``res`` on ``scenario``."""
    row: Row = {}
    whole = result_metrics(res, spec.corner, scenario.metrics_window())
    row.update(whole)
    if res.vehicle == "full" and spec.corner == "all":
        rear = result_metrics(res, REAR_CORNERS, scenario.metrics_window())
        row.update({f"rear_{name}": value for name, value in rear.items()})
    windows = segment_windows(scenario)
    if len(windows) > 1:
        for k, w in enumerate(windows):
            if w[1] - w[0] < 0.5:  # a segment outside the metrics window (or too short)
                continue
            for name, value in result_metrics(res, spec.corner, w).items():
                row[f"seg{k}_{name}"] = value
    cmd = res.channels["current_command"]
    row["current_mean"] = float(np.mean(cmd))
    if spec.controller.startswith(ALPHA_CONTROLLERS):
        row["alpha_mean"] = float(np.mean(res.channels["alpha"]))
    return row


def run_row(spec: RunSpec) -> Row:
    """``evaluate`` with the spec's fields and a status: what a campaign stores per run."""
    row: Row = {"key": spec.key(), **_flat_spec(spec)}
    try:
        metrics_row = evaluate(spec)
    except Exception as exc:  # a failing run is data, not the end of a campaign
        row["status"] = "failed"
        row["error"] = f"{type(exc).__name__}: {exc}"
        return row
    bad = [k for k, v in metrics_row.items() if isinstance(v, float) and not math.isfinite(v)]
    row.update(metrics_row)
    row["status"] = "failed" if bad else "ok"
    row["error"] = f"non-finite metrics: {', '.join(bad)}" if bad else ""
    return row


def _flat_spec(spec: RunSpec) -> dict[str, float | str]:
    """The spec as flat columns (``perturbation_<field>``), the campaign table's layout."""
    out: dict[str, float | str] = {}
    for k, v in spec.to_dict().items():
        if isinstance(v, dict):
            for sub, x in v.items():
                out[f"{k}_{sub}"] = math.nan if x is None else x
        else:
            out[k] = "" if v is None else v
    return out


def row_perturbation(row: Mapping[str, Any]) -> Perturbation:
    """The :class:`Perturbation` of a flat row (``perturbation_<field>`` columns; missing or
    null = nominal)."""
    values: dict[str, Any] = {}
    for f in fields(Perturbation):
        v = row.get(f"perturbation_{f.name}")
        if v is None or (isinstance(v, float) and math.isnan(v)):
            continue
        values[f.name] = float(v)
    return Perturbation(**values)
