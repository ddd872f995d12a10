"""Kalman estimator on the corner model: steady-state Riccati solution, covariance convergence,
in-model error, coil-lag prediction, and the closed loop against the Fig 4.5 filters."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from semiactive.config import ConfigError, CornerConfig, EstimatorConfig, load_config, parse_config
from semiactive.control.kalman import (
    KalmanEstimator,
    continuous_model,
    force_error_intensity,
    kalman_model,
    road_velocity_intensity,
)
from semiactive.control.pipeline import CornerPipeline
from semiactive.damper_file import default_damper_map

DT = 1e-3
CORNER = CornerConfig(
    sprung_mass=493, unsprung_mass=62, spring_stiffness=35600, tire_stiffness=277000, x=1.0, y=0.8
)
EST = EstimatorConfig(kind="kalman")


class LinearMap:
    """A linear damper as the 'map': the linear quarter car of the analytic checks."""

    i_max = 4.2

    def __init__(self, c: float) -> None:
        self.c = c

    def force(self, rattle_velocity: float, current: float) -> float:
        return -self.c * rattle_velocity


def test_discretisation_is_the_matrix_exponential() -> None:
    m = kalman_model(CORNER, EST, DT)
    ac, bc, _gc, c, d = continuous_model(CORNER)
    np.testing.assert_allclose(m.A, expm(ac * DT), rtol=1e-12, atol=1e-15)
    # B = int_0^dt e^(Ac s) ds Bc, by the trapezoid rule on a fine grid
    s = np.linspace(0.0, DT, 2001)
    integrand = np.array([expm(ac * si) @ bc for si in s])
    np.testing.assert_allclose(m.B, np.trapezoid(integrand, s, axis=0), rtol=1e-6, atol=1e-15)
    # the undamped model's modes are the quarter car's (Table 4.1: ~1.1 and ~11 Hz)
    freqs = sorted(w.imag / (2 * math.pi) for w in np.linalg.eigvals(ac) if w.imag > 1e-6)
    ms, mu, kp, kt = 493.0, 62.0, 35600.0, 277000.0
    k = np.array([[kp, -kp], [-kp, kp + kt]])
    mm = np.diag([ms, mu])
    exact = sorted(np.sqrt(np.linalg.eigvals(np.linalg.solve(mm, k)).real) / (2 * math.pi))
    assert freqs == pytest.approx(exact, rel=1e-3)
    assert c.shape == (2, 5) and d.shape == (2,)


def test_gain_is_the_dare_steady_state_and_the_riccati_recursion_converges_to_it() -> None:
    m = kalman_model(CORNER, EST, DT)
    a, c, q, r = m.A, m.C, m.Q, m.R
    # the DARE holds
    s = c @ m.P @ c.T + r
    rhs = a @ m.P @ a.T - a @ m.P @ c.T @ np.linalg.solve(s, c @ m.P @ a.T) + q
    np.testing.assert_allclose(m.P, rhs, rtol=1e-6, atol=1e-12 * np.abs(m.P).max())
    # the time-varying filter's covariance, from a vague prior, converges to it
    p = np.diag([1e-2, 1.0, 1e-4, 1.0, 1e6])
    for _ in range(20000):
        k = p @ c.T @ np.linalg.inv(c @ p @ c.T + r)
        p_post = (np.eye(5) - k @ c) @ p
        p = a @ p_post @ a.T + q
    np.testing.assert_allclose(k, m.gain, rtol=1e-4, atol=1e-9 * np.abs(m.gain).max())
    np.testing.assert_allclose(p_post, m.P_post, rtol=1e-4, atol=1e-9 * np.abs(m.P_post).max())
    # a stable filter
    assert max(abs(np.linalg.eigvals((np.eye(5) - m.gain @ c) @ a))) < 1.0


def test_in_model_error_matches_the_steady_state_covariance() -> None:
    """The linear quarter car driven by exactly the model's noises: the estimator's tire-force
    and rattle-velocity errors have the RMS the Riccati solution predicts."""
    kf = KalmanEstimator(CORNER, EST, DT, coil_time_constant=0.0)
    m = kf.model
    dmap = LinearMap(1500.0)
    rng = np.random.default_rng(3)
    chol = np.linalg.cholesky(m.Q)
    rs = np.sqrt(np.diag(m.R))
    x = np.zeros(5)
    x[4] = 0.0
    errs = []
    for k in range(30000):
        u = dmap.force(x[1] - x[3], 1.0)
        y = m.C @ x + m.D * u + rs * rng.standard_normal(2)
        kf.update(float(y[0]), float(y[1]))
        kf.commanded(1.0, dmap)
        if k > 2000:
            errs.append(np.array(kf.state_vector) - x)
        x = m.A @ x + m.B * u + chol @ rng.standard_normal(5)
    e = np.array(errs)
    emp = np.sqrt(np.mean(e**2, axis=0))
    pred = np.sqrt(np.diag(m.P_post))
    # the known input is computed at the estimated velocity, the true one at the true: the
    # difference is a small extra error; bounds 15 %
    np.testing.assert_allclose(emp[[0, 2]], pred[[0, 2]], rtol=0.15)


def test_rest_start_has_no_transient_and_zero_stays_zero() -> None:
    kf = KalmanEstimator(CORNER, EST, DT, coil_time_constant=0.01)
    dmap = default_damper_map()
    for _ in range(500):
        s = kf.update(0.0, 0.004)
        kf.commanded(2.0, dmap)
        assert s.travel == pytest.approx(0.004, abs=1e-9)
        assert abs(s.rattle_velocity) < 1e-9
        # the spring force at that travel rests on the tire (fe balances it on the body)
        assert s.tire_force == pytest.approx(-35600 * 0.004, abs=1e-6)
    kf.reset()
    s = kf.update(0.0, 0.0)
    assert (s.travel, s.sprung_velocity, s.tire_force) == (0.0, 0.0, 0.0)


def test_coil_current_follows_the_first_order_lag_of_the_commands() -> None:
    tau = 0.01
    kf = KalmanEstimator(CORNER, EST, DT, coil_time_constant=tau)
    dmap = default_damper_map()
    for n in range(1, 31):
        kf.update(0.0, 0.0)
        kf.commanded(2.0, dmap)
        assert kf.coil_current == pytest.approx(2.0 * (1.0 - math.exp(-n * DT / tau)), rel=1e-9)
    kf.commanded(99.0, dmap)  # clipped to the map's i_max like the coil
    assert kf.coil_current <= dmap.i_max
    kf.commanded(math.nan, dmap)
    assert math.isfinite(kf.coil_current)
    with pytest.raises(ValueError, match="coil_time_constant"):
        KalmanEstimator(CORNER, EST, DT, coil_time_constant=-1.0)


def test_noise_intensities_follow_the_road_class_and_the_sensor_spec() -> None:
    # Eq 2.27: K^2 = (2 pi n0)^2 Gd(n0) V with n0 = 1/(2 pi): class C Gd = 64e-6 m^3
    assert road_velocity_intensity("C", 15.0) == pytest.approx(0.5 * 64e-6 * 15.0)
    assert road_velocity_intensity("D", 15.0) == pytest.approx(4 * road_velocity_intensity("C", 15))
    m = kalman_model(CORNER, EST, DT)
    assert m.R[0, 0] == pytest.approx(0.05**2 + 0.002**2 / 12)
    assert m.R[1, 1] == pytest.approx(1e-4**2 + 1e-4**2 / 12)
    wu = math.sqrt((35600 + 277000) / 62)
    assert force_error_intensity(CORNER, EST) == pytest.approx(
        CORNER.static_tire_force**2 * wu / (2 * math.pi)
    )


def test_bad_estimator_config_is_one_line_errors() -> None:
    base = load_config("config/sts.yaml").model_dump(mode="json", exclude={"source"})
    base["controller"]["estimator"]["kind"] = "luenberger"
    with pytest.raises(ConfigError, match=r"controller\.estimator\.kind"):
        parse_config(base, "x.yaml")
    base["controller"]["estimator"] = {
        "kind": "kalman",
        "accel_noise_rms": 0,
        "accel_resolution": 0,
    }
    with pytest.raises(ConfigError, match="accel_noise_rms"):
        parse_config(base, "x.yaml")
    base["controller"]["estimator"] = {"kind": "kalman", "road_class": "Z"}
    with pytest.raises(ConfigError, match="road_class"):
        parse_config(base, "x.yaml")


def test_pipeline_uses_the_kalman_estimator_and_tells_it_the_commands() -> None:
    from semiactive.config import ControllerConfig

    cfg = ControllerConfig(kind="constant_current", constant_current=1.5, estimator=EST)
    p = CornerPipeline(CORNER, cfg, default_damper_map(), DT, coil_time_constant=0.02)
    assert isinstance(p.estimator, KalmanEstimator)
    for _ in range(100):
        p.step(0.0, 0.0, 0.0)
    assert p.estimator.coil_current == pytest.approx(1.5 * (1 - math.exp(-100 * DT / 0.02)))


def test_closed_loop_tire_force_estimate_beats_the_fig45_filters() -> None:
    """Class C road, 6 s, the adaptive law, default sensors: the Kalman estimate of the dynamic
    tire force has a smaller error and no phase lag (correlation) in the band the damper acts
    in (docs/control.md: 34 % against 59 % over 20 s)."""
    from scipy.signal import butter, sosfiltfilt

    from semiactive.hil_sim.scenario import parse_scenario
    from semiactive.hil_sim.simulate import simulate, with_controller

    base = load_config("config/sts.yaml")
    sc = parse_scenario(
        {
            "name": "c-short",
            "speed": 15.0,
            "seed": 4,
            "road": {"segments": [{"kind": "iso8608", "class": "C", "duration": 6.0}]},
        }
    )
    sos = butter(4, 25.0, fs=1000.0, output="sos")
    out = {}
    for kind in ("fig45", "kalman"):
        est = base.controller.estimator.model_copy(update={"kind": kind})
        res = simulate(with_controller(base, "adaptive", estimator=est), sc, "quarter")
        lt = sosfiltfilt(sos, res.corner("tire_force"))[1000:]
        le = sosfiltfilt(sos, res.corner("tire_force_estimate"))[1000:]
        out[kind] = (
            float(np.sqrt(np.mean((le - lt) ** 2) / np.mean(lt**2))),
            float(np.corrcoef(le, lt)[0, 1]),
        )
    assert out["kalman"][0] < 0.45 < out["fig45"][0]
    assert out["kalman"][1] > 0.93 > out["fig45"][1]


def test_lqr_always_runs_on_the_kalman_estimator() -> None:
    from semiactive.config import ControllerConfig

    p = CornerPipeline(CORNER, ControllerConfig(kind="lqr"), default_damper_map(), DT)
    assert isinstance(p.estimator, KalmanEstimator)
