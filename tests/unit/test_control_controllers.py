"""Control laws of sections 2.7 and 4.4: formulas, passivity, adaptive limits, current laws."""

from __future__ import annotations

import math
import typing

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from semiactive.config import AdaptiveConfig, ControllerConfig, CornerConfig, ScheduleStep
from semiactive.control.controllers import (
    Adaptive,
    CurrentSchedule,
    Demand,
    ForceController,
    handling_force,
    make_controller,
    passive_clip,
    rakheja_sankar_force,
)
from semiactive.control.estimator import CornerState

DT = 1e-3
CORNER = CornerConfig(
    sprung_mass=493, unsprung_mass=62, spring_stiffness=35600, tire_stiffness=277000, x=1.0, y=0.8
)
KINDS = typing.get_args(ControllerConfig.model_fields["kind"].annotation)
FORCE_KINDS = [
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
]


def _state(
    vs: float = 0.0,
    rv: float = 0.0,
    travel: float = 0.0,
    au: float = 0.0,
    tire: float = 0.0,
) -> CornerState:
    return CornerState(0.0, travel, vs, rv, 0.0, vs - rv, au, tire)


def _cfg(kind: str, **kw: typing.Any) -> ControllerConfig:
    if kind == "current_schedule" and "schedule" not in kw:
        kw["schedule"] = [ScheduleStep(current=1.0, duration=0.1)]
    return ControllerConfig(kind=kind, **kw)


def test_every_kind_has_a_controller() -> None:
    assert set(KINDS) == {*FORCE_KINDS, "passive", "constant_current", "current_schedule"}
    for kind in KINDS:
        ctl = make_controller(_cfg(kind), CORNER, DT)
        assert ctl.name == kind
        d = ctl.command(_state(vs=0.1, rv=-0.2, travel=0.01), 0.0)
        assert isinstance(d, Demand)
        assert d.is_force == (kind in FORCE_KINDS)
        assert math.isnan(d.current) == d.is_force


def test_skyhook_eq_2_29() -> None:
    ctl = make_controller(_cfg("skyhook", sky_damping=2000.0), CORNER, DT)
    assert ctl.command(_state(vs=0.3, rv=0.1), 0).force == pytest.approx(-600.0)
    assert ctl.command(_state(vs=0.3, rv=-0.1), 0).force == 0.0
    assert ctl.command(_state(vs=-0.3, rv=-0.1), 0).force == pytest.approx(600.0)


def test_skyhook_onoff_eq_2_30() -> None:
    ctl = make_controller(
        _cfg("skyhook_onoff", onoff_min_damping=300.0, onoff_max_damping=4000.0), CORNER, DT
    )
    assert ctl.command(_state(vs=0.3, rv=0.1), 0).force == pytest.approx(-400.0)
    assert ctl.command(_state(vs=0.3, rv=-0.1), 0).force == pytest.approx(30.0)


def test_groundhook_eq_2_31() -> None:
    ctl = make_controller(_cfg("groundhook", ground_damping=2500.0), CORNER, DT)
    # zu' = vs - rv
    assert ctl.command(_state(vs=0.0, rv=-0.2), 0).force == pytest.approx(500.0)  # zu' = 0.2
    assert ctl.command(_state(vs=0.0, rv=0.2), 0).force == pytest.approx(-500.0)  # zu' = -0.2
    assert ctl.command(_state(vs=0.5, rv=0.2), 0).force == 0.0  # zu' = 0.3, same sign as rv


def test_rakheja_sankar_eq_2_32_and_onoff_eq_2_33() -> None:
    rs = make_controller(_cfg("rakheja_sankar"), CORNER, DT)
    assert rs.command(_state(travel=0.01, rv=-0.1), 0).force == pytest.approx(356.0)
    assert rs.command(_state(travel=0.01, rv=0.1), 0).force == 0.0
    onoff = make_controller(
        _cfg("rakheja_sankar_onoff", onoff_min_damping=300.0, onoff_max_damping=4000.0),
        CORNER,
        DT,
    )
    assert onoff.command(_state(travel=0.01, rv=-0.1), 0).force == pytest.approx(400.0)
    assert onoff.command(_state(travel=0.01, rv=0.1), 0).force == pytest.approx(-30.0)


def test_linear_damper_emulation() -> None:
    ctl = make_controller(_cfg("linear", linear_damping=2000.0), CORNER, DT)
    assert ctl.command(_state(vs=0.3, rv=0.1), 0).force == pytest.approx(-200.0)
    assert ctl.command(_state(vs=-5.0, rv=-0.25), 0).force == pytest.approx(500.0)
    assert ctl.command(_state(rv=0.0), 0).force == 0.0
    with pytest.raises(ValueError, match="linear_damping"):
        from semiactive.control.controllers import Linear

        Linear(0.0)


def test_linear_config_rejects_bad_damping() -> None:
    from pydantic import ValidationError

    with pytest.raises(ValidationError):
        ControllerConfig(kind="linear", linear_damping=-1.0)


FINITE = st.floats(-1e4, 1e4, allow_nan=False, allow_infinity=False)


@settings(max_examples=300, deadline=None)
@given(
    kind=st.sampled_from(FORCE_KINDS),
    vs=FINITE,
    rv=FINITE,
    travel=st.floats(-1.0, 1.0),
    au=FINITE,
    tire=st.floats(-2e4, 2e4),
)
def test_every_force_law_is_passive(
    kind: str, vs: float, rv: float, travel: float, au: float, tire: float
) -> None:
    ctl = make_controller(_cfg(kind), CORNER, DT)
    for _ in range(3):  # a few steps so the adaptive law also runs with alpha > 0
        f = ctl.command(_state(vs=vs, rv=rv, travel=travel, au=au, tire=tire), 0.0).force
        assert f * rv <= 0.0
        assert math.isfinite(f)


def _adaptive(**adaptive: float) -> Adaptive:
    ctl = make_controller(_cfg("adaptive", adaptive=AdaptiveConfig(**adaptive)), CORNER, DT)
    assert isinstance(ctl, Adaptive)
    return ctl


def _saturate(ctl: Adaptive) -> None:
    """Drive alpha to 1: a tire force far beyond Fstat saturates both branches."""
    for _ in range(round(2.0 / DT)):
        ctl.command(_state(tire=2.0 * CORNER.static_tire_force), 0.0)
    assert (ctl.alpha, ctl.alpha_s) == (1.0, 1.0)


@settings(max_examples=200, deadline=None)
@given(rv=FINITE, travel=st.floats(-0.2, 0.2), au=FINITE)
def test_adaptive_is_rakheja_sankar_at_alpha_zero(rv: float, travel: float, au: float) -> None:
    ctl = _adaptive()  # default handling lead: it must not leak into the R-S law
    assert ctl.handling_lead > 0.0
    ctl.command(_state(au=-au), 0.0)  # a previous zu'' so the predicted one differs
    s = _state(rv=rv, travel=travel, au=au, tire=0.0)  # no tire force: alpha stays 0
    f = ctl.command(s, 0.0).force
    assert ctl.alpha == 0.0
    assert f == rakheja_sankar_force(s, CORNER.spring_stiffness)


def test_adaptive_is_the_handling_law_eq_4_8_at_alpha_one() -> None:
    ctl = _adaptive(handling_lead=0.0)  # the literal law
    fstat = CORNER.static_tire_force
    _saturate(ctl)
    for rv, travel, au in [
        (0.1, 0.01, 30.0),
        (-0.1, 0.01, 30.0),
        (0.2, -0.02, -5.0),
        (-0.3, 0.0, 9.0),
    ]:
        s = _state(rv=rv, travel=travel, au=au, tire=2.0 * fstat)
        f = ctl.command(s, 0.0).force
        assert f == handling_force(s, CORNER.spring_stiffness, CORNER.unsprung_mass)
        raw = CORNER.spring_stiffness * travel - CORNER.unsprung_mass * au
        assert f == (raw if raw * rv <= 0 else 0.0)
    ctl.reset()
    assert (ctl.alpha_f, ctl.alpha_s, ctl.alpha) == (0.0, 0.0, 0.0)


def test_handling_lead_predicts_the_unsprung_accel_along_its_slope() -> None:
    lead = 0.04
    ctl = _adaptive(handling_lead=lead)
    _saturate(ctl)  # last zu'' seen: 0
    kp, mu = CORNER.spring_stiffness, CORNER.unsprung_mass
    slope = 2000.0  # m/s^3: zu'' rises 2 m/s^2 per cycle
    for k, (rv, travel) in enumerate([(0.1, 0.01), (-0.1, 0.01), (0.2, -0.02), (-0.3, 0.0)]):
        au = slope * DT * (k + 1)
        s = _state(rv=rv, travel=travel, au=au, tire=2.0 * CORNER.static_tire_force)
        f = ctl.command(s, 0.0).force
        predicted = au + lead * slope  # zu''(t + lead) of the ramp
        assert f == pytest.approx(passive_clip(kp * travel - mu * predicted, rv), rel=1e-12)
        assert f * rv <= 0.0


def test_handling_lead_needs_a_previous_sample() -> None:
    ctl = _adaptive(handling_lead=0.04)
    _saturate(ctl)
    ctl.reset()
    assert ctl.predicted_unsprung_accel(7.0) == 7.0  # first cycle after reset: no slope
    assert ctl.predicted_unsprung_accel(9.0) == pytest.approx(9.0 + 0.04 / DT * 2.0)
    assert ctl.predicted_unsprung_accel(math.nan) != ctl.predicted_unsprung_accel(math.nan)
    assert ctl.predicted_unsprung_accel(3.0) == 3.0  # after a NaN: no slope either


@settings(max_examples=200, deadline=None)
@given(
    rv=FINITE,
    travel=st.floats(-1.0, 1.0),
    au0=FINITE,
    au1=FINITE,
    tire=st.floats(-2e4, 2e4),
)
def test_adaptive_with_the_lead_stays_passive(
    rv: float, travel: float, au0: float, au1: float, tire: float
) -> None:
    ctl = _adaptive(handling_lead=0.04, velocity_lead=0.04)
    for au in (au0, au1, au0):  # changing zu'': the prediction extrapolates far
        f = ctl.command(_state(rv=rv, travel=travel, au=au, tire=tire), 0.0).force
        assert math.isfinite(f)
        assert f * rv <= 0.0


def test_velocity_lead_is_the_map_velocity_of_the_adaptive_law_only() -> None:
    s = CornerState(0.0, 0.01, 0.2, 0.3, -5.0, -0.1, 1.0, 0.0)
    assert _adaptive(velocity_lead=0.04).map_velocity(s) == pytest.approx(0.3 - 0.04 * 5.0)
    assert _adaptive(velocity_lead=0.0).map_velocity(s) == 0.3
    for kind in [k for k in FORCE_KINDS if k != "adaptive"]:
        ctl = make_controller(_cfg(kind), CORNER, DT)
        assert isinstance(ctl, ForceController)
        assert ctl.map_velocity(s) == 0.3


def test_negative_leads_are_rejected() -> None:
    with pytest.raises(ValueError, match="handling_lead"):
        AdaptiveConfig(handling_lead=-0.01)
    with pytest.raises(ValueError, match="velocity_lead"):
        AdaptiveConfig(velocity_lead=-0.01)
    adaptation = _adaptive().adaptation
    with pytest.raises(ValueError, match=">= 0 s"):
        Adaptive(adaptation, 1.0, 1.0, handling_lead=-1.0)


def test_adaptive_in_between_is_eq_4_10() -> None:
    ctl = _adaptive(handling_lead=0.0)
    for _ in range(30):
        ctl.command(_state(tire=0.9 * CORNER.static_tire_force), 0.0)
    a = ctl.alpha
    assert 0.0 < a < 1.0
    s = _state(rv=-0.1, travel=0.01, au=-20.0, tire=0.9 * CORNER.static_tire_force)
    f = ctl.command(s, 0.0).force
    a = ctl.alpha  # the alpha used for this step
    assert f == pytest.approx(CORNER.spring_stiffness * 0.01 + a * CORNER.unsprung_mass * 20.0)


def test_current_controllers() -> None:
    assert (
        make_controller(_cfg("passive", passive_current=2.0), CORNER, DT)
        .command(_state(), 0)
        .current
        == 2.0
    )
    assert (
        make_controller(_cfg("constant_current", constant_current=3.3), CORNER, DT)
        .command(_state(), 5.0)
        .current
        == 3.3
    )


def test_schedule_repeats_from_the_first_call() -> None:
    steps = [ScheduleStep(current=1.0, duration=0.5), ScheduleStep(current=2.0, duration=0.25)]
    ctl = make_controller(_cfg("current_schedule", schedule=steps), CORNER, DT)
    assert isinstance(ctl, CurrentSchedule) and ctl.repeat
    got = [ctl.command(_state(), 100.0 + t).current for t in (0.0, 0.49, 0.5, 0.74, 0.75, 1.3, 1.6)]
    assert got == [1.0, 1.0, 2.0, 2.0, 1.0, 2.0, 1.0]
    ctl.reset()
    assert ctl.command(_state(), 7.0).current == 1.0  # restarted at the new first call


def test_schedule_without_repeat_holds_the_last_step() -> None:
    steps = [ScheduleStep(current=1.0, duration=0.5), ScheduleStep(current=2.0, duration=0.25)]
    ctl = CurrentSchedule("s", steps, repeat=False)
    assert [ctl.current(t) for t in (0.0, 0.6, 0.75, 100.0)] == [1.0, 2.0, 2.0, 2.0]


def test_force_controllers_share_the_base() -> None:
    for kind in FORCE_KINDS:
        assert isinstance(make_controller(_cfg(kind), CORNER, DT), ForceController)


@settings(max_examples=200, deadline=None)
@given(
    rv=FINITE,
    travel=st.floats(-0.2, 0.2),
    au=FINITE,
    tire=st.floats(-2e4, 2e4),
    steps=st.integers(1, 40),
)
def test_literal_adaptive_is_exactly_eq_4_10_4_11(
    rv: float, travel: float, au: float, tire: float, steps: int
) -> None:
    """Both leads 0: the force is kp (zs - zu) - alpha mu zu'' (Eq 4.10, alpha of Eq 4.11
    from the adaptation), passivity-clipped, mapped at the estimated rattle velocity."""
    from semiactive.control.adaptation import AlphaAdaptation
    from semiactive.control.controllers import adaptive_force

    ctl = _adaptive(handling_lead=0.0, velocity_lead=0.0)
    ref = AlphaAdaptation(AdaptiveConfig(), CORNER.static_tire_force, DT)
    for k in range(steps):
        s = _state(rv=rv, travel=travel, au=au * (-1) ** k, tire=tire)
        f = ctl.command(s, 0.0).force
        _, _, alpha = ref.update(tire)
        assert ctl.alpha == alpha
        kp, mu = CORNER.spring_stiffness, CORNER.unsprung_mass
        assert f == adaptive_force(s, kp, mu, alpha)
        assert ctl.map_velocity(s) == s.rattle_velocity


def test_solved_loop_satisfies_eq_4_10_with_the_plant_relation() -> None:
    """loop: solved gives the Fd for which Eq 4.10 holds with mu zu'' = kp q - Fd + Ftire."""
    ctl = make_controller(
        _cfg("adaptive", adaptive=AdaptiveConfig(handling_lead=0, velocity_lead=0, loop="solved")),
        CORNER,
        DT,
    )
    assert isinstance(ctl, Adaptive)
    kp, mu = CORNER.spring_stiffness, CORNER.unsprung_mass
    fstat = CORNER.static_tire_force
    for _ in range(30):
        ctl.command(_state(tire=0.9 * fstat), 0.0)
    for travel, tire, rv in [(0.01, 300.0, -0.2), (-0.02, -500.0, 0.3), (0.01, -800.0, -0.1)]:
        s = _state(rv=rv, travel=travel, tire=tire)
        f = ctl.command(s, 0.0).force
        a = ctl.alpha
        assert 0.0 < a < 1.0
        unclipped = kp * travel - a / (1 - a) * tire
        assert f == pytest.approx(passive_clip(unclipped, rv))
        if f != 0.0:
            zu_acc = (kp * travel - f + tire) / mu
            assert f == pytest.approx(kp * travel - a * mu * zu_acc)
    _saturate(ctl)  # alpha = 1: push the tire force to 0 as hard as allowed
    f = ctl.command(_state(rv=-0.1, travel=0.0, tire=200.0), 0.0).force
    assert f < -1e6 or f == 0.0
    f = ctl.command(_state(rv=-0.1, travel=0.0, tire=-200.0), 0.0).force
    assert f > 1e6


def test_coil_inverse_reaches_the_target_in_one_cycle_or_drives_at_the_limit() -> None:
    from semiactive.control.pipeline import coil_inverse

    g = -math.expm1(-DT / 0.01)
    for coil, target in [(0.0, 0.1), (1.0, 1.05), (2.0, 1.97)]:
        u = coil_inverse(target, coil, g, 4.2)
        assert coil + g * (u - coil) == pytest.approx(target)
    assert coil_inverse(4.0, 0.0, g, 4.2) == 4.2
    assert coil_inverse(0.0, 3.0, g, 4.2) == 0.0
    assert coil_inverse(math.nan, 1.0, g, 4.2) == 0.0


def test_pipeline_coil_compensation_makes_the_coil_follow_the_map_current() -> None:
    """With coil_compensation inverse the simulated first-order coil reaches the current the
    inverse map asks for within one cycle whenever the step is within the amplifier's range."""
    from semiactive.control.pipeline import CornerPipeline
    from semiactive.damper_file import default_damper_map

    dmap = default_damper_map()
    tau = 0.01
    g = -math.expm1(-DT / tau)
    cfg = ControllerConfig(kind="linear", linear_damping=2000.0, coil_compensation="inverse")
    plain = CornerPipeline(CORNER, cfg.model_copy(update={"coil_compensation": "none"}), dmap, DT)
    comp = CornerPipeline(CORNER, cfg, dmap, DT, coil_time_constant=tau)
    coil = 0.0
    for k in range(200):
        travel = 0.01 * math.sin(2 * math.pi * 2.0 * k * DT)
        want = plain.step(0.0, travel, k * DT).current
        u = comp.step(0.0, travel, k * DT).current
        coil += g * (u - coil)
        if k > 20:
            assert coil == pytest.approx(want, abs=1e-9) or u in (0.0, dmap.i_max)


BASELINES = ["skyhook_groundhook", "skyhook_add", "lqr", "linear"]


@settings(max_examples=300, deadline=None)
@given(
    kind=st.sampled_from(BASELINES),
    acc=FINITE,
    vs=FINITE,
    rv=FINITE,
    vu=FINITE,
    travel=st.floats(-1.0, 1.0),
    tire=st.floats(-2e4, 2e4),
)
def test_baselines_are_passive_at_every_step(
    kind: str, acc: float, vs: float, rv: float, vu: float, travel: float, tire: float
) -> None:
    """Fd * v <= 0 for any estimated state (also an inconsistent one: zu' != zs' - v)."""
    ctl = make_controller(_cfg(kind), CORNER, DT)
    s = CornerState(acc, travel, vs, rv, 0.0, vu, 0.0, tire)
    f = ctl.command(s, 0.0).force
    assert f * rv <= 0.0
    assert math.isfinite(f)


def test_skyhook_groundhook_hybrid_blends_eq_2_29_and_2_31() -> None:
    from semiactive.control.controllers import groundhook_force, skyhook_force

    states = [_state(vs=0.3, rv=0.1), _state(vs=-0.2, rv=0.3), _state(vs=0.1, rv=-0.4)]
    for w in (0.0, 0.3, 1.0):
        ctl = make_controller(
            _cfg("skyhook_groundhook", hybrid_weight=w, sky_damping=2000, ground_damping=5000),
            CORNER,
            DT,
        )
        for s in states:
            want = w * skyhook_force(s, 2000.0) + (1 - w) * groundhook_force(s, 5000.0)
            assert ctl.command(s, 0.0).force == pytest.approx(want)
    with pytest.raises(ValueError):
        ControllerConfig(kind="skyhook_groundhook", hybrid_weight=1.5)


def test_skyhook_add_switches_at_the_crossover_frequency() -> None:
    ctl = make_controller(
        _cfg("skyhook_add", add_crossover_hz=2.0, onoff_min_damping=300, onoff_max_damping=4000),
        CORNER,
        DT,
    )
    wc = 2 * math.pi * 2.0
    # a body sinusoid below the crossover (|a| = w |v| < wc |v|): skyhook region, d_max
    low = CornerState(0.9 * wc * 0.1, 0.0, 0.1, 0.2, 0.0, -0.1, 0.0, 0.0)
    high = CornerState(1.1 * wc * 0.1, 0.0, 0.1, 0.2, 0.0, -0.1, 0.0, 0.0)
    assert ctl.command(low, 0.0).force == pytest.approx(-4000 * 0.2)
    assert ctl.command(high, 0.0).force == pytest.approx(-300 * 0.2)


def test_lqr_gain_is_optimal_for_its_cost_on_the_linear_quarter_car() -> None:
    """K from the Riccati equation: the closed loop is stable and the H2 cost under white road
    velocity is lower than with any gain perturbed by +-10 % in one component."""
    import numpy as np
    from scipy.linalg import solve_continuous_lyapunov

    from semiactive.control.controllers import lqr_gain

    ms, mu, kp, kt = 493.0, 62.0, 35600.0, 277000.0
    wa, wt, wq = 1.0, 1.0 / 300.0**2, 1.0 / 0.03**2
    k0 = np.array(lqr_gain(CORNER, wa, wt, wq))
    a = np.array(
        [[0, 1, 0, -1], [-kp / ms, 0, 0, 0], [0, 0, 0, 1], [kp / mu, 0, -kt / mu, 0]], float
    )
    b = np.array([0, 1 / ms, 0, -1 / mu])
    g = np.array([[0.0], [0.0], [-1.0], [0.0]])

    def cost(k: np.ndarray) -> float:
        acl = a - np.outer(b, k)
        assert max(np.linalg.eigvals(acl).real) < 0.0
        x = solve_continuous_lyapunov(acl, -g @ g.T)
        # z = [zs'', Ftire, q] with u = -k x
        cz = np.array([[-kp / ms, 0, 0, 0], [0, 0, -kt, 0], [1, 0, 0, 0]], float)
        cz[0] -= k / ms
        w = np.diag([wa, wt, wq])
        return float(np.trace(cz @ x @ cz.T @ w))

    j0 = cost(k0)
    for i in range(4):
        for f in (0.9, 1.1):
            k = k0.copy()
            k[i] *= f
            assert cost(k) > j0

    # more weight on the tire force lowers its closed-loop variance
    def tire_var(k: np.ndarray) -> float:
        x = solve_continuous_lyapunov(a - np.outer(b, k), -g @ g.T)
        return float(x[2, 2])

    k_road = np.array(lqr_gain(CORNER, wa, 10 * wt, wq))
    assert tire_var(k_road) < tire_var(k0)
    ctl = make_controller(_cfg("lqr"), CORNER, DT)
    assert isinstance(ctl, ForceController)
    with pytest.raises(ValueError, match="lqr_accel_weight"):
        ControllerConfig(kind="lqr", lqr_accel_weight=0.0)
