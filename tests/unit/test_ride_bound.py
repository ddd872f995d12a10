"""The ride bound (analysis.ride_bound) against the simulator, and the clipped-optimal reference.

The simulator-vs-Lyapunov check needs no long run: the road is one period of a multisine with
the w = 2 spectrum (roads.spectral_track with both slopes 2, harmonics k / L of the period L),
driven once to let the start transient decay and then measured over exactly one period. Over a
whole period the harmonics are orthogonal, so the RMS of the (linear) response is the sum of
|H(f_k)|^2 Gd(f_k) df whatever the random phases are: there is no statistical error at all, only
the Riemann sum of the PSD on the 1/L grid and the integrator's error (each far below 1 %). Two
seeds (different phases) check that.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from semiactive.analysis import ride_bound as rb
from semiactive.config import builtin_config_path, load_config
from semiactive.control.controllers import lqr_gain
from semiactive.damper_file import damper_map_for
from semiactive.hil_sim import simulate as sim
from semiactive.hil_sim.evaluate import (
    CONTROLLER_PRESETS,
    REFERENCE_PRESET,
    RunSpec,
    run_simulation,
)
from semiactive.hil_sim.plant import LinearDamper
from semiactive.hil_sim.reference import TrueStateLQR
from semiactive.hil_sim.roads import RoadTrack, spectral_track
from semiactive.hil_sim.scenario import Scenario, load_scenario
from semiactive.standards import iso8608

CFG = load_config(builtin_config_path())
CORNER = CFG.vehicle.corner("fl")
CAR = rb.LinearQuarterCar.of_corner(CORNER)
GD0 = iso8608.road_class_gd0("C")
SPEED = 15.0
Q = rb.road_velocity_intensity(GD0, SPEED)

PERIOD_S = 40.0  # road period at SPEED: L = 600 m, harmonics every 0.025 Hz
WARMUP_S = 8.0  # the slowest mode (body, ~1.2 Hz, zeta ~0.3) decays by e^-20


def _periodic_road(seed: int) -> RoadTrack:
    dx = 0.01
    length = SPEED * PERIOD_S
    one = spectral_track(
        GD0, length - dx, np.random.default_rng(seed), dx=dx, n_min=1.0 / length, w_high=2.0
    )
    assert one.heights.size * dx == pytest.approx(length)  # exactly one period
    return RoadTrack(np.tile(one.heights, 2), dx)


def _simulated_passive(
    damping: float, seed: int, monkeypatch: pytest.MonkeyPatch
) -> dict[str, float]:
    track = _periodic_road(seed)

    def road(cfg: object, corners: object, scenario: Scenario, t: np.ndarray) -> np.ndarray:
        return track.heights_at(SPEED * t)[:, None]

    monkeypatch.setattr(sim, "road_heights", road)
    scenario = Scenario.model_validate(
        {
            "name": "periodic",
            "vehicle": "quarter",
            "speed": SPEED,
            "road": {"segments": [{"kind": "flat", "duration": WARMUP_S + PERIOD_S}]},
        }
    )
    res = sim.simulate(CFG, scenario, "quarter", controller="passive", damper=LinearDamper(damping))
    m = res.metrics(0, (WARMUP_S, WARMUP_S + PERIOD_S - res.dt))
    return {"comfort_wk": m.accel_wk_rms, "sprung_accel": m.accel_rms,
            "tire_force": m.tire_force_rms, "travel": m.travel_rms}  # fmt: skip


@pytest.mark.parametrize(("damping", "seed"), [(2000.0, 1), (1000.0, 2)])
def test_simulator_rms_equals_lyapunov(
    damping: float, seed: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    got = _simulated_passive(damping, seed, monkeypatch)
    exact = rb.passive_rms(CAR, damping, Q)
    print({k: f"{v / getattr(exact, k) - 1.0:+.2e}" for k, v in got.items()})  # -s shows it
    for name, value in got.items():
        assert value == pytest.approx(getattr(exact, name), rel=0.01), name


def test_wk_state_space_is_the_analog_weighting() -> None:
    from semiactive.standards.iso2631 import wk_response

    af, bf, cf, df = rb.wk_state_space()
    f = np.geomspace(0.1, 200.0, 30)
    h = [complex((cf @ np.linalg.solve(2j * np.pi * x * np.eye(af.shape[0]) - af, bf))[0, 0]) + df
         for x in f]  # fmt: skip
    assert np.allclose(h, wk_response(f), rtol=1e-9)


def test_passive_gain_is_the_linear_damper() -> None:
    # Fd = -G x on x = [q, zs', zu - zr, zu'] is -c (zs' - zu')
    x = np.array([0.01, 0.3, -0.002, -0.1])
    assert float(-rb.passive_gain(1500.0) @ x) == pytest.approx(-1500.0 * 0.4)


def _cost(r: rb.RideRms, tire_w: float, travel_w: float, wk: bool) -> float:
    acc = r.comfort_wk**2 + rb.ACCEL_EPS * r.sprung_accel**2 if wk else r.sprung_accel**2
    return acc + tire_w * r.tire_force**2 + travel_w * r.travel**2


@pytest.mark.parametrize("wk", [True, False])
@pytest.mark.parametrize("tire_w", [1e-8, 1e-6, 1e-4])
def test_lqr_cost_is_below_every_passive_damper(wk: bool, tire_w: float) -> None:
    """The LQR minimises its cost over all state feedbacks; a passive damper is one of them."""
    tw = rb.DEFAULT_TRAVEL_WEIGHT
    g = rb.lqr_gain_wk(CAR, tire_w, tw) if wk else rb.lqr_gain_plain(CAR, tire_w, tw)
    best = _cost(rb.closed_loop_rms(CAR, g, Q), tire_w, tw, wk)
    for c in np.geomspace(200.0, 10000.0, 25):
        assert best <= _cost(rb.passive_rms(CAR, float(c), Q), tire_w, tw, wk) * (1 + 1e-9)
    if wk:  # the plain LQR is a (suboptimal) feedback of the Wk problem too
        plain = rb.closed_loop_rms(CAR, rb.lqr_gain_plain(CAR, tire_w, tw), Q)
        assert best <= _cost(plain, tire_w, tw, True) * (1 + 1e-9)


def test_active_bound_dominates_the_passive_front() -> None:
    front = rb.pareto(rb.passive_sweep(CAR, Q))
    for p in rb.active_bound(CAR, Q, dampings=(1000.0, 1500.0, 2000.0, 2500.0, 3000.0)):
        assert p.active.tire_force == pytest.approx(p.passive.tire_force, rel=1e-4)
        assert p.active.comfort_wk < rb.comfort_at_tire_force(front, p.passive.tire_force)
        assert p.comfort_gain > 0.0
    # every passive point lies on or above the active front (interpolated in tire force)
    act = rb.active_front(CAR, Q)
    for p in rb.passive_sweep(CAR, Q, np.geomspace(800.0, 4000.0, 12)):
        ref = rb.comfort_at_tire_force(act, p.rms.tire_force)
        if math.isfinite(ref):
            assert ref <= p.rms.comfort_wk


def test_plain_lqr_gain_is_the_control_layers() -> None:
    got = rb.lqr_gain_plain(CAR, 1e-6, 100.0)
    assert np.allclose(got, lqr_gain(CORNER, 1.0, 1e-6, 100.0))


def test_lqr_limit_of_vanishing_tire_and_travel_weights_cancels_the_spring() -> None:
    """Comfort alone: Fd -> kp (zs - zu) makes zs'' = 0 (the body no longer feels the spring)."""
    g = rb.lqr_gain_plain(CAR, 1e-12, 1e-6)
    assert g[0] == pytest.approx(-CAR.spring_stiffness, rel=0.01)
    active = rb.closed_loop_rms(CAR, g, Q)
    assert active.sprung_accel < 0.05 * rb.passive_rms(CAR, 2000.0, Q).sprung_accel


def test_lqr_limit_of_heavy_tire_weight_reaches_the_passive_tire_optimum() -> None:
    """Tire force alone: the LQR holds the road at least as well as the best passive damper."""
    best_passive = min(p.rms.tire_force for p in rb.passive_sweep(CAR, Q))
    g = rb.lqr_gain_plain(CAR, 1e-2, 0.0 + 1e-9)
    assert rb.closed_loop_rms(CAR, g, Q).tire_force <= best_passive


def test_gains_do_not_depend_on_road_class_or_speed() -> None:
    a = rb.active_bound(CAR, Q, dampings=(2000.0,))[0]
    b = rb.active_bound(
        CAR, rb.road_velocity_intensity(iso8608.road_class_gd0("A"), 28.0), dampings=(2000.0,)
    )[0]
    assert a.comfort_gain == pytest.approx(b.comfort_gain, abs=1e-6)
    # the design too: the LQR gain does not see the intensity, the matched weight neither
    assert a.tire_weight == pytest.approx(b.tire_weight, rel=1e-6)
    assert b.active.tire_force < 0.5 * a.active.tire_force


def test_clipped_lies_between_passive_and_active() -> None:
    active = rb.active_bound(CAR, Q, dampings=(2000.0,))[0].comfort_gain
    (clipped,) = rb.clipped_bound(
        CAR, Q, dampings=(2000.0,), run=rb.ClippedRun(duration=4.0, paths=16, dt=5e-4)
    )
    assert 0.0 < clipped.comfort_gain < active
    assert 0.0 < clipped.result.active_fraction < 1.0
    assert clipped.result.rel_stderr < 0.01


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: rb.LinearQuarterCar(-1.0, 62.0, 35600.0, 277000.0), "sprung mass must be > 0"),
        (lambda: rb.road_velocity_intensity(0.0, 15.0), "Gd\\(n0\\) must be > 0"),
        (lambda: rb.road_velocity_intensity(GD0, -1.0), "speed must be > 0"),
        (lambda: rb.lqr_gain_wk(CAR, 1e-6, 1.0, accel_eps=0.0), "accel_eps must be > 0"),
        (lambda: rb.closed_loop_rms(CAR, [1.0, 2.0], Q), "a gain has 4 or 12 entries"),
        (lambda: rb.matched_tire_weight(CAR, 1.0, Q), "no LQR tire weight"),
        (lambda: rb.ClippedRun(paths=1), "paths >= 2"),
    ],
)
def test_bad_inputs_are_one_line_errors(call: object, message: str) -> None:
    with pytest.raises(rb.RideBoundError, match=message):
        call()  # type: ignore[operator]


# ---------------------------------------------------------------------------------------------
# the clipped-optimal reference in the simulator

DMAP = damper_map_for(CFG)
REF = TrueStateLQR(CORNER, CFG.controller, DMAP, 0.001, CFG.amplifier.coil_time_constant)
_m = st.floats(-0.2, 0.2, allow_nan=False)
_v = st.floats(-2.0, 2.0, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(zs=_m, vs=_v, zu=_m, vu=_v, zr=_m)
def test_reference_is_passive_at_every_state(
    zs: float, vs: float, zu: float, vu: float, zr: float
) -> None:
    res = REF.step(zs, vs, zu, vu, zr, 0.0, 0.0)
    assert res.force_demand * (vs - vu) <= 0.0
    assert 0.0 <= res.current <= DMAP.i_max
    # the force the damper produces at that current opposes the rattle velocity too
    assert DMAP.force(vs - vu, res.current) * (vs - vu) <= 0.0


def test_reference_runs_on_true_states_and_is_passive_every_step() -> None:
    spec = RunSpec("rough", "quarter", "default", REFERENCE_PRESET, 1e-6, 3)
    res = run_simulation(spec)
    v = res.corner("rattle_velocity")
    assert np.all(res.corner("force_demand") * v <= 0.0)
    assert np.all((res.corner("current_command") >= 0.0) & (res.corner("current_command") <= 4.2))
    # it is fed the truth: its recorded tire force is the plant's
    assert np.array_equal(res.corner("tire_force_estimate"), res.corner("tire_force"))


def test_reference_on_the_full_car_feeds_each_corner_its_true_state() -> None:
    scenario = load_scenario("rough").model_copy(update={"duration": 1.0})
    cfg = CONTROLLER_PRESETS[REFERENCE_PRESET](CFG, None)
    res = sim.simulate(cfg, scenario, "full", true_state_reference=True)
    for c in res.corners:
        assert np.array_equal(res.corner("tire_force_estimate", c), res.corner("tire_force", c))
        assert np.all(res.corner("force_demand", c) * res.corner("rattle_velocity", c) <= 0.0)


def test_default_reference_weight_is_matched_to_the_compromise() -> None:
    cfg = CONTROLLER_PRESETS[REFERENCE_PRESET](CFG, None)
    w = cfg.controller.lqr_tire_weight
    assert w == pytest.approx(rb.reference_tire_weight(CORNER), rel=1e-12)
    g = rb.lqr_gain_plain(CAR, w, CFG.controller.lqr_travel_weight)
    active = rb.closed_loop_rms(CAR, g, Q)
    assert active.tire_force == pytest.approx(rb.passive_rms(CAR, 2000.0, Q).tire_force, rel=1e-4)
    assert cfg.controller.coil_compensation == "inverse"


def test_reference_tire_weight_must_be_positive() -> None:
    with pytest.raises(ValueError, match="tire weight > 0"):
        run_simulation(RunSpec("rough", "quarter", "default", REFERENCE_PRESET, -1.0, 3))


def test_compare_runs_the_reference_on_true_states() -> None:
    from semiactive.hil_sim.compare import run_comparison

    scenario = load_scenario("bump").model_copy(update={"duration": 2.0})
    cmp = run_comparison(CFG, scenario, "quarter", controllers=["passive", REFERENCE_PRESET])
    res = cmp.results[REFERENCE_PRESET]
    assert np.array_equal(res.corner("tire_force_estimate"), res.corner("tire_force"))
