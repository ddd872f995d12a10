"""The batched simulator (semiactive.hil_sim.batch) against the reference simulate().

The compiled kernel is a twin of the reference, operation for operation: on every recorded
channel of a whole scenario (a rough-road prefix, the thesis bump, a harsh bump that reaches the
end stops with manoeuvres) it gives the same floats -- the check is exact equality (NaN = NaN),
stronger than the 1e-12 relative the issue asks for -- for every controller it implements, every
damper variant, both vehicles, and the perturbations of the campaigns. Without numba the same
API runs the reference per run.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from semiactive.config import Config, builtin_config_path, load_config
from semiactive.control.damper_model import DAMPER_VARIANTS, damper_variant
from semiactive.hil_sim import batch
from semiactive.hil_sim.batch import BatchRun, evaluate_many, simulate_batch
from semiactive.hil_sim.batch_layout import CONTROLLER_IDS
from semiactive.hil_sim.evaluate import Perturbation, RunSpec, evaluate, simulation_args
from semiactive.hil_sim.scenario import Scenario, load_scenario, parse_scenario
from semiactive.hil_sim.simulate import BODY_CHANNELS, CORNER_CHANNELS, SimResult

needs_numba = pytest.mark.skipif(not batch.numba_available(), reason="the sim extra (numba)")

HARSH = {
    "name": "harsh",
    "speed": 15.0,
    "duration": 2.0,
    "seed": 7,
    "road": {
        "segments": [
            {"kind": "iso8608", "class": "C", "length": 8.0},
            {"kind": "bump", "height": 0.14, "bump_length": 0.8, "at": 2.0, "length": 22.0,
             "tracks": "left"},
        ]
    },
    "manoeuvres": [
        {"axis": "longitudinal", "shape": "square", "amplitude": 4.0, "period": 1.0},
        {"axis": "lateral", "shape": "sine", "amplitude": 3.0, "period": 1.5},
    ],
}  # fmt: skip


@pytest.fixture(scope="module")
def cfg() -> Config:
    return load_config(builtin_config_path())


@pytest.fixture(scope="module")
def scenarios() -> list[Scenario]:
    return [
        load_scenario("rough").model_copy(update={"duration": 2.5}),
        load_scenario("bump"),
        parse_scenario(HARSH),
    ]


def _assert_same(ref: SimResult, got: SimResult, what: str) -> None:
    assert got.corners == ref.corners and got.dt == ref.dt
    assert np.array_equal(got.t, ref.t)
    assert np.array_equal(got.static_tire_force, ref.static_tire_force)
    assert set(ref.channels) == set(CORNER_CHANNELS) | set(BODY_CHANNELS)
    for name, a in ref.channels.items():
        b = got.channels[name]
        assert b.shape == a.shape, (what, name)
        if not np.array_equal(a, b, equal_nan=True):
            diff = np.nanmax(np.abs(a - b))
            pytest.fail(f"{what}: channel {name} differs (max |diff| {diff:g})")


def _runs(cfg: Config, scenarios: list[Scenario]) -> list[tuple[str, BatchRun]]:
    """Every implemented controller on the thesis damper, every damper variant with the
    passive settings, both vehicles, every scenario."""
    cases: list[tuple[str, str]] = [(k, "thesis") for k in CONTROLLER_IDS]
    laws = ("constant_current", "linear", "clipped_optimal")
    cases += [(k, v) for v in DAMPER_VARIANTS for k in laws if v != "thesis"]
    out = []
    for sc in scenarios:
        for vehicle in ("quarter", "full"):
            for kind, variant in cases:
                v = damper_variant(variant)
                run = BatchRun(
                    cfg,
                    sc,
                    vehicle,  # type: ignore[arg-type]
                    controller=kind,
                    damper=v.characteristic(),
                    damper_map=v.nominal_map(),
                )
                out.append((f"{sc.name} {vehicle} {kind} {variant}", run))
    return out


@needs_numba
def test_the_kernel_equals_the_reference_on_every_channel(
    cfg: Config, scenarios: list[Scenario]
) -> None:
    cases = _runs(cfg, scenarios)
    # all of them in one batch: quarter and full cars, controllers, dampers, roads mixed
    got = simulate_batch([run for _, run in cases], use_kernel=True)
    stops = contact_lost = 0
    for (what, run), res in zip(cases, got, strict=True):
        ref = run.reference()  # after the kernel: a hysteretic damper's state is the start's
        _assert_same(ref, res, what)
        stops += bool(np.any(ref.channels["end_stop_force"] != 0.0))
        contact_lost += bool(np.any(ref.channels["in_contact"] == 0.0))
    # the scenarios reach the nonlinear parts of the plant
    assert stops > 10 and contact_lost > 10


PERTURBATIONS = [
    Perturbation(latency=0.005),
    Perturbation(noise_scale=0.0),
    Perturbation(noise_scale=10.0),
    Perturbation(sensor_rate_hz=200.0),
    Perturbation(sprung_mass_scale=1.2, map_scale=0.9),
]


@needs_numba
@pytest.mark.parametrize("vehicle", ["quarter", "full"])
def test_the_kernel_equals_the_reference_under_perturbations(cfg: Config, vehicle: str) -> None:
    scenario = load_scenario("bump")
    for p in PERTURBATIONS:
        for controller, setting in (
            ("linear", 1800.0),
            ("skyhook_add", None),
            ("clipped_optimal", None),
        ):
            spec = RunSpec("bump", vehicle, "thesis_hysteretic", controller, setting, 4, p)
            args = simulation_args(spec, cfg, scenario)
            assert batch.kernel_reason(BatchRun(**args)) is None, (controller, p.label())
            got = simulate_batch([BatchRun(**args)], use_kernel=True)[0]
            ref = BatchRun(**simulation_args(spec, cfg, scenario)).reference()
            _assert_same(ref, got, f"{vehicle} {controller} {p.label()}")


def _clipped_optimal(cfg: Config, **changes: object) -> Config:
    ctl = cfg.controller.model_copy(update={"kind": "clipped_optimal"})
    co = ctl.clipped_optimal.model_copy(update=changes)
    return cfg.model_copy(update={"controller": ctl.model_copy(update={"clipped_optimal": co})})


@needs_numba
@pytest.mark.parametrize("vehicle", ["quarter", "full"])
def test_the_kernel_has_the_default_controllers_schedule_and_lag_free_design(
    cfg: Config, scenarios: list[Scenario], vehicle: str
) -> None:
    """clipped_optimal with three gains scheduled at low roughness points (the blend between
    every pair of gains is reached within the short scenarios), and the lag-free design with
    the exact coil inverse."""
    w = cfg.controller.clipped_optimal.tire_weights
    schedule = _clipped_optimal(
        cfg, tire_weights=[w[0], 0.5 * (w[0] + w[-1]), w[-1]], roughness=[0.01, 0.03, 0.06],
        roughness_window=0.5,
    )  # fmt: skip
    lag_free = _clipped_optimal(cfg, model_coil_lag=False)
    lag_free = lag_free.model_copy(
        update={
            "controller": lag_free.controller.model_copy(update={"coil_compensation": "inverse"})
        }
    )
    runs = [(c, sc) for c in (schedule, lag_free) for sc in scenarios]
    batch_runs = [BatchRun(c, sc, vehicle) for c, sc in runs]  # type: ignore[arg-type]
    assert all(batch.kernel_reason(r) is None for r in batch_runs)
    got = simulate_batch(batch_runs, use_kernel=True)
    blends: list[float] = []
    for (c, sc), run, res in zip(runs, batch_runs, got, strict=True):
        _assert_same(run.reference(), res, f"{sc.name} {vehicle}")
        if c is schedule:
            blends += res.channels["alpha"].ravel().tolist()
    # every segment of the schedule is used: below, between 1-2, between 2-3, above
    b = np.array(blends)
    assert np.any(b == 0.0) and np.any((b > 0.0) & (b < 0.5))
    assert np.any((b > 0.5) & (b < 1.0)) and np.any(b == 1.0)


@needs_numba
def test_the_kernel_has_the_exact_coil_inverse(cfg: Config) -> None:
    scenario = load_scenario("bump")
    ctl = cfg.controller.model_copy(update={"coil_compensation": "inverse", "kind": "skyhook"})
    c2 = cfg.model_copy(update={"controller": ctl})
    got = simulate_batch([BatchRun(c2, scenario, "full")], use_kernel=True)[0]
    _assert_same(BatchRun(c2, scenario, "full").reference(), got, "coil inverse")


@needs_numba
def test_metrics_rows_are_bit_identical_alone_batched_and_by_the_reference() -> None:
    specs = [
        RunSpec("bump", "quarter", "default", "constant_current", i, 2) for i in (0.0, 1.1, 4.2)
    ] + [
        RunSpec("bump", "quarter", "default", "linear", 1500.0, 2),
        RunSpec("bump", "quarter", "default", "skyhook", None, 2),
        RunSpec("bump", "full", "thesis_asym", "linear", 3000.0, 5),
        RunSpec("bump", "quarter", "default", "clipped_optimal", None, 2),
        RunSpec("bump", "full", "default", "clipped_optimal", None, 3),
        RunSpec("bump", "quarter", "default", "adaptive", None, 2),  # not in the kernel
        RunSpec("bump", "full", "default", "clipped_optimal_preview", None, 3),  # nor this
    ]
    together = evaluate_many(specs)
    for spec, (row, cpu) in zip(specs, together, strict=True):
        assert not isinstance(row, BaseException), row
        alone = evaluate_many([spec])[0][0]
        assert dict(row) == dict(alone) == evaluate(spec)  # type: ignore[arg-type]
        assert cpu > 0.0


def test_without_numba_the_batch_runs_the_reference(
    cfg: Config, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(batch, "numba_available", lambda: False)
    scenario = load_scenario("bump").model_copy(update={"duration": 0.5})
    runs = [BatchRun(cfg, scenario, "quarter", controller="linear")]
    assert batch.kernel_reason(runs[0]) is None  # the kernel would take it ...
    got = simulate_batch(runs)  # ... but it is not there
    _assert_same(runs[0].reference(), got[0], "fallback")
    spec = RunSpec("bump", "quarter", "default", "linear", 2000.0, 1)
    assert dict(evaluate_many([spec])[0][0]) == evaluate(spec)  # type: ignore[arg-type]
    free = BatchRun(cfg, scenario, "quarter", initial_displacement=(0.01, 0.0, 0.0))
    with pytest.raises(ValueError, match="needs the compiled kernel"):
        simulate_batch([free])


def test_what_the_kernel_does_not_implement_goes_to_the_reference(cfg: Config) -> None:
    scenario = load_scenario("bump").model_copy(update={"duration": 0.3})
    assert "adaptive" in str(batch.kernel_reason(BatchRun(cfg, scenario, controller="adaptive")))
    kal = cfg.controller.model_copy(
        update={"kind": "skyhook", "estimator": cfg.controller.estimator.model_copy(
            update={"kind": "kalman"})}
    )  # fmt: skip
    assert "kalman" in str(
        batch.kernel_reason(BatchRun(cfg.model_copy(update={"controller": kal}), scenario))
    )
    preview = _clipped_optimal(cfg, preview=True)
    assert "preview" in str(batch.kernel_reason(BatchRun(preview, scenario, "full")))
    # the quarter car has no wheelbase preview: the same run as without it
    assert batch.kernel_reason(BatchRun(preview, scenario, "quarter")) is None
    runs = [
        BatchRun(cfg, scenario, "quarter", controller="adaptive"),
        BatchRun(cfg, scenario, "quarter", controller="passive"),
    ]
    got = simulate_batch(runs)
    for run, res in zip(runs, got, strict=True):
        _assert_same(run.reference(), res, str(run.controller))


def test_a_bad_run_is_its_own_failure(cfg: Config) -> None:
    scenario = load_scenario("bump").model_copy(update={"duration": 0.3})
    good = BatchRun(cfg, scenario, "quarter", controller="linear")
    bad = BatchRun(cfg, scenario, "quarter", controller="linear", actuation_delay=-1)
    with pytest.raises(ValueError, match="actuation_delay must be >= 0"):
        simulate_batch([good, bad])
    specs = [
        RunSpec("bump", "quarter", "default", "linear", 2000.0, 1),
        RunSpec("no-such-road", "quarter", "default", "linear", 2000.0, 1),
    ]
    (ok, _), (failed, _) = evaluate_many(specs)
    assert not isinstance(ok, BaseException)
    assert isinstance(failed, Exception) and "no-such-road" in str(failed)


@needs_numba
@pytest.mark.parametrize("vehicle", ["quarter", "full"])
@pytest.mark.parametrize("variant", ["thesis", "first", "thesis_hysteretic"])
def test_a_free_car_loses_exactly_the_energy_its_damper_dissipates(
    cfg: Config, vehicle: str, variant: str
) -> None:
    """No road, the MR damper at a constant current, the body let go from a displacement: the
    mechanical energy (kinetic, springs, tires) falls by the work of the damper forces.

    Tolerance: velocity Verlet is second order and the damper's work is the trapezoid rule of
    its power over the 1 ms samples (the recorded force is the one of the last sub-step's
    predicted velocities): both errors are O((w h)^2 / 12) of the energy in the fastest mode,
    w the wheel hop (~70 rad/s at h = 1 ms: ~4e-4). Measured: 1.7e-4 to 2.0e-4 of the initial
    energy on both cars and all three dampers; the bound 2e-3 leaves a factor 10, while a
    missing or wrong force term (the damper's work not counted, a spring 10 % off) is tens of
    per cent. The hysteretic damper is not passive at every instant, but its work is counted
    the same way.
    """
    flat = parse_scenario(
        {"name": "flat", "speed": 10.0, "duration": 3.0,
         "road": {"segments": [{"kind": "flat", "length": 40.0}]}}
    )  # fmt: skip
    v = damper_variant(variant)
    init = (0.03, 0.0, 0.0) if vehicle == "quarter" else (0.03, 0.01, 0.008)
    run = BatchRun(
        cfg.model_copy(
            update={
                "controller": cfg.controller.model_copy(
                    update={"kind": "constant_current", "constant_current": 1.0}
                )
            }
        ),
        flat,
        vehicle,  # type: ignore[arg-type]
        damper=v.characteristic(),
        damper_map=v.nominal_map(),
        initial_displacement=init,
    )
    res = simulate_batch([run], use_kernel=True)[0]
    ch = res.channels
    assert not np.any(ch["end_stop_force"]) and np.all(ch["in_contact"] == 1.0)
    corners = [cfg.vehicle.corner(c) for c in res.corners]
    kp = np.array([c.spring_stiffness for c in corners])
    kt = np.array([c.tire_stiffness for c in corners])
    mu = np.array([c.unsprung_mass for c in corners])
    travel, ft, rattle = ch["travel"], ch["tire_force"], ch["rattle_velocity"]
    vz = ch["heave_velocity"]
    if vehicle == "quarter":
        ms = corners[0].sprung_mass
        sprung_v = vz[:, None]
        body_ke = 0.5 * ms * vz**2
    else:
        x = np.array([c.x for c in corners])
        y = np.array([c.y for c in corners])
        vth, vph = ch["pitch_rate"], ch["roll_rate"]
        sprung_v = vz[:, None] + y * vph[:, None] - x * vth[:, None]
        body = cfg.vehicle.body
        mass = sum(c.sprung_mass for c in corners)
        body_ke = 0.5 * (mass * vz**2 + body.pitch_inertia * vth**2 + body.roll_inertia * vph**2)
    unsprung_v = sprung_v - rattle
    energy = body_ke + np.sum(
        0.5 * mu * unsprung_v**2 + 0.5 * kp * travel**2 + 0.5 * ft**2 / kt, axis=1
    )
    power = np.sum(ch["damper_force"] * rattle, axis=1)  # <= 0: the damper takes energy out
    work = np.concatenate([[0.0], np.cumsum(0.5 * (power[1:] + power[:-1]) * res.dt)])
    e0 = energy[0]
    assert e0 > 10.0  # joules: a real displacement
    assert energy[-1] < 0.2 * e0  # the damper took most of it out ...
    residual = energy - (e0 + work)
    assert np.max(np.abs(residual)) < 2e-3 * e0  # ... and exactly that
    assert math.isclose(float(-work[-1]), e0 - energy[-1], rel_tol=0.02)
