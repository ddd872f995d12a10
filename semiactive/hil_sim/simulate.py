"""Offline closed loop: a control-core controller against the simulated car, no bus.

One control cycle at ``t_k = k dt`` (``dt = 1 / controller.rate_hz``):

1. the sensors sample the plant's true outputs that are due (noise, bias, quantization, rates);
2. the controller runs on those readings only -- never on the true states. Quarter car:
   :class:`~semiactive.control.pipeline.CornerPipeline` with the IMU on the corner's sprung
   mass; full car: :class:`~semiactive.control.pipeline.VehicleController` with the CoG IMU;
3. its current demands become duty commands (what the daemon would send) and the simulated
   amplifier turns them into coil drive currents (gain, offset, timeout fallback of the
   firmware interface's :class:`AmplifierContract`);
4. the plant integrates ``dt`` with the road under each wheel and the manoeuvre accelerations.

The time histories are recorded into flat ``array('d')`` buffers, one C-level ``extend`` per
plant output list and per corner result (cheaper than numpy item assignment or Python rows),
and handed out as numpy arrays in :class:`SimResult`. With ``record_sensors`` the
sensor samples are also kept at their own rates (:class:`SensorLog`), which is what
:func:`run_open_loop` is for (calibration logs: constant-current schedules and pitching).
"""

from __future__ import annotations

import gc
import sys
from array import array
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np
import numpy.typing as npt

from semiactive.config import CORNERS, Config, ScheduleStep
from semiactive.control.damper_map import DamperMap
from semiactive.control.damper_model import DEFAULT_DAMPER_VARIANT, damper_variant
from semiactive.control.pipeline import CornerPipeline, CornerResult, VehicleController
from semiactive.damper_file import damper_map_for
from semiactive.hil_sim.amplifier import SimAmplifier
from semiactive.hil_sim.plant import DamperCharacteristic, FullCar, QuarterCar
from semiactive.hil_sim.roads import RoadTrack, scenario_tracks
from semiactive.hil_sim.scenario import Scenario
from semiactive.hil_sim.sensors import CURRENT, IMU, TRAVEL, WHEEL_LOAD, SensorConfig, SensorSuite

if TYPE_CHECKING:  # metrics pulls in scipy.signal: seconds at start-up the node does not need
    from semiactive.hil_sim import metrics

FloatArray = npt.NDArray[np.float64]
VehicleKind = Literal["quarter", "full"]

CORNER_CHANNELS: tuple[str, ...] = (
    "sprung_accel",  # true corner sprung acceleration [m/s^2]
    "tire_force",  # true dynamic tire force [N]
    "travel",  # true zs - zu [m]
    "rattle_velocity",  # true d/dt travel [m/s]
    "in_contact",  # 1.0 while the tire touches the road
    "damper_force",  # true damper force [N]
    "coil_current",  # true coil current [A]
    "end_stop_force",  # true end-stop (bump stop) force on the sprung mass [N], 0 when free
    "current_command",  # controller output [A]
    "force_demand",  # controller force demand [N] (nan for current controllers)
    "alpha",
    "alpha_f",
    "alpha_s",
    "tire_force_estimate",  # estimator's Ftire [N] (Eq 4.4)
    "road",  # road height under the wheel [m]
)
BODY_CHANNELS: tuple[str, ...] = (
    "heave_accel",
    "roll_rate",
    "pitch_rate",
    "long_accel",
    "lat_accel",
)
_PLANT_CHANNELS = CORNER_CHANNELS[:8]  # copied from the plant each cycle, in this order
_RESULT_CHANNELS = CORNER_CHANNELS[8:14]  # from the CornerResult of each cycle


@dataclass
class SensorLog:
    """Sensor samples at their own rates: ``times[stream]`` [s] and ``values[stream]`` arrays.

    Streams: ``imu`` (columns heave_accel [m/s^2], roll_rate, pitch_rate [rad/s]), ``travel``
    [m], ``wheel_load`` [N] and ``current`` [A] (one column per corner, fl fr rl rr order).
    """

    times: dict[str, FloatArray] = field(default_factory=dict)
    values: dict[str, FloatArray] = field(default_factory=dict)


@dataclass
class SimResult:
    """Time histories of one run: ``t[k] = k dt``, channels of :data:`CORNER_CHANNELS` as
    ``(n, n_corners)`` arrays and :data:`BODY_CHANNELS` as ``(n,)`` arrays."""

    vehicle: VehicleKind
    controller: str
    scenario: str
    dt: float
    t: FloatArray
    corners: tuple[str, ...]
    static_tire_force: FloatArray
    channels: dict[str, FloatArray]
    window: tuple[float, float]
    """Metrics window [s] of the scenario."""
    sensors: SensorLog | None = None

    @property
    def fs(self) -> float:
        return 1.0 / self.dt

    def corner_index(self, corner: str | int) -> int:
        if isinstance(corner, int):
            return corner
        if corner not in self.corners:
            raise ValueError(f"corner {corner!r} not simulated (have {', '.join(self.corners)})")
        return self.corners.index(corner)

    def corner(self, name: str, corner: str | int = 0) -> FloatArray:
        """One corner's channel ``name`` as a 1-D array."""
        return self.channels[name][:, self.corner_index(corner)]

    def window_slice(self, window: tuple[float, float] | None = None) -> tuple[int, int]:
        """Sample range of ``window`` [s] (default: the scenario's metrics window)."""
        start, end = window if window is not None else self.window
        return round(start / self.dt), min(self.t.size, round(end / self.dt) + 1)

    def metrics(
        self, corner: str | int = 0, window: tuple[float, float] | None = None
    ) -> metrics.CornerMetrics:
        """Table 5.1 figures of one corner over ``window`` [s] (default: the scenario's
        metrics window)."""
        from semiactive.hil_sim import metrics

        i0, i1 = self.window_slice(window)
        stop = self.channels.get("end_stop_force")
        return metrics.corner_metrics(
            self.corner("sprung_accel", corner),
            self.corner("tire_force", corner),
            self.corner("travel", corner),
            self.corner("in_contact", corner) > 0.5,
            self.fs,
            i0,
            i1,
            end_stop_force=None if stop is None else stop[:, self.corner_index(corner)],
        )


def with_controller(cfg: Config, kind: str, **changes: object) -> Config:
    """``cfg`` with ``controller.kind = kind`` (and other controller fields changed)."""
    ctl = cfg.controller.model_copy(update={"kind": kind, **changes})
    return cfg.model_copy(update={"controller": ctl})


def corner_road_offsets(cfg: Config, corners: Sequence[str]) -> list[float]:
    """Position of each wheel along the road relative to the front axle [m] (<= 0).

    Rear wheels read the track ``wheelbase`` metres behind the front ones: delay wheelbase / V.
    """
    xs = [cfg.vehicle.corner(c).x for c in corners]
    front = max(cfg.vehicle.corner(c).x for c in CORNERS)
    return [x - front for x in xs]


def corner_tracks(
    cfg: Config, corners: Sequence[str], left: RoadTrack, right: RoadTrack
) -> list[RoadTrack]:
    """The track under each corner: left for y >= 0, right for y < 0 (ISO 8855, y left)."""
    return [left if cfg.vehicle.corner(c).y >= 0.0 else right for c in corners]


def road_heights(
    cfg: Config,
    corners: Sequence[str],
    scenario: Scenario,
    t: FloatArray,
) -> FloatArray:
    """Road height under each wheel [m] at times ``t``: shape ``(t.size, len(corners))``."""
    left, right = scenario_tracks(scenario)
    s = scenario.distance_at(t)
    tracks = corner_tracks(cfg, corners, left, right)
    offsets = corner_road_offsets(cfg, corners)
    return np.column_stack(
        [tr.heights_at(s + off) for tr, off in zip(tracks, offsets, strict=True)]
    )


def _progress(total: int, enabled: bool, desc: str) -> Callable[[int], None]:
    if not enabled:
        return lambda n: None
    from tqdm import tqdm

    bar = tqdm(total=total, desc=desc, unit="step", file=sys.stderr, leave=False)

    def update(n: int) -> None:
        bar.update(n)
        if bar.n >= total:
            bar.close()

    return update


def build_plant(
    cfg: Config,
    vehicle: VehicleKind,
    corner: str = "fl",
    damper: DamperCharacteristic | None = None,
) -> QuarterCar | FullCar:
    """The plant for ``vehicle`` with the true damper (default: the characteristic of
    :data:`~semiactive.control.damper_model.DEFAULT_DAMPER_VARIANT`)."""
    true_damper: DamperCharacteristic = (
        damper if damper is not None else damper_variant(DEFAULT_DAMPER_VARIANT).characteristic()
    )
    amp = cfg.amplifier
    if vehicle == "quarter":
        return QuarterCar(
            cfg.vehicle.corner(corner), true_damper, amp.coil_time_constant, amp.max_current
        )
    return FullCar(cfg.vehicle, true_damper, amp.coil_time_constant, amp.max_current)


def simulate(
    cfg: Config,
    scenario: Scenario,
    vehicle: VehicleKind | None = None,
    *,
    controller: str | None = None,
    corner: str = "fl",
    damper: DamperCharacteristic | None = None,
    damper_map: DamperMap | None = None,
    sensor_config: SensorConfig | None = None,
    record_sensors: bool = False,
    progress: bool = False,
    actuation_delay: int = 0,
    plant_cfg: Config | None = None,
    true_state_reference: bool = False,
) -> SimResult:
    """Run ``cfg.controller`` (or ``controller`` kind) over ``scenario`` on the model.

    ``vehicle`` defaults to the scenario's; a quarter car simulates ``corner`` of the config.
    ``damper`` is the true damper of the plant (default: the analytic model behind the default
    map), ``damper_map`` the controller's map (default: the config's).

    Perturbations the controller is not told about (robustness studies):
    ``actuation_delay`` holds each cycle's current commands back by that many control periods
    before the amplifier gets them (latency between sampling and actuation), and ``plant_cfg``
    builds the plant from another vehicle (e.g. a heavier body) while the controller keeps
    ``cfg``.

    ``true_state_reference`` replaces the control pipeline by the oracle
    :class:`~semiactive.hil_sim.reference.TrueStateLQR` of each corner, fed the plant's true
    corner states and the road height under the wheel (the clipped-optimal reference of the
    ride bound; on the full car one quarter-car LQR per corner; sensors still run, unused).
    """
    if actuation_delay < 0:
        raise ValueError(f"actuation_delay must be >= 0 cycles (got {actuation_delay})")
    kind: VehicleKind = vehicle or scenario.vehicle
    if controller is not None:
        cfg = with_controller(cfg, controller)
    dt = 1.0 / cfg.controller.rate_hz
    n = max(1, round(scenario.total_duration / dt))
    t = np.arange(n + 1, dtype=np.float64) * dt
    corners: tuple[str, ...] = (corner,) if kind == "quarter" else CORNERS
    nc = len(corners)
    dmap = damper_map if damper_map is not None else damper_map_for(cfg)

    plant = build_plant(plant_cfg or cfg, kind, corner, damper)
    amp = SimAmplifier(cfg.amplifier, corners)
    suite = SensorSuite(
        sensor_config or SensorConfig(),
        nc,
        np.random.default_rng(np.random.SeedSequence(scenario.seed).spawn(3)[2]),
    )
    road = road_heights(cfg, corners, scenario, t).tolist()
    ax_arr, ay_arr = scenario.acceleration_inputs(t)
    ax, ay = ax_arr.tolist(), ay_arr.tolist()

    # The histories grow in flat arrays of doubles, a whole row per call (a C copy of the
    # plant's output lists, no Python object kept per value), viewed as numpy arrays at the end.
    plant_rec = array("d")
    result_rec = array("d")
    body_rec = array("d")
    log = _SensorRecorder(nc) if record_sensors else None

    if true_state_reference:
        control = _true_state_control(cfg, corners, dmap, dt, plant, road)
    elif kind == "quarter":
        pipe = CornerPipeline(
            cfg.vehicle.corner(corner), cfg.controller, dmap, dt, cfg.amplifier.coil_time_constant
        )

        def control(tk: float, fresh: bool) -> list[CornerResult]:
            return [pipe.step(suite.heave_accel, suite.travel[0], tk, fresh)]

    else:
        vc = VehicleController(cfg, dmap, dt)
        # the VEHICLE_SPEED the car reports (the scenario's speed), for the wheelbase preview
        speeds = scenario.speed_at(t).tolist()

        def control(tk: float, fresh: bool) -> list[CornerResult]:
            return vc.step(
                suite.heave_accel,
                suite.roll_rate,
                suite.pitch_rate,
                suite.travel,
                tk,
                speeds[round(tk / dt)],
                fresh,
            )

    tick = _progress(n, progress, f"{cfg.controller.kind} {kind}")
    chunk = 1000
    drive = amp.drive
    step = plant.step
    update = suite.update
    record_plant = plant_rec.extend
    record_result = result_rec.extend
    record_body = body_rec.extend
    width = len(_RESULT_CHANNELS)
    span = width * nc
    # commands in flight between the controller and the amplifier (latency perturbation)
    in_flight: deque[list[float]] = deque()
    # The loop allocates and frees many small containers per cycle but makes no reference
    # cycles: the cyclic collector's passes would cost time and find nothing.
    gc_was_enabled = gc.isenabled()
    gc.disable()
    try:
        for k in range(n):
            tk = k * dt
            flags = update(tk, plant)
            if log is not None:
                log.add(tk, flags, suite)
            # a cycle without a new IMU or travel sample holds the last ones (as the daemon
            # does): the estimator is told, so it predicts instead of re-using them
            for r in control(tk, bool(flags & (IMU | TRAVEL))):  # in _RESULT_CHANNELS order
                record_result(
                    (r.current, r.force_demand, r.alpha, r.alpha_f, r.alpha_s, r.state.tire_force)
                )
            # in the order of _PLANT_CHANNELS
            record_plant(plant.corner_accel)
            record_plant(plant.tire_force)
            record_plant(plant.travel)
            record_plant(plant.rattle_velocity)
            record_plant(plant.in_contact)
            record_plant(plant.damper_force)
            record_plant(plant.coil_current)
            record_plant(plant.end_stop_force)
            record_body((plant.heave_accel, plant.roll_rate, plant.pitch_rate))
            # result_rec[-span::width]: this cycle's current command of each corner
            command: Sequence[float] = result_rec[-span::width]
            if actuation_delay:
                in_flight.append(list(command))
                # until the first command has arrived the amplifier holds it (settled start)
                command = in_flight.popleft() if len(in_flight) > actuation_delay else in_flight[0]
            step(dt, road[k + 1], drive(tk, command), ax[k + 1], ay[k + 1])
            if k % chunk == chunk - 1:
                tick(chunk)
        tick(n % chunk)
    finally:
        if gc_was_enabled:
            gc.enable()

    p_arr = np.frombuffer(plant_rec, dtype=float).reshape(n, len(_PLANT_CHANNELS), nc)
    r_arr = np.frombuffer(result_rec, dtype=float).reshape(n, nc, width)
    b_arr = np.frombuffer(body_rec, dtype=float).reshape(n, 3)
    channels: dict[str, FloatArray] = {}
    for i, name in enumerate(_PLANT_CHANNELS):
        channels[name] = p_arr[:, i, :].copy()
    for i, name in enumerate(_RESULT_CHANNELS):
        channels[name] = r_arr[:, :, i].copy()
    channels["road"] = np.array(road[:n], dtype=float)
    for i, name in enumerate(("heave_accel", "roll_rate", "pitch_rate")):
        channels[name] = b_arr[:, i].copy()
    channels["long_accel"] = ax_arr[:n]
    channels["lat_accel"] = ay_arr[:n]
    return SimResult(
        vehicle=kind,
        controller=cfg.controller.kind,
        scenario=scenario.name,
        dt=dt,
        t=t[:n],
        corners=corners,
        static_tire_force=np.array(plant.static_tire_force, dtype=float),
        channels=channels,
        window=scenario.metrics_window(),
        sensors=log.finish() if log is not None else None,
    )


def _true_state_control(
    cfg: Config,
    corners: Sequence[str],
    dmap: DamperMap,
    dt: float,
    plant: QuarterCar | FullCar,
    road: list[list[float]],
) -> Callable[[float, bool], list[CornerResult]]:
    """The oracle's control step: each corner's true ``zs, zs', zu, zu'`` (``zs = travel + zu``
    at the corner) and the road under its wheel (``fresh``, the sensors' flag, is unused: the
    oracle reads the plant)."""
    from semiactive.hil_sim.reference import TrueStateLQR

    tau = cfg.amplifier.coil_time_constant
    refs = [TrueStateLQR(cfg.vehicle.corner(c), cfg.controller, dmap, dt, tau) for c in corners]
    p = plant
    acc, ft = p.corner_accel, p.tire_force

    if isinstance(p, QuarterCar):
        q = p

        def control(tk: float, fresh: bool = True) -> list[CornerResult]:
            zr = road[round(tk / dt)][0]
            return [refs[0].step(q.zs, q.vs, q.zu, q.vu, zr, acc[0], ft[0])]

        return control

    travel, rattle, zu, vu = p.travel, p.rattle_velocity, p.zu, p.vu

    def control_full(tk: float, fresh: bool = True) -> list[CornerResult]:
        zr = road[round(tk / dt)]
        return [
            ref.step(travel[k] + zu[k], rattle[k] + vu[k], zu[k], vu[k], zr[k], acc[k], ft[k])
            for k, ref in enumerate(refs)
        ]

    return control_full


class _SensorRecorder:
    """Appends the sensor samples that became due (at their own rates)."""

    def __init__(self, n_corners: int) -> None:
        self.t: dict[str, list[float]] = {s: [] for s in ("imu", "travel", "wheel_load", "current")}
        self.v: dict[str, list[list[float]]] = {s: [] for s in self.t}
        self.nc = n_corners

    def add(self, t: float, flags: int, suite: SensorSuite) -> None:
        if flags & IMU:
            self.t["imu"].append(t)
            self.v["imu"].append([suite.heave_accel, suite.roll_rate, suite.pitch_rate])
        if flags & TRAVEL:
            self.t["travel"].append(t)
            self.v["travel"].append(list(suite.travel))
        if flags & WHEEL_LOAD:
            self.t["wheel_load"].append(t)
            self.v["wheel_load"].append(list(suite.wheel_load))
        if flags & CURRENT:
            self.t["current"].append(t)
            self.v["current"].append(list(suite.current))

    def finish(self) -> SensorLog:
        width = {"imu": 3, "travel": self.nc, "wheel_load": self.nc, "current": self.nc}
        return SensorLog(
            times={s: np.array(v, dtype=float) for s, v in self.t.items()},
            values={s: np.array(v, dtype=float).reshape(-1, width[s]) for s, v in self.v.items()},
        )


def run_open_loop(
    cfg: Config,
    scenario: Scenario,
    schedule: Sequence[ScheduleStep] | Sequence[tuple[float, float]],
    *,
    vehicle: VehicleKind = "full",
    damper: DamperCharacteristic | None = None,
    sensor_config: SensorConfig | None = None,
    progress: bool = False,
) -> SimResult:
    """Drive the car with a constant-current schedule and record the sensors at their rates.

    ``schedule`` is a list of ``(current [A], duration [s])`` steps (or
    :class:`~semiactive.config.ScheduleStep`), repeated, applied to every corner through the
    control core's ``current_schedule`` controller, the amplifier and the coil lag. The
    scenario's manoeuvres (e.g. ``scenarios/pitching.yaml``, the periodic accelerating and
    braking of section 5.3) excite the suspension. ``result.sensors`` holds IMU, travel,
    wheel-load and amplifier-current samples; ``result.channels`` the true histories
    (``damper_force``, ``rattle_velocity`` ... for checking a damper fit).
    """
    steps = [
        s if isinstance(s, ScheduleStep) else ScheduleStep(current=s[0], duration=s[1])
        for s in schedule
    ]
    if not steps:
        raise ValueError("the current schedule is empty")
    cfg = with_controller(cfg, "current_schedule", schedule=steps)
    return simulate(
        cfg,
        scenario,
        vehicle,
        damper=damper,
        sensor_config=sensor_config,
        record_sensors=True,
        progress=progress,
    )
