"""The default law ``clipped_optimal``: the design, passivity, the road schedule, the preview."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from semiactive.config import (
    ClippedOptimalConfig,
    ConfigError,
    ControllerConfig,
    CornerConfig,
    builtin_config_path,
    load_config,
)
from semiactive.control.clipped_optimal import ClippedOptimal, lag_lqr_design
from semiactive.control.controllers import lqr_gain
from semiactive.control.estimator import CornerState
from semiactive.control.pipeline import CornerPipeline, VehicleController
from semiactive.control.preview import GRID_STEP, RoadPreview
from semiactive.damper_file import default_damper_map

DT = 1e-3
TAU = 0.010
CORNER = CornerConfig(
    sprung_mass=493, unsprung_mass=62, spring_stiffness=35600, tire_stiffness=277000, x=1.0, y=0.8
)
W = (1.0, 1.0 / 300.0**2, 1.0 / 0.03**2)


def _models(lag: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Discrete (A, B, G, Cz) of the design model, rebuilt here independently."""
    from scipy.linalg import expm

    ms, mu, kp, kt = 493.0, 62.0, 35600.0, 277000.0
    n = 5 if lag else 4
    a = np.zeros((n, n))
    b = np.zeros(n)
    g = np.zeros(n)
    a[0, 1], a[0, 3], a[1, 0], a[2, 3], a[3, 0], a[3, 2] = 1, -1, -kp / ms, 1, kp / mu, -kt / mu
    g[2] = -1.0
    if lag:
        a[1, 4], a[3, 4], a[4, 4], b[4] = 1 / ms, -1 / mu, -1 / TAU, 1 / TAU
    else:
        b[1], b[3] = 1 / ms, -1 / mu
    m = np.zeros((n + 2, n + 2))
    m[:n, :n], m[:n, n], m[:n, n + 1] = a, b, g
    e = expm(m * DT)
    cz = np.zeros((3, n))
    cz[0, 0], cz[1, 2], cz[2, 0] = -kp / ms, -kt, 1.0
    if lag:
        cz[0, 4] = 1 / ms
    return e[:n, :n], e[:n, n], e[:n, n + 1], cz


def test_lag_free_design_is_the_continuous_lqr() -> None:
    """Without the lag state and at 1 kHz, the discrete design is the continuous LQR of the
    ``lqr`` baseline (same model, same cost) within a few per cent."""
    d = lag_lqr_design(CORNER, *W, 1e-9, TAU, DT, model_coil_lag=False)
    k_cont = lqr_gain(CORNER, *W)
    for a, b in zip(d.gain, k_cont, strict=True):
        assert a == pytest.approx(b, rel=0.1)


def _h2_cost(ad: np.ndarray, bk: np.ndarray, g: np.ndarray, cz: np.ndarray) -> float:
    """Stationary cost sum w_i E[z_i^2] of x+ = (A - B K) x + G w, w white of unit variance."""
    from scipy.linalg import solve_discrete_lyapunov

    acl = ad - bk
    x = solve_discrete_lyapunov(acl, np.outer(g, g), method="bilinear")
    return float(np.trace(np.diag(W) @ cz @ x @ cz.T))


def test_the_lag_aware_gain_beats_the_lag_free_one_on_the_lagged_plant() -> None:
    """On the plant with the 10 ms force lag, the gain designed with the lag has a lower H2
    cost (accel, tire force, travel) than the lag-free LQR applied as if there were no lag."""
    ad, b, g, cz = _models(lag=True)
    lagged = lag_lqr_design(CORNER, *W, 1.0, TAU, DT)
    free = lag_lqr_design(CORNER, *W, 1.0, TAU, DT, model_coil_lag=False)
    k_lag = np.array(lagged.gain)
    k_free = np.array([*free.gain, 0.0])  # ignores the force state
    c_lag = _h2_cost(ad, np.outer(b, k_lag), g, cz)
    c_free = _h2_cost(ad, np.outer(b, k_free), g, cz)
    assert np.max(np.abs(np.linalg.eigvals(ad - np.outer(b, k_lag)))) < 1.0
    assert c_lag < c_free


def test_preview_taps_lower_the_cost_of_a_known_bump() -> None:
    """The LQ preview feed-forward (taps of the design) lowers the quadratic cost of the
    linear lagged model over a known cosine bump, against the state feedback alone."""
    ad, b, g, cz = _models(lag=True)
    step = 0.005
    d = lag_lqr_design(CORNER, *W, 1.0, TAU, DT, preview_horizon=0.1, preview_step=step)
    k = np.array(d.gain)
    n = 2000
    t = np.arange(n + 400) * DT
    zr = np.where((t > 0.5) & (t < 0.6), 0.03 * (1 - np.cos(2 * np.pi * (t - 0.5) / 0.1)), 0.0)
    w = np.diff(zr, append=0.0) / DT
    per = round(step / DT)
    ms = 493.0

    def run(preview: bool) -> float:
        x = np.zeros(5)
        cost = 0.0
        for j in range(n):
            u = -k @ x
            if preview:
                rises = [
                    zr[j + (m + 1) * per] - zr[j + m * per] for m in range(len(d.preview_taps))
                ]
                u -= sum(tp * r for tp, r in zip(d.preview_taps, rises, strict=True))
            z = cz @ x
            cost += (W[0] * z[0] ** 2 + W[1] * z[1] ** 2 + W[2] * z[2] ** 2) * DT
            cost += 1.0 * W[0] / ms**2 * u * u * DT
            x = ad @ x + b * u + g * w[j]
        return cost

    assert run(True) < 0.8 * run(False)


def _ctl(cfg: ClippedOptimalConfig | None = None) -> ClippedOptimal:
    ctl = ClippedOptimal(CORNER, cfg or ClippedOptimalConfig(), 1.0, DT, TAU)
    return ctl


class _ForceSource:
    def __init__(self, f: float) -> None:
        self.f = f

    @property
    def damper_force(self) -> float:
        return self.f


finite = st.floats(-1e4, 1e4, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(
    acc=finite,
    vs=st.floats(-5, 5),
    rv=st.floats(-5, 5),
    vu=st.floats(-5, 5),
    travel=st.floats(-0.2, 0.2),
    tire=finite,
    fd=finite,
    ff=finite,
)
def test_clipped_optimal_is_passive_at_every_step(
    acc: float, vs: float, rv: float, vu: float, travel: float, tire: float, fd: float, ff: float
) -> None:
    """Fd v <= 0 for the demanded force whatever the (even inconsistent) state, force state
    and feed-forward, and the inverse map's current is in [0, i_max]."""
    ctl = _ctl(ClippedOptimalConfig(tire_weights=[1e-6, 1e-5], roughness=[0.1, 0.3]))
    ctl.bind_force_source(_ForceSource(fd))
    ctl.feedforward = ff
    s = CornerState(acc, travel, vs, rv, 0.0, vu, 0.0, tire)
    f = ctl.force(s, 0.0)
    assert math.isfinite(f)
    assert f * rv <= 0.0
    dmap = default_damper_map()
    i = dmap.current_for(rv, f)
    assert 0.0 <= i <= dmap.i_max


def test_the_gain_is_blended_by_the_estimated_roughness() -> None:
    cfg = ClippedOptimalConfig(
        tire_weights=[1e-6, 1e-5], roughness=[0.1, 0.3], roughness_window=0.5
    )
    ctl = _ctl(cfg)
    g0, g1 = ctl._gains
    assert ctl._gain(0.05) == g0 and ctl.blend == 0.0
    assert ctl._gain(0.5) == g1 and ctl.blend == 1.0
    mid = ctl._gain(0.2)
    assert ctl.blend == pytest.approx(0.5)
    assert mid == pytest.approx(tuple(0.5 * (a + b) for a, b in zip(g0, g1, strict=True)))
    # the roughness is the running RMS of Ftire / Fstat: a constant ratio r converges to r
    fstat = CORNER.static_tire_force
    s = CornerState(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.25 * fstat)
    for _ in range(5000):
        ctl.force(s, 0.0)
    assert ctl.roughness == pytest.approx(0.25, rel=1e-3)
    assert ctl.blend == pytest.approx(0.75, rel=1e-2)
    # an impact beyond the static load counts as the static load (the ratio is clipped at 1)
    ctl.reset()
    big = CornerState(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 3.0 * fstat)
    for _ in range(5000):
        ctl.force(big, 0.0)
    assert ctl.roughness == pytest.approx(1.0, rel=1e-3)


def test_schedule_config_errors_are_user_errors(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="same number"):
        ClippedOptimalConfig(tire_weights=[1e-6, 1e-5], roughness=[0.1])
    with pytest.raises(ValueError, match="strictly increasing"):
        ClippedOptimalConfig(tire_weights=[1e-6, 1e-5], roughness=[0.3, 0.1])
    data = yaml.safe_load(builtin_config_path().read_text())
    data["controller"]["clipped_optimal"] = {"tire_weights": [1e-5], "roughness": [0.1, 0.2]}
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match="same number"):
        load_config(path)


def test_the_coil_lag_is_compensated_once() -> None:
    with pytest.raises(ValueError, match="coil_compensation must be none"):
        ControllerConfig(kind="clipped_optimal", coil_compensation="inverse")
    ControllerConfig(
        kind="clipped_optimal",
        coil_compensation="inverse",
        clipped_optimal=ClippedOptimalConfig(model_coil_lag=False),
    )


def test_default_controller_is_clipped_optimal_on_the_kalman_filter() -> None:
    assert ControllerConfig().kind == "clipped_optimal"
    cfg = load_config(builtin_config_path())
    assert cfg.controller.kind == "clipped_optimal"
    pipe = CornerPipeline(cfg.vehicle.corner("fl"), cfg.controller, default_damper_map(), DT)
    assert type(pipe.estimator).__name__ == "KalmanEstimator"
    r = None
    for k in range(200):
        r = pipe.step(0.5 * math.sin(0.05 * k), 0.01 * math.sin(0.07 * k), k * DT)
    assert r is not None and 0.0 <= r.current <= 4.2 and 0.0 <= r.alpha <= 1.0


# ---------------------------------------------------------------------------------------------
# wheelbase preview


def _preview_delay(speed_of: list[float], wheelbase: float = 2.956) -> float:
    """Time [s] between the front and the rear wheel meeting a road step, from the preview."""
    p = RoadPreview((wheelbase, wheelbase), DT)
    step_at = None
    for k, v in enumerate(speed_of):
        d_front = -0.05 if (p.distance > 1.0) else 0.0  # step up of 5 cm under the front
        if d_front and step_at is None:
            step_at = k
        # the road height is zu - d: a wheel at rest with its tire deflected -5 cm reads +5 cm
        assert p.update(v, (0.0, d_front), (0.0, d_front))
        under_rear = p.rear_height(0)
        if under_rear is not None and under_rear > 0.025:
            assert step_at is not None
            return (k - step_at) * DT
    raise AssertionError("the step never reached the rear wheel")


@pytest.mark.parametrize("speed", [5.0, 15.0, 35.0])
def test_preview_delay_is_wheelbase_over_speed(speed: float) -> None:
    delay = _preview_delay([speed] * 5000)
    assert delay == pytest.approx(2.956 / speed, abs=2 * DT + 2 * GRID_STEP / speed)


def test_preview_delay_at_varying_speed_is_the_distance() -> None:
    """Accelerating from 10 to 20 m/s: the rear meets the step once the car has covered a
    wheelbase since the front did, i.e. the delay solves integral v dt = wheelbase."""
    accel = 20.0  # m/s^2
    speeds = [10.0 + accel * k * DT for k in range(3000)]
    delay = _preview_delay(speeds)
    # the front meets the step at distance ~1 m, i.e. at t0: 10 t0 + 10 t0^2 = 1
    t0 = (-10 + math.sqrt(100 + 40)) / 20
    v0 = 10 + accel * t0
    want = (-v0 + math.sqrt(v0 * v0 + 2 * accel * 2.956)) / accel
    assert delay == pytest.approx(want, abs=3 * DT)


@pytest.mark.parametrize("speed", [None, math.nan, 0.5, -10.0])
def test_no_valid_speed_means_no_preview(speed: float | None) -> None:
    p = RoadPreview((2.9, 2.9), DT)
    for _ in range(1000):
        p.update(20.0, (0.1, 0.01), (0.1, 0.01))
    assert p.rises(0, 0.005, 10)
    assert not p.update(speed, (0.1, 0.01), (0.1, 0.01))
    assert p.rises(0, 0.005, 10) == [] and p.rises(1, 0.005, 10) == []
    # speed back: nothing until the front has covered a wheelbase again
    p.update(20.0, (0.0, 0.0), (0.0, 0.0))
    assert p.rises(0, 0.005, 10) == []


def _full_cfg(preview: bool) -> object:
    cfg = load_config(builtin_config_path())
    co = cfg.controller.clipped_optimal.model_copy(update={"preview": preview})
    ctl = cfg.controller.model_copy(update={"clipped_optimal": co})
    return cfg.model_copy(update={"controller": ctl})


def _drive(vc: VehicleController, speed: float | None, n: int = 600) -> list[list[float]]:
    out = []
    for k in range(n):
        t = k * DT
        tr = [0.01 * math.sin(40 * t + j) for j in range(4)]
        res = vc.step(0.3 * math.sin(30 * t), 0.01, -0.02, tr, t, speed)
        out.append([r.current for r in res])
    return out


def test_vehicle_without_speed_is_the_controller_without_preview() -> None:
    dmap = default_damper_map()
    plain = _drive(VehicleController(_full_cfg(False), dmap, DT), 20.0)  # type: ignore[arg-type]
    no_speed = _drive(VehicleController(_full_cfg(True), dmap, DT), None)  # type: ignore[arg-type]
    with_speed = _drive(VehicleController(_full_cfg(True), dmap, DT), 20.0)  # type: ignore[arg-type]
    assert no_speed == plain
    # with a speed the rear corners differ once the front has covered the wheelbase
    late = 2.956 / 20.0 / DT + 50
    assert any(
        a[2:] != b[2:] for a, b in zip(with_speed[int(late) :], plain[int(late) :], strict=True)
    )
    assert all(a[:2] == b[:2] for a, b in zip(with_speed, plain, strict=True))


# ---------------------------------------------------------------------------------------------
# sensors as they come (issue 20 item 8)


def test_kalman_does_not_correct_with_a_held_sample() -> None:
    """Without a fresh sample the Kalman state is the prediction alone: whatever values come
    with ``fresh=False`` change nothing."""
    from semiactive.config import EstimatorConfig
    from semiactive.control.kalman import KalmanEstimator

    dmap = default_damper_map()
    a = KalmanEstimator(CORNER, EstimatorConfig(), DT, TAU)
    b = KalmanEstimator(CORNER, EstimatorConfig(), DT, TAU)
    for k in range(50):
        for est in (a, b):
            est.update(0.3 * math.sin(0.1 * k), 0.005 * math.sin(0.05 * k))
            est.commanded(1.0, dmap)
    sa = a.update(5.0, 0.05, fresh=False)
    sb = b.update(-5.0, -0.05, fresh=False)
    assert a.state_vector == b.state_vector
    assert sa.rattle_velocity == sb.rattle_velocity and sa.tire_force == sb.tire_force
    c = a.update(5.0, 0.05, fresh=True)
    assert c.travel != sa.travel  # a fresh sample is used


def _rattle_errors(estimator_kind: str, use_flags: bool, every: int = 5) -> tuple[float, float]:
    """RMS errors of the estimated rattle velocity [m/s] and acceleration [m/s^2] against the
    true ones, travel a 2 Hz
    sinusoid of 2 cm sampled every ``every`` cycles (5: 200 Hz) and held at the 1 kHz control
    rate."""
    from semiactive.config import EstimatorConfig
    from semiactive.control.estimator import CornerEstimator

    est = CornerEstimator(CORNER, EstimatorConfig(kind=estimator_kind), DT)  # type: ignore[arg-type]
    w = 2 * math.pi * 2.0
    held = 0.0
    errs = []
    errs_a = []
    for k in range(4000):
        t = k * DT
        fresh = k % every == 0
        if fresh:
            held = 0.02 * math.sin(w * t)
        s = est.update(0.0, held, fresh or not use_flags)
        if k > 1000:
            # the estimate of a held sample refers to the sample's time (the last fresh one)
            t_sample = (k - k % every) * DT if use_flags else t
            errs.append(s.rattle_velocity - 0.02 * w * math.cos(w * t_sample))
            errs_a.append(s.rattle_accel + 0.02 * w * w * math.sin(w * t_sample))
    return (
        math.sqrt(sum(e * e for e in errs) / len(errs)),
        math.sqrt(sum(e * e for e in errs_a) / len(errs_a)),
    )


def test_fig45_differentiates_a_200_hz_sensor_over_its_interval() -> None:
    """The staircase of a 200 Hz travel differentiated at 1 kHz has spikes of 5x the slope;
    told which samples are fresh, the filters run at the sample interval and the rattle
    velocity is as good as from a 1 kHz sensor (the error left is the 30 Hz low-pass lag)."""
    told = _rattle_errors("fig45", use_flags=True)
    blind = _rattle_errors("fig45", use_flags=False)
    at_1khz = _rattle_errors("fig45", use_flags=True, every=1)
    for i in (0, 1):  # velocity, acceleration
        assert told[i] < 1.2 * at_1khz[i]
        assert told[i] < blind[i]
    assert told[1] < 0.5 * blind[1]  # the double derivative is where the staircase hurts


def test_kalman_gain_after_a_gap_is_the_periodic_riccati_solution() -> None:
    """Samples every 5 cycles: the time-varying Riccati recursion (predict every cycle,
    correct every 5th) converges to the gain the estimator uses after a 5-cycle gap."""
    from semiactive.config import EstimatorConfig
    from semiactive.control.kalman import KalmanEstimator, kalman_model

    est = EstimatorConfig()
    kf = KalmanEstimator(CORNER, est, DT, TAU)
    m = kalman_model(CORNER, est, DT)
    p = np.eye(5)
    k = None
    for _ in range(3000):
        for _ in range(5):
            p = m.A @ p @ m.A.T + m.Q
        s = m.C @ p @ m.C.T + m.R
        k = p @ m.C.T @ np.linalg.inv(s)
        p = (np.eye(5) - k @ m.C) @ p
    assert k is not None
    np.testing.assert_allclose(np.array(kf.gain_for_gap(5)).reshape(5, 2), k, rtol=2e-3, atol=1e-9)
    assert kf.gain_for_gap(1) == tuple(float(v) for v in m.gain.ravel())


def test_kalman_with_the_known_road_tracks_the_model_exactly() -> None:
    """On the filter's own discrete model (no noise) driven by a road bump, the filter told
    the road rise each cycle (as the preview tells a rear corner) stays on the true state;
    without it the road shows up as estimation error."""
    from semiactive.config import EstimatorConfig
    from semiactive.control.kalman import KalmanEstimator, road_input

    dmap = default_damper_map()
    ms, kp, kt = 493.0, 35600.0, 277000.0
    g = np.array(road_input(CORNER, DT))

    def zr(tt: float) -> float:  # a 4 cm cosine bump from 0.1 to 0.2 s [m]
        return 0.02 * (1 - math.cos(2 * math.pi * (tt - 0.1) / 0.1)) if 0.1 < tt < 0.2 else 0.0

    def run(told: bool) -> float:
        kf = KalmanEstimator(CORNER, EstimatorConfig(), DT, TAU)
        a, b = kf.model.A, kf.model.B
        x = np.zeros(5)
        worst = 0.0
        for k in range(600):
            t = k * DT
            rise = zr(t + DT) - zr(t)
            fd = kf.damper_force
            accel = (fd + x[4] - kp * x[0]) / ms
            s = kf.update(accel, float(x[0]))
            worst = max(worst, abs(s.tire_force + kt * x[2]))
            kf.commanded(1.0, dmap, rise if told else 0.0)
            # the plant: the same force the filter computes at its (equal) state
            coil = kf.coil_current
            fd_next = dmap.force(float(x[1] - x[3]), coil)
            x = a @ x + b * fd_next + g * (rise / DT)
        return worst

    assert run(True) < 1.0  # N: float rounding only
    assert run(False) > 100.0
