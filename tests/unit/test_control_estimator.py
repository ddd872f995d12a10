"""Fig 4.5 estimator, Eq 4.4 tire force and Eq 5.1 corner kinematics against exact signals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from semiactive.config import CornerConfig, EstimatorConfig, load_config
from semiactive.control.estimator import (
    BodyRateDifferentiator,
    CornerEstimator,
    corner_accelerations,
)
from semiactive.control.filters import (
    frequency_response,
    highpass_integrator_biquad,
    lowpass_derivative_biquads,
)

DT = 1e-3
CORNER = CornerConfig(
    sprung_mass=493,
    unsprung_mass=62,
    spring_stiffness=35600,
    tire_stiffness=277000,
    x=1.478,
    y=0.79,
)
EST = EstimatorConfig()


def _fit(t: np.ndarray, y: np.ndarray, freq: float) -> complex:
    """Complex amplitude c of y ~ Re(c exp(j w t)) by least squares."""
    w = 2 * math.pi * freq
    basis = np.column_stack([np.cos(w * t), -np.sin(w * t)])
    (re, im), *_ = np.linalg.lstsq(basis, y, rcond=None)
    return complex(re, im)


def _run(sprung_accel: np.ndarray, travel: np.ndarray) -> dict[str, np.ndarray]:
    est = CornerEstimator(CORNER, EST, DT)
    states = [est.update(float(a), float(x)) for a, x in zip(sprung_accel, travel, strict=True)]
    return {
        name: np.array([getattr(s, name) for s in states])
        for name in (
            "sprung_velocity",
            "rattle_velocity",
            "rattle_accel",
            "unsprung_velocity",
            "unsprung_accel",
            "tire_force",
        )
    }


@pytest.mark.parametrize("freq", [2.0, 5.0, 10.0])
def test_travel_derivatives_of_a_sinusoid(freq: float) -> None:
    w = 2 * math.pi * freq
    t = np.arange(0, 3.0, DT)
    amp = 0.01
    out = _run(np.zeros_like(t), amp * np.sin(w * t))
    tail = t > 1.0
    vel = _fit(t[tail], out["rattle_velocity"][tail], freq)
    acc = _fit(t[tail], out["rattle_accel"][tail], freq)
    # exact: d/dt sin = w cos (phase 0 in this basis), d2/dt2 sin = -w^2 sin (phase +90 deg)
    true_vel = amp * w
    true_acc = complex(0, amp * w * w)
    assert abs(vel) == pytest.approx(true_vel, rel=0.02)
    assert abs(acc) == pytest.approx(abs(true_acc), rel=0.02)
    # the phase is the low-pass phase documented in docs/control.md (lag, in degrees)
    lp = frequency_response(lowpass_derivative_biquads(EST.lowpass_hz, DT)[0], freq, DT)
    lag = math.degrees(math.atan2(vel.imag, vel.real))
    assert lag == pytest.approx(math.degrees(np.angle(lp)), abs=0.5)
    assert math.degrees(np.angle(acc / true_acc)) == pytest.approx(lag, abs=0.5)
    assert lag < 0.0  # the filter lags, never leads


@pytest.mark.parametrize("freq", [2.0, 5.0, 10.0])
def test_sprung_velocity_of_a_sinusoid(freq: float) -> None:
    w = 2 * math.pi * freq
    t = np.arange(0, 8.0, DT)
    amp = 3.0  # m/s^2
    out = _run(amp * np.cos(w * t), np.zeros_like(t))
    tail = t > 5.0
    vel = _fit(t[tail], out["sprung_velocity"][tail], freq)
    # exact integral of a cos(w t) is (a/w) sin(w t): complex amplitude -j a / w
    true_vel = complex(0, -amp / w)
    assert abs(vel) == pytest.approx(abs(true_vel), rel=0.02)
    hp = frequency_response(highpass_integrator_biquad(EST.highpass_hz, DT), freq, DT)
    lead = math.degrees(np.angle(vel / true_vel))
    assert lead == pytest.approx(math.degrees(np.angle(hp * 1j * w)), abs=0.5)
    assert lead > 0.0  # the high-pass leads


def test_no_drift_and_no_startup_spike() -> None:
    # a constant acceleration bias integrates to nothing, a travel offset differentiates to 0
    t = np.arange(0, 20.0, DT)
    out = _run(np.full_like(t, 0.3), np.full_like(t, 0.02))
    assert np.max(np.abs(out["sprung_velocity"])) < 1e-12
    assert np.max(np.abs(out["rattle_velocity"])) < 1e-12
    assert np.max(np.abs(out["rattle_accel"])) < 1e-9


def test_reset_primes_again() -> None:
    est = CornerEstimator(CORNER, EST, DT)
    for k in range(100):
        est.update(math.sin(k * 0.1), 0.01 * math.cos(k * 0.1))
    est.reset()
    s = est.update(0.5, 0.03)
    assert (s.rattle_velocity, s.rattle_accel, s.sprung_velocity) == (0.0, 0.0, 0.0)
    assert s.tire_force == pytest.approx(555 * 0.5)


def _quarter_car_response(freqs: list[float], amps: list[float], t: np.ndarray, c: float):
    """Exact steady state of the linear quarter car (Eq 2.1/2.2) under sinusoidal roads."""
    ms, mu = CORNER.sprung_mass, CORNER.unsprung_mass
    kp, kt = CORNER.spring_stiffness, CORNER.tire_stiffness
    zs_dd = np.zeros_like(t)
    travel = np.zeros_like(t)
    ftire = np.zeros_like(t)
    for f, a in zip(freqs, amps, strict=True):
        s = 2j * math.pi * f
        # [ms s^2 + c s + kp, -(c s + kp); -(c s + kp), mu s^2 + c s + kp + kt] [Zs Zu] = [0 kt Zr]
        m = np.array(
            [
                [ms * s * s + c * s + kp, -(c * s + kp)],
                [-(c * s + kp), mu * s * s + c * s + kp + kt],
            ]
        )
        zs, zu = np.linalg.solve(m, np.array([0.0, kt * a]))
        e = np.exp(s * t)
        zs_dd += np.real(s * s * zs * e)
        travel += np.real((zs - zu) * e)
        ftire += np.real(-kt * (zu - a) * e)
    return zs_dd, travel, ftire


@pytest.mark.parametrize("freq", [1.2, 5.0, 10.0])
def test_tire_force_eq_4_4_on_an_exact_quarter_car(freq: float) -> None:
    t = np.arange(0, 3.0, DT)
    zs_dd, travel, ftire = _quarter_car_response([freq], [0.005], t, c=1500.0)
    out = _run(zs_dd, travel)
    tail = t > 1.0
    est = _fit(t[tail], out["tire_force"][tail], freq)
    true = _fit(t[tail], ftire[tail], freq)
    assert abs(est) == pytest.approx(abs(true), rel=0.02)
    # with matched filtering the estimate is exactly the low-passed true tire force
    lp = frequency_response(lowpass_derivative_biquads(EST.lowpass_hz, DT)[0], freq, DT)
    assert abs(est - lp * true) < 0.005 * abs(true)


def test_tire_force_on_a_multisine_trajectory() -> None:
    from scipy.signal import lfilter

    t = np.arange(0, 4.0, DT)
    zs_dd, travel, ftire = _quarter_car_response(
        [1.1, 3.7, 8.3, 11.0], [0.01, 0.004, 0.002, 0.002], t, c=1500.0
    )
    out = _run(zs_dd, travel)
    b0, b1, b2, a1, a2 = lowpass_derivative_biquads(EST.lowpass_hz, DT)[0]
    # filter the true force from the same (primed) start as the estimator
    zi = _steady(b0, b1, b2, a1, a2) * ftire[0]
    expected, _ = lfilter([b0, b1, b2], [1.0, a1, a2], ftire, zi=zi)
    tail = t > 0.5
    err = out["tire_force"][tail] - expected[tail]
    assert np.sqrt(np.mean(err**2)) < 0.005 * np.sqrt(np.mean(ftire[tail] ** 2))
    # Eq 4.3 pieces: zu'' and zu' consistent with zs'' - rattle
    assert np.allclose(
        out["unsprung_velocity"], out["sprung_velocity"] - out["rattle_velocity"], atol=1e-12
    )


def _steady(b0: float, b1: float, b2: float, a1: float, a2: float) -> np.ndarray:
    """lfilter (DF2T) state for a constant unit input held forever."""
    y = (b0 + b1 + b2) / (1 + a1 + a2)
    s2 = b2 - a2 * y
    s1 = b1 - a1 * y + s2
    return np.array([s1, s2])


def test_eq_5_1_against_rigid_body_rotation() -> None:
    """Corner heights of a rotated rigid body, differentiated twice, vs Eq 5.1 (small angles)."""
    cfg = load_config("config/sts.yaml")
    corners = cfg.vehicle.corner_list()
    t = np.arange(0, 1.0, 1e-4)
    w = 2 * math.pi * 1.5
    z = 0.01 * np.sin(w * t)
    phi = 0.002 * np.sin(1.3 * w * t)  # roll about +x
    theta = 0.0015 * np.cos(0.7 * w * t)  # pitch about +y
    k = len(t) // 2
    z_dd = -(w**2) * 0.01 * np.sin(w * t[k])
    phi_dd = -((1.3 * w) ** 2) * 0.002 * np.sin(1.3 * w * t[k])
    theta_dd = -((0.7 * w) ** 2) * 0.0015 * np.cos(0.7 * w * t[k])
    got = corner_accelerations(z_dd, phi_dd, theta_dd, corners)
    for c, a in zip(corners, got, strict=True):
        # exact z of body point (x, y, 0): Rx(phi) then Ry(theta), right-handed
        height = z + c.y * np.sin(phi) * np.cos(theta) - c.x * np.sin(theta)
        exact = np.gradient(np.gradient(height, t), t)[k]
        assert a == pytest.approx(exact, rel=0.01, abs=1e-4)


def test_eq_5_1_signs() -> None:
    cfg = load_config("config/sts.yaml")
    corners = cfg.vehicle.corner_list()  # fl, fr, rl, rr
    assert corner_accelerations(1.0, 0.0, 0.0, corners) == [1.0] * 4
    fl, fr, rl, rr = corner_accelerations(0.0, 1.0, 0.0, corners)  # roll right-hand about +x
    assert fl > 0 and rl > 0 and fr < 0 and rr < 0  # the left side (+y) goes up
    fl, fr, rl, rr = corner_accelerations(0.0, 0.0, 1.0, corners)  # pitch about +y: nose down
    assert fl == pytest.approx(-1.478) and rr == pytest.approx(1.478)


@pytest.mark.parametrize("freq", [2.0, 5.0, 10.0])
def test_body_rate_differentiator(freq: float) -> None:
    w = 2 * math.pi * freq
    t = np.arange(0, 2.0, DT)
    diff = BodyRateDifferentiator(EST.lowpass_hz, DT)
    out = np.array([diff.update(0.1 * math.sin(w * x), -0.05 * math.sin(w * x)) for x in t])
    tail = t > 0.5
    roll = _fit(t[tail], out[tail, 0], freq)
    pitch = _fit(t[tail], out[tail, 1], freq)
    assert abs(roll) == pytest.approx(0.1 * w, rel=0.02)
    assert abs(pitch) == pytest.approx(0.05 * w, rel=0.02)


def test_filter_rejects_a_cutoff_above_nyquist() -> None:
    with pytest.raises(ValueError, match="Nyquist"):
        CornerEstimator(CORNER, EstimatorConfig(lowpass_hz=600.0), DT)
