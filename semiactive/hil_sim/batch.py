"""Many simulation runs at once: the compiled twin of :func:`~.simulate.simulate` (numba).

:func:`simulate_batch` takes the arguments of ``simulate()`` for N runs (:class:`BatchRun`:
any mix of settings, seeds, roads, vehicles, dampers) and returns the same :class:`SimResult`
per run, computed by :mod:`.batch_kernel` where it implements the run (:func:`kernel_reason`
says why not: a controller it has no law for, the Kalman estimator under a law other than
``clipped_optimal``, the wheelbase preview, an unknown damper type) and
by the reference ``simulate()`` otherwise -- and for every run when numba is not installed
(``pip install semiactive`` without the ``sim`` extra still works, only slower).
:func:`evaluate_many` is the campaign's form: :class:`~.evaluate.RunSpec` in, metrics rows out,
the same rows as :func:`~.evaluate.evaluate` (the same metric code on the same arrays).

The kernel's parameters are read from the very objects the reference builds (the estimator's
coefficients, the map's lists, the damper's constants), so there is one definition of every
number; the standard-normal numbers of the sensors are drawn here from the same generator in
the same blocks as :class:`~.sensors.SensorSuite` does, and handed to the kernel.

Memory: the kernel records only the ``channels`` asked for (the metrics need six), and
:func:`evaluate_many` runs at most :data:`MAX_BATCH_FLOATS` recorded numbers at a time.
"""

from __future__ import annotations

import inspect
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from semiactive.config import CORNERS, Config
from semiactive.control.damper_map import DamperMap
from semiactive.control.damper_model import (
    DEFAULT_DAMPER_VARIANT,
    HystereticMRDamper,
    MRDamperCharacteristic,
    damper_variant,
)
from semiactive.control.estimator import CornerEstimator
from semiactive.control.filters import LowpassDerivatives
from semiactive.damper_file import damper_map_for
from semiactive.hil_sim import batch_layout as L
from semiactive.hil_sim.plant import DamperCharacteristic
from semiactive.hil_sim.scenario import Scenario
from semiactive.hil_sim.sensors import _NOISE_BLOCK, SensorConfig, StreamConfig
from semiactive.hil_sim.simulate import (
    CORNER_CHANNELS,
    SimResult,
    VehicleKind,
    road_heights,
    simulate,
    with_controller,
)

FloatArray = npt.NDArray[np.float64]

METRIC_CHANNELS: tuple[str, ...] = (
    "sprung_accel",
    "tire_force",
    "travel",
    "in_contact",
    "end_stop_force",
    "current_command",
)
"""What :func:`~.evaluate.evaluate` reads of a run (the other channels are not recorded), and
``alpha`` for the laws whose rows carry ``alpha_mean`` (:data:`.evaluate.ALPHA_CONTROLLERS`)."""

MAX_BATCH_FLOATS = 16_000_000
"""Recorded numbers of one kernel call at most (128 MB): a campaign's batch of long full-car
runs goes through the kernel in parts, so a worker's memory stays bounded."""

_ZERO_CHANNELS = ("alpha_f",)
"""Recorded as 0 by the reference for every law the kernel has (no adaptation; ``alpha`` and
``alpha_s`` are the kernel's: clipped_optimal's gain blend and roughness, else 0)."""


def numba_available() -> bool:
    """True if the compiled kernel can be used (the ``sim`` extra is installed)."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


@dataclass
class BatchRun:
    """The arguments of one :func:`~.simulate.simulate` call (same meaning, same defaults)."""

    cfg: Config
    scenario: Scenario
    vehicle: VehicleKind | None = None
    controller: str | None = None
    corner: str = "fl"
    damper: DamperCharacteristic | None = None
    damper_map: DamperMap | None = None
    sensor_config: SensorConfig | None = None
    actuation_delay: int = 0
    plant_cfg: Config | None = None
    initial_displacement: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Kernel only (free-response checks): the plant starts displaced by (body heave [m], pitch,
    roll [rad]) from equilibrium, at rest (the plants' ``set_state``); a quarter car takes the
    heave as ``zs``. The reference ``simulate()`` has no such start, so such a run needs numba."""

    def resolved_cfg(self) -> Config:
        return with_controller(self.cfg, self.controller) if self.controller else self.cfg

    def reference(self) -> SimResult:
        """The run by the reference simulator."""
        return simulate(
            self.cfg,
            self.scenario,
            self.vehicle,
            controller=self.controller,
            corner=self.corner,
            damper=self.damper,
            damper_map=self.damper_map,
            sensor_config=self.sensor_config,
            actuation_delay=self.actuation_delay,
            plant_cfg=self.plant_cfg,
        )


def _true_damper(damper: DamperCharacteristic | None) -> tuple[Any, float] | None:
    """(MR damper object, force scale) of the plant's damper, None if the kernel lacks it."""
    scale = 1.0
    d: Any = (
        damper if damper is not None else damper_variant(DEFAULT_DAMPER_VARIANT).characteristic()
    )
    inner = getattr(d, "scaled_damper", None)  # evaluate.ScaledDamper (map_scale)
    if inner is not None:
        scale = float(d.scale)
        d = inner
    if type(d) in (MRDamperCharacteristic, HystereticMRDamper):
        return d, scale
    return None


def kernel_reason(run: BatchRun) -> str | None:
    """Why the kernel cannot run ``run`` (None: it can)."""
    ctl = run.resolved_cfg().controller
    if ctl.kind not in L.CONTROLLER_IDS:
        return f"no kernel law for controller {ctl.kind!r}"
    kind = run.vehicle or run.scenario.vehicle
    if ctl.kind == "clipped_optimal":
        # always on its Kalman filter (pipeline.MODEL_BASED), whatever estimator.kind says
        if ctl.clipped_optimal.preview and kind == "full":
            return "no kernel wheelbase preview (clipped_optimal preview: true)"
    elif ctl.estimator.kind != "fig45":
        return f"no kernel estimator {ctl.estimator.kind!r}"
    if run.actuation_delay < 0:
        return "negative actuation delay"  # the reference raises the error
    if any(run.initial_displacement) and not numba_available():
        return "an initial displacement needs the compiled kernel (numba)"
    if _true_damper(run.damper) is None:
        return f"no kernel model of the damper {type(run.damper).__name__}"
    return None


# --- packing one run -----------------------------------------------------------------------


def _stream(rp: FloatArray, base: int, s: StreamConfig) -> None:
    # the numbers of sensors._Stream, computed the same way
    rp[base + L.SF_PERIOD] = 1.0 / s.rate_hz
    rp[base + L.SF_RMS] = s.noise_rms
    rp[base + L.SF_BIAS] = s.bias
    rp[base + L.SF_RES] = s.resolution
    rp[base + L.SF_INV_RES] = 1.0 / s.resolution if s.resolution > 0.0 else 0.0


def _controller_params(rp: FloatArray, kind: str, cfg: Config) -> None:
    c = cfg.controller
    rp[L.RP_CTL] = L.CONTROLLER_IDS[kind]
    p = {
        "passive": (c.passive_current, 0.0, 0.0),
        "constant_current": (c.constant_current, 0.0, 0.0),
        "linear": (c.linear_damping, 0.0, 0.0),
        "skyhook": (c.sky_damping, 0.0, 0.0),
        # SkyhookADD: crossover 2 pi f [rad/s], computed as there
        "skyhook_add": (2.0 * math.pi * float(c.add_crossover_hz), c.onoff_min_damping,
                        c.onoff_max_damping),
        "groundhook": (c.ground_damping, 0.0, 0.0),
        "skyhook_onoff": (0.0, c.onoff_min_damping, c.onoff_max_damping),
        "rakheja_sankar": (0.0, 0.0, 0.0),
        "rakheja_sankar_onoff": (0.0, c.onoff_min_damping, c.onoff_max_damping),
        "skyhook_groundhook": (c.hybrid_weight, c.sky_damping, c.ground_damping),
        "clipped_optimal": (0.0, 0.0, 0.0),  # its numbers: _clipped_optimal_params
    }[kind]  # fmt: skip
    rp[L.RP_CTL_P0], rp[L.RP_CTL_P1], rp[L.RP_CTL_P2] = (float(x) for x in p)


_PIPELINES: dict[tuple[Any, ...], Any] = {}
"""CornerPipelines built for packing clipped_optimal runs (their Kalman and LQR designs take
milliseconds), by what they are built from; cleared when it grows past 256."""


def _pipeline(corner: Any, cfg: Config, dmap: DamperMap, dt: float) -> Any:
    """The CornerPipeline simulate() builds for ``corner`` (its estimator and law hold the
    numbers the kernel takes), cached by its inputs."""
    from semiactive.control.pipeline import CornerPipeline

    tau = cfg.amplifier.coil_time_constant
    key = (corner.model_dump_json(), cfg.controller.model_dump_json(), dt, tau)
    pipe = _PIPELINES.get(key)
    if pipe is None:
        if len(_PIPELINES) >= 256:
            _PIPELINES.clear()
        pipe = _PIPELINES[key] = CornerPipeline(corner, cfg.controller, dmap, dt, tau)
    return pipe


def _kalman_gaps(sensors: SensorConfig, dt: float) -> int:
    """Correction gains to pack: sample gaps up to one cycle beyond the fastest IMU/travel
    stream's period (the kernel rejects a run whose gap exceeds them)."""
    period = min(1.0 / s.rate_hz for s in (sensors.accel, sensors.gyro, sensors.travel))
    return min(L.KF_MAX_GAP, math.ceil(period / dt) + 2)


def _clipped_optimal_params(
    rp: FloatArray,
    cp: FloatArray,
    cfg: Config,
    corners: Sequence[Any],
    dmap: DamperMap,
    dt: float,
    sensors: SensorConfig,
) -> FloatArray:
    """clipped_optimal's numbers into ``rp``/``cp``, read from the pipelines the reference
    builds (one per corner, in ``corners`` order); returns the Kalman correction gains
    ``(n_corners, gaps, KF_GAIN)``."""
    from semiactive.control.clipped_optimal import ClippedOptimal
    from semiactive.control.kalman import KalmanEstimator

    ngap = _kalman_gaps(sensors, dt)
    gains = np.zeros((len(corners), ngap, L.KF_GAIN))
    for j, corner in enumerate(corners):
        pipe = _pipeline(corner, cfg, dmap, dt)
        kf, law = pipe.estimator, pipe.controller
        if not isinstance(kf, KalmanEstimator) or not isinstance(law, ClippedOptimal):
            raise AssertionError("clipped_optimal runs on its Kalman estimator")
        if pipe._coil_gain != rp[L.RP_COMP_GAIN]:
            raise AssertionError("the pipeline's coil inverse differs from the packed one")
        a, b, _k, _ms, _mu, kp, kt = kf._coef
        if (kp, kt) != (cp[j, L.CP_CTL_KP], float(corner.tire_stiffness)):
            raise AssertionError("the Kalman model's corner differs from the packed one")
        cp[j, L.CP_CTL_KT] = kt
        cp[j, L.CP_CO_INV_FSTAT2] = law._inv_fstat2
        cp[j, L.CP_KF_A : L.CP_KF_A + 20] = a[:20]
        cp[j, L.CP_KF_B : L.CP_KF_B + 4] = b[:4]
        for g, gain in enumerate(law._gains):
            cp[j, L.CP_CO_GAINS + 5 * g : L.CP_CO_GAINS + 5 * g + 5] = gain
        for gap in range(1, ngap + 1):
            gains[j, gap - 1] = kf.gain_for_gap(gap)
        if j == 0:
            pts = law._points
            rp[L.RP_CO_EMA] = law._ema_gain
            rp[L.RP_CO_LAG] = 1.0 if law._lag else 0.0
            rp[L.RP_CO_NPTS] = len(pts)
            rp[L.RP_CO_PT0 : L.RP_CO_PT0 + len(pts)] = pts
            rp[L.RP_KF_COIL_GAIN] = kf._coil_gain
            rp[L.RP_KF_I0] = kf.initial_current
            rp[L.RP_KF_NGAP] = ngap
        elif (law._ema_gain, law._points, kf._coil_gain, kf.initial_current) != (
            rp[L.RP_CO_EMA], pts, rp[L.RP_KF_COIL_GAIN], rp[L.RP_KF_I0]
        ):  # fmt: skip
            raise AssertionError("the corners' run-wide clipped_optimal numbers differ")
    return gains


@dataclass
class _Packed:
    kind: VehicleKind
    corners: tuple[str, ...]
    n: int
    dt: float
    run_params: FloatArray
    corner_params: FloatArray
    gap_coefs: FloatArray  # (max gap, GAP_COEFS)
    kf_gains: FloatArray  # (n_corners, gaps, KF_GAIN): clipped_optimal's Kalman gains
    road: FloatArray  # (n + 1, nc)
    accel: FloatArray  # (n + 1, 2)
    dmap: DamperMap
    noise_key: tuple[Any, ...]
    seed: int
    sensor_config: SensorConfig
    static_tire_force: FloatArray
    window: tuple[float, float]
    controller: str
    scenario: str


_HOLDS_WITHOUT_FRESH_SAMPLES = "fresh" in inspect.signature(CornerEstimator.update).parameters
"""The reference estimator's semantics: True if ``CornerEstimator.update(..., fresh)`` holds its
estimate on cycles without a new sample and designs its filters for the actual interval (then
the kernel does the same), False if it updates every cycle on the held readings."""


def _gap_coefficients(est: CornerEstimator, cfg: Config, dt: float) -> FloatArray:
    """The estimator's filter coefficients per sample interval of 1..max_gap cycles (one row
    each, :data:`.batch_layout.GAP_COEFS`); one row when it updates every cycle."""
    if not _HOLDS_WITHOUT_FRESH_SAMPLES:
        return np.array([est._coef[: L.GAP_COEFS]], dtype=float)
    from semiactive.control import estimator as est_mod

    lowpass = cfg.controller.estimator.lowpass_hz
    max_gap = int(est_mod.max_sample_gap(lowpass, dt))
    rows = [est._coefficients(g)[: L.GAP_COEFS] for g in range(1, max_gap + 1)]
    return np.array(rows, dtype=float)


def _pack(run: BatchRun, road_cache: dict[tuple[Any, ...], Any]) -> _Packed:
    """The kernel's numbers of one run, from the objects ``simulate()`` builds."""
    if run.actuation_delay < 0:
        raise ValueError(f"actuation_delay must be >= 0 cycles (got {run.actuation_delay})")
    cfg = run.resolved_cfg()
    scenario = run.scenario
    kind: VehicleKind = run.vehicle or scenario.vehicle
    dt = 1.0 / cfg.controller.rate_hz
    n = max(1, round(scenario.total_duration / dt))
    corners: tuple[str, ...] = (run.corner,) if kind == "quarter" else CORNERS
    nc = len(corners)
    dmap = run.damper_map if run.damper_map is not None else damper_map_for(cfg)
    pcfg = run.plant_cfg or cfg
    damper = _true_damper(run.damper)
    if damper is None:
        raise ValueError("the kernel has no model of this damper")
    model, scale = damper
    backbone = model.backbone if isinstance(model, HystereticMRDamper) else model

    rp = np.zeros(L.RP_SIZE)
    rp[L.RP_DT] = dt
    rp[L.RP_SUBSTEPS] = 1  # build_plant: the plants' default
    rp[L.RP_DELAY] = run.actuation_delay
    rp[L.RP_N] = n
    tau = pcfg.amplifier.coil_time_constant
    rp[L.RP_COIL_GAIN] = 1.0 if tau == 0.0 else -math.expm1(-dt / tau)  # CoilLag.advance
    rp[L.RP_COIL_MAX] = pcfg.amplifier.max_current
    rp[L.RP_AMP_MAX] = float(cfg.amplifier.max_current)
    b = backbone
    rp[L.RP_D_FY0], rp[L.RP_D_FYS], rp[L.RP_D_ISAT] = b._fy0, b._fys, b._isat
    rp[L.RP_D_POW], rp[L.RP_D_NORM], rp[L.RP_D_C0] = b._pow, b._norm, b._c0
    rp[L.RP_D_CS], rp[L.RP_D_V0], rp[L.RP_D_COMP] = b._cs, b._v0, b._comp
    if isinstance(model, HystereticMRDamper):
        rp[L.RP_D_XH] = model._x_h
        rp[L.RP_D_Z0] = model.z
    rp[L.RP_D_SCALE] = scale
    rp[L.RP_INIT_Z], rp[L.RP_INIT_THETA], rp[L.RP_INIT_PHI] = run.initial_displacement
    sensors = run.sensor_config or SensorConfig()
    for base, s in (
        (L.RP_S_ACCEL, sensors.accel),
        (L.RP_S_GYRO, sensors.gyro),
        (L.RP_S_TRAVEL, sensors.travel),
        (L.RP_S_LOAD, sensors.wheel_load),
        (L.RP_S_CURRENT, sensors.current),
    ):
        _stream(rp, base, s)
    ctl_corner = cfg.vehicle.corner(corners[0])
    est = CornerEstimator(ctl_corner, cfg.controller.estimator, dt)
    a1, a2, g0, g1, g2, b0, b1, b2, c1, c2, _, _ = est._coef
    rp[L.RP_E_A1 : L.RP_E_C2 + 1] = (a1, a2, g0, g1, g2, b0, b1, b2, c1, c2)
    gap_coefs = _gap_coefficients(est, cfg, dt)
    rp[L.RP_MAX_GAP] = gap_coefs.shape[0] if _HOLDS_WITHOUT_FRESH_SAMPLES else 0
    rates = LowpassDerivatives(cfg.controller.estimator.lowpass_hz, dt)  # BodyRateDifferentiator
    if (rates.a1, rates.a2, rates.g1) != (a1, a2, g1):
        raise AssertionError("body-rate and travel low-passes differ")
    if cfg.controller.coil_compensation == "inverse" and cfg.amplifier.coil_time_constant > 0.0:
        rp[L.RP_COMP_GAIN] = -math.expm1(-dt / cfg.amplifier.coil_time_constant)
    _controller_params(rp, cfg.controller.kind, cfg)

    cp = np.zeros((nc, L.CP_SIZE))
    plant_corners = [pcfg.vehicle.corner(c) for c in corners]
    for j, (name, pc) in enumerate(zip(corners, plant_corners, strict=True)):
        cc = cfg.vehicle.corner(name)
        amp = cfg.amplifier.corners[name]  # type: ignore[index]
        cp[j, L.CP_X], cp[j, L.CP_Y] = pc.x, pc.y
        cp[j, L.CP_MS], cp[j, L.CP_MU] = pc.sprung_mass, pc.unsprung_mass
        cp[j, L.CP_KP], cp[j, L.CP_KT] = pc.spring_stiffness, pc.tire_stiffness
        cp[j, L.CP_FSTAT] = pc.static_tire_force
        cp[j, L.CP_INV_MU] = 1.0 / pc.unsprung_mass
        cp[j, L.CP_STOP_COMP], cp[j, L.CP_STOP_EXT] = (
            pc.bump_stop_compression,
            pc.bump_stop_extension,
        )
        cp[j, L.CP_STOP_STIFF], cp[j, L.CP_STOP_PROG] = (
            pc.bump_stop_stiffness,
            pc.bump_stop_progression,
        )
        cp[j, L.CP_AMP_GAIN], cp[j, L.CP_AMP_OFFSET] = float(amp.gain), float(amp.offset)
        cp[j, L.CP_CTL_MS], cp[j, L.CP_CTL_MU] = float(cc.sprung_mass), float(cc.unsprung_mass)
        cp[j, L.CP_CTL_X], cp[j, L.CP_CTL_Y] = float(cc.x), float(cc.y)
        cp[j, L.CP_CTL_KP] = float(cc.spring_stiffness)
    kf_gains = np.zeros((nc, 1, L.KF_GAIN))
    if cfg.controller.kind == "clipped_optimal":
        # the corner objects the reference's pipelines are built from
        ctl_corners = (
            [cfg.vehicle.corner(corners[0])] if kind == "quarter" else cfg.vehicle.corner_list()
        )
        kf_gains = _clipped_optimal_params(rp, cp, cfg, ctl_corners, dmap, dt, sensors)
    if kind == "full":
        # FullCar.__init__: the same sums and reciprocals
        mass = sum(c.sprung_mass for c in pcfg.vehicle.corner_list())
        body = pcfg.vehicle.body
        rp[L.RP_INV_MASS] = 1.0 / mass
        rp[L.RP_INV_PITCH] = 1.0 / body.pitch_inertia
        rp[L.RP_INV_ROLL] = 1.0 / body.roll_inertia
        rp[L.RP_MH] = mass * body.cog_height

    # the road and the manoeuvre inputs, shared by the runs on the same road
    rkey = (id(cfg.vehicle), id(scenario), corners, n, dt)
    if rkey not in road_cache:
        t = np.arange(n + 1, dtype=np.float64) * dt
        road = road_heights(cfg, corners, scenario, t)
        ax, ay = scenario.acceleration_inputs(t)
        road_cache[rkey] = (np.ascontiguousarray(road), np.column_stack([ax, ay]), (cfg, scenario))
    road, accel, _ = road_cache[rkey]
    return _Packed(
        kind=kind,
        corners=corners,
        n=n,
        dt=dt,
        run_params=rp,
        corner_params=cp,
        gap_coefs=gap_coefs,
        kf_gains=kf_gains,
        road=road,
        accel=accel,
        dmap=dmap,
        noise_key=(int(scenario.seed), sensors, nc, n, dt),
        seed=int(scenario.seed),
        sensor_config=sensors,
        static_tire_force=np.array([c.static_tire_force for c in plant_corners], dtype=float),
        window=scenario.metrics_window(),
        controller=cfg.controller.kind,
        scenario=scenario.name,
    )


def _noise(seed: int, count: int) -> FloatArray:
    """The first ``count`` numbers SensorSuite's generator hands out (same blocks, same
    generator: ``SeedSequence(seed).spawn(3)[2]``)."""
    rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(3)[2])
    blocks = [rng.standard_normal(_NOISE_BLOCK) for _ in range(-(-count // _NOISE_BLOCK))]
    return np.concatenate(blocks) if blocks else np.zeros(0)


def _stack_maps(maps: list[DamperMap]) -> tuple[npt.NDArray[Any], ...]:
    nv = max(len(m._vel) for m in maps)
    ncur = max(len(m._cur) for m in maps)
    vel = np.zeros((len(maps), nv))
    inv_dv = np.zeros((len(maps), nv))
    cols = np.zeros((len(maps), nv, ncur))
    fcols = np.zeros((len(maps), nv, ncur))
    cur = np.zeros((len(maps), ncur))
    sizes = np.zeros((len(maps), 2), dtype=np.int64)
    imax = np.zeros(len(maps))
    for k, m in enumerate(maps):
        a, b = len(m._vel), len(m._cur)
        vel[k, :a] = m._vel
        inv_dv[k, : a - 1] = m._inv_dv
        cols[k, :a, :b] = m._abs_cols
        fcols[k, :a, :b] = m._cols
        cur[k, :b] = m._cur
        sizes[k] = (a, b)
        imax[k] = m.i_max
    return vel, inv_dv, cols, fcols, cur, sizes, imax


def _run_kernel(packed: list[_Packed], channels: Sequence[str], body: bool) -> list[SimResult]:
    """One kernel call for runs of one vehicle kind."""
    from semiactive.hil_sim import batch_kernel as K

    kind = packed[0].kind
    nc = len(packed[0].corners)
    nr = len(packed)
    nmax = max(p.n for p in packed)
    maps: list[DamperMap] = []
    map_index: dict[int, int] = {}
    noise_parts: list[FloatArray] = []
    noise_start: dict[tuple[Any, ...], int] = {}
    offset = 0
    rp = np.stack([p.run_params for p in packed])
    cp = np.stack([p.corner_params for p in packed])
    ngap = max(p.gap_coefs.shape[0] for p in packed)
    gap_coefs = np.zeros((nr, ngap, L.GAP_COEFS))
    for r, p in enumerate(packed):
        gap_coefs[r, : p.gap_coefs.shape[0]] = p.gap_coefs
    nkf = max(p.kf_gains.shape[1] for p in packed)
    kf_gains = np.zeros((nr, nc, nkf, L.KF_GAIN))
    for r, p in enumerate(packed):
        kf_gains[r, :, : p.kf_gains.shape[1]] = p.kf_gains
    road = np.zeros((nr, nmax + 1, nc))
    accel = np.zeros((nr, nmax + 1, 2))
    for r, p in enumerate(packed):
        if id(p.dmap) not in map_index:
            map_index[id(p.dmap)] = len(maps)
            maps.append(p.dmap)
        rp[r, L.RP_MAP] = map_index[id(p.dmap)]
        if p.noise_key not in noise_start:
            noise_start[p.noise_key] = offset
            block = _noise(p.seed, int(K.noise_count(rp[r], nc)))
            noise_parts.append(block)
            offset += block.size
        rp[r, L.RP_NOISE_START] = noise_start[p.noise_key]
        road[r, : p.n + 1] = p.road
        accel[r, : p.n + 1] = p.accel
    noise = np.concatenate(noise_parts) if noise_parts else np.zeros(1)
    slots = np.full(L.N_KERNEL_CHANNELS, -1, dtype=np.int64)
    for k, name in enumerate(L.KERNEL_CHANNELS):
        if name in channels:
            slots[k] = int(np.max(slots)) + 1
    rec = np.zeros((nr, int(np.max(slots)) + 1, nmax, nc))
    body_rec = np.zeros((nr, len(L.BODY_RECORDED) if body else 0, nmax))
    status = np.zeros(nr, dtype=np.int64)
    mv, minv, mcols, mfcols, mcur, msizes, mimax = _stack_maps(maps)
    if kind == "quarter":
        K.run_quarter(
            rp,
            cp,
            gap_coefs,
            kf_gains,
            road,
            noise,
            mv,
            minv,
            mcols,
            mfcols,
            mcur,
            msizes,
            mimax,
            slots,
            rec,
            body_rec,
            status,
        )
    else:
        K.run_full(
            rp,
            cp,
            gap_coefs,
            kf_gains,
            road,
            accel,
            noise,
            mv,
            minv,
            mcols,
            mfcols,
            mcur,
            msizes,
            mimax,
            slots,
            rec,
            body_rec,
            status,
        )
    out: list[SimResult] = []
    for r, p in enumerate(packed):
        if status[r] == 2:
            raise RuntimeError("a sample gap beyond the packed Kalman gains (batch._kalman_gaps)")
        if status[r] == 3:
            raise ValueError("the Kalman estimate is not finite")
        if status[r]:
            raise ValueError("current is NaN")
        n = p.n
        ch: dict[str, FloatArray] = {}
        for k, name in enumerate(L.KERNEL_CHANNELS):
            if slots[k] >= 0 and name in CORNER_CHANNELS:
                ch[name] = rec[r, slots[k], :n, :]
        for name in _ZERO_CHANNELS:
            if name in channels:
                ch[name] = np.zeros((n, nc))
        if "road" in channels:
            ch["road"] = np.array(p.road[:n], dtype=float)
        if body:
            for i, name in enumerate(L.BODY_RECORDED):
                ch[name] = body_rec[r, i, :n]
            ch["long_accel"] = p.accel[:n, 0].copy()
            ch["lat_accel"] = p.accel[:n, 1].copy()
        out.append(
            SimResult(
                vehicle=p.kind,
                controller=p.controller,
                scenario=p.scenario,
                dt=p.dt,
                t=np.arange(n + 1, dtype=np.float64)[:n] * p.dt,
                corners=p.corners,
                static_tire_force=p.static_tire_force,
                channels=ch,
                window=p.window,
            )
        )
    return out


def _floats_per_run(p: _Packed, channels: int) -> int:
    return (p.n + 1) * len(p.corners) * (channels + 3)


def simulate_batch(
    runs: Sequence[BatchRun],
    *,
    channels: Sequence[str] | None = None,
    use_kernel: bool | None = None,
) -> list[SimResult]:
    """``simulate()`` of every run, in order; the runs the kernel implements go through it
    together (``use_kernel`` None: when numba is installed). ``channels`` limits the recorded
    corner channels (default: all of :data:`~.simulate.CORNER_CHANNELS` and the body ones,
    with the kernel's ``heave_velocity``). The kernel's histories are views of one array per
    call (each an ``(n, n_corners)`` C-contiguous block, as the reference's)."""
    results = _simulate_batch(runs, channels, use_kernel)
    out: list[SimResult] = []
    for r in results:
        if isinstance(r, BaseException):
            raise r
        out.append(r)
    return out


def _simulate_batch(
    runs: Sequence[BatchRun],
    channels: Sequence[str] | None,
    use_kernel: bool | None,
) -> list[SimResult | BaseException]:
    """:func:`simulate_batch`, with each run's exception in its place instead of raised."""
    want = tuple(CORNER_CHANNELS) if channels is None else tuple(channels)
    body = channels is None
    kernel = numba_available() if use_kernel is None else use_kernel
    results: list[SimResult | BaseException | None] = [None] * len(runs)
    groups: dict[str, list[tuple[int, _Packed]]] = {"quarter": [], "full": []}
    road_cache: dict[tuple[Any, ...], Any] = {}
    for i, run in enumerate(runs):
        try:
            if any(run.initial_displacement) and not kernel:
                raise ValueError("an initial displacement needs the compiled kernel (numba)")
            if kernel and kernel_reason(run) is None:
                p = _pack(run, road_cache)
                groups[p.kind].append((i, p))
            else:
                results[i] = run.reference()
        except Exception as exc:  # one bad run is its own failure
            results[i] = exc
    for members in groups.values():
        part: list[tuple[int, _Packed]] = []
        size = 0
        for item in [*members, None]:
            if item is not None:
                cost = _floats_per_run(item[1], len(want))
                if not part or size + cost <= MAX_BATCH_FLOATS:
                    part.append(item)
                    size += cost
                    continue
            if part:
                try:
                    sims: list[SimResult | BaseException] = list(
                        _run_kernel([p for _, p in part], want, body)
                    )
                except Exception as exc:
                    sims = [exc] * len(part)
                for (i, _), s in zip(part, sims, strict=True):
                    results[i] = s
            part, size = ([item], _floats_per_run(item[1], len(want))) if item else ([], 0)
    return [r if r is not None else RuntimeError("run not simulated") for r in results]


# --- campaign runs -------------------------------------------------------------------------


def evaluate_many(specs: Sequence[Any]) -> list[tuple[Mapping[str, Any] | BaseException, float]]:
    """:func:`~.evaluate.evaluate` of each :class:`~.evaluate.RunSpec`, the kernel's runs
    together: ``(metrics row or the run's exception, CPU seconds)`` per spec, in order.

    A batched run's CPU time is its share of the batch (the kernel time split evenly, its own
    metrics time added); the runs the kernel does not implement run one by one as before.
    """
    from semiactive.hil_sim import evaluate as ev

    out: list[tuple[Mapping[str, Any] | BaseException, float]] = [
        (RuntimeError("not run"), 0.0)
    ] * len(specs)
    runs: list[tuple[int, BatchRun]] = []
    loaded: dict[tuple[Any, ...], tuple[Config, Scenario]] = {}
    alone_cpu = 0.0
    t0 = time.process_time()
    for i, spec in enumerate(specs):
        try:
            key = (spec.config, spec.scenario, spec.seed)
            if key not in loaded:  # one config and road object per (config, road, seed)
                loaded[key] = (ev.load_spec_config(spec), ev.spec_scenario(spec))
            cfg, scenario = loaded[key]
            args = ev.simulation_args(spec, cfg, scenario)
            run = BatchRun(**args)
        except Exception as exc:
            out[i] = (exc, 0.0)
            continue
        if numba_available() and kernel_reason(run) is None:
            runs.append((i, run))
        else:  # as today: the reference, timed alone
            t1 = time.process_time()
            try:
                row: Mapping[str, Any] | BaseException = ev.evaluate(spec)
            except Exception as exc:
                row = exc
            out[i] = (row, time.process_time() - t1)
            alone_cpu += out[i][1]
    setup = time.process_time() - t0 - alone_cpu  # loading and building the batched runs
    if runs:
        t1 = time.process_time()
        channels = METRIC_CHANNELS
        if any(specs[i].controller.startswith(ev.ALPHA_CONTROLLERS) for i, _ in runs):
            channels = (*METRIC_CHANNELS, "alpha")
        sims = _simulate_batch([r for _, r in runs], channels, True)
        share = (time.process_time() - t1 + setup) / len(runs)
        for (i, _), sim in zip(runs, sims, strict=True):
            t2 = time.process_time()
            result: Mapping[str, Any] | BaseException
            if isinstance(sim, BaseException):
                result = sim
            else:
                try:
                    result = ev.metrics_row(
                        specs[i],
                        sim,
                        loaded[(specs[i].config, specs[i].scenario, specs[i].seed)][1],
                    )
                except Exception as exc:
                    result = exc
            out[i] = (result, share + time.process_time() - t2)
    return out
