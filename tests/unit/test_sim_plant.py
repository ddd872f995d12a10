"""Quarter car (Eq 4.1-4.2) and 7-DOF full car (Fig 6.1) against analysis (Eq 2.5-2.10)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from semiactive.config import CORNERS, CornerConfig, load_config
from semiactive.control.damper_model import MRDamperCharacteristic
from semiactive.hil_sim.plant import CoilLag, FullCar, LinearDamper, QuarterCar

# Thesis Table 2.1
MS, MU, KP, DP, KT = 400.0, 40.0, 20000.0, 2000.0, 180000.0
TABLE_2_1 = CornerConfig(
    sprung_mass=MS, unsprung_mass=MU, spring_stiffness=KP, tire_stiffness=KT, x=0.0, y=0.0
)
DT = 1e-3


def _freqs_of_map(step_map, n: int, dt: float, eps: float = 1e-6) -> np.ndarray:
    """Natural frequencies [Hz] from the eigenvalues of the linearised one-step map."""
    jac = np.empty((n, n))
    base = step_map(np.zeros(n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = eps
        jac[:, j] = (step_map(e) - base) / eps
    mu = np.linalg.eigvals(jac)
    w = np.abs(np.angle(mu)) / dt
    return np.sort(w[np.imag(mu) > 0]) / (2 * math.pi)


def test_quarter_car_natural_frequencies_match_eigen_solve_within_1_percent() -> None:
    car = QuarterCar(TABLE_2_1, LinearDamper(0.0), coil_time_constant=0.0)

    def step_map(x: np.ndarray) -> np.ndarray:
        car.set_state(*x)
        car.step(DT, [0.0], [0.0])
        return np.array([car.zs, car.vs, car.zu, car.vu])

    measured = _freqs_of_map(step_map, 4, DT)
    m = np.diag([MS, MU])
    k = np.array([[KP, -KP], [-KP, KP + KT]])
    exact = np.sort(np.sqrt(np.linalg.eigvals(np.linalg.solve(m, k)).real)) / (2 * math.pi)
    np.testing.assert_allclose(measured, exact, rtol=0.01)
    # the simplified Eq 2.10 gives 1.07 and 11.25 Hz (the thesis prints 1.06)
    f_s = math.sqrt(KP * KT / ((KP + KT) * MS)) / (2 * math.pi)
    f_u = math.sqrt((KP + KT) / MU) / (2 * math.pi)
    assert (round(f_s, 2), round(f_u, 2)) == (1.07, 11.25)
    assert measured[0] == pytest.approx(f_s, rel=0.02)
    assert measured[1] == pytest.approx(f_u, rel=0.02)


def test_free_response_oscillates_at_the_sprung_frequency() -> None:
    car = QuarterCar(TABLE_2_1, LinearDamper(0.0), coil_time_constant=0.0)
    # the sprung mode shape: wheel displacement ~ kp / (kp + kt - mu w^2) of the body's
    m = np.diag([MS, MU])
    k = np.array([[KP, -KP], [-KP, KP + KT]])
    w2, modes = np.linalg.eig(np.linalg.solve(m, k))
    i = int(np.argmin(w2))
    shape = modes[:, i] / modes[0, i]
    car.set_state(0.01, 0.0, 0.01 * shape[1], 0.0)
    n = 20000
    zs = np.empty(n)
    for j in range(n):
        car.step(DT, [0.0], [0.0])
        zs[j] = car.zs
    crossings = np.flatnonzero(np.diff(np.signbit(zs)))
    period = 2 * np.mean(np.diff(crossings)) * DT
    assert 1 / period == pytest.approx(math.sqrt(w2[i]) / (2 * math.pi), rel=0.005)


def _h(f: float) -> tuple[float, float, float]:
    """|Hsprung|, |Htire|, |Hsusp| of Eq 2.5-2.7."""
    s = 2j * math.pi * f
    den = MS * MU * s**4 + DP * (MS + MU) * s**3 + ((KP + KT) * MS + KP * MU) * s**2
    den += KT * DP * s + KT * KP
    sprung = KT * (DP * s + KP) / den
    tire = -(s**2) * (MS * MU * s**2 + DP * (MS + MU) * s + KP * (MS + MU)) / den
    susp = -MS * KT * s**2 / den
    return abs(sprung), abs(tire), abs(susp)


@pytest.mark.parametrize("f_hz", [1.0, 5.0, 10.0])
def test_linear_quarter_car_reproduces_eq_2_5_to_2_7_within_2_percent(f_hz: float) -> None:
    car = QuarterCar(TABLE_2_1, LinearDamper(DP), coil_time_constant=0.0)
    amp = 0.002
    n = round(8.0 / DT)
    t = np.arange(1, n + 1) * DT
    out = np.empty((n, 3))
    for j in range(n):
        zr = amp * math.sin(2 * math.pi * f_hz * t[j])
        car.step(DT, [zr], [0.0])
        out[j] = (car.zs, car.zu - zr, car.travel[0])
    keep = t > 4.0  # transients (sprung mode, zeta ~ 0.3) have decayed
    basis = np.column_stack(
        [np.sin(2 * math.pi * f_hz * t[keep]), np.cos(2 * math.pi * f_hz * t[keep])]
    )
    for col, expected in zip(out.T, _h(f_hz), strict=True):
        coef = np.linalg.lstsq(basis, col[keep], rcond=None)[0]
        assert math.hypot(*coef) / amp == pytest.approx(expected, rel=0.02)


def test_rk4_reference_agrees_with_the_default_integrator() -> None:
    cars = [
        QuarterCar(TABLE_2_1, MRDamperCharacteristic(), substeps=1, method="verlet"),
        QuarterCar(TABLE_2_1, MRDamperCharacteristic(), substeps=4, method="rk4"),
    ]
    for j in range(2000):
        zr = 0.02 * math.sin(2 * math.pi * 3.0 * j * DT)
        for car in cars:
            car.step(DT, [zr], [1.5])
    assert cars[0].zs == pytest.approx(cars[1].zs, abs=2e-5)
    assert cars[0].tire_force[0] == pytest.approx(cars[1].tire_force[0], abs=20.0)


def test_tire_cannot_pull_so_a_hard_bump_lifts_the_wheel() -> None:
    cfg = load_config("config/sts.yaml")
    corner = cfg.vehicle.corner("fl")
    car = QuarterCar(corner, MRDamperCharacteristic())
    fstat = corner.static_tire_force
    speed, height, length = 10.0, 0.08, 1.0
    off = 0
    lowest = 0.0
    for j in range(2000):
        x = speed * j * DT - 2.0
        zr = 0.5 * height * (1 - math.cos(2 * math.pi * x / length)) if 0 <= x <= length else 0.0
        car.step(DT, [zr], [4.2])
        lowest = min(lowest, car.tire_force[0])
        off += not car.in_contact[0]
    assert off > 0
    assert lowest == pytest.approx(-fstat)  # clipped at lift-off, never below
    assert car.in_contact[0]  # back on the ground after the bump


def test_coil_current_follows_a_first_order_lag() -> None:
    lag = CoilLag(1, 0.010, 4.2)
    lag.advance(0.010, [2.0])
    assert lag.current[0] == pytest.approx(2.0 * (1 - math.exp(-1)))
    for _ in range(200):
        lag.advance(0.001, [9.0])
    assert lag.current[0] == pytest.approx(4.2)  # clipped to the amplifier range
    lag.advance(1.0, [-1.0])
    assert lag.current[0] == pytest.approx(0.0)


def _full_car_matrices(car: FullCar) -> tuple[np.ndarray, np.ndarray]:
    m = np.diag([car.mass, car.pitch_inertia, car.roll_inertia, *car.mu])
    k = np.zeros((7, 7))
    for i in range(4):
        # spring i stretches by g . q with q = (z, theta, phi, zu1..4)
        g = np.zeros(7)
        g[0], g[1], g[2], g[3 + i] = 1.0, -car.x[i], car.y[i], -1.0
        k += car.kp[i] * np.outer(g, g)
        k[3 + i, 3 + i] += car.kt[i]
    return m, k


def test_full_car_natural_frequencies_match_eigen_solve_within_1_percent() -> None:
    cfg = load_config("config/sts.yaml")
    car = FullCar(cfg.vehicle, LinearDamper(0.0), coil_time_constant=0.0)

    def step_map(x: np.ndarray) -> np.ndarray:
        car.set_state([x[0], x[7], x[1], x[8], x[2], x[9]], x[3:7], x[10:14])
        car.step(DT, [0.0] * 4, [0.0] * 4)
        return np.array([car.z, car.theta, car.phi, *car.zu, car.vz, car.vtheta, car.vphi, *car.vu])

    measured = _freqs_of_map(step_map, 14, DT)
    m, k = _full_car_matrices(car)
    exact = np.sort(np.sqrt(np.linalg.eigvals(np.linalg.solve(m, k)).real)) / (2 * math.pi)
    np.testing.assert_allclose(measured, exact, rtol=0.01)
    # symmetric car: its heave mode is the quarter car's sprung mode
    c = cfg.vehicle.corner("fl")
    mq = np.diag([c.sprung_mass, c.unsprung_mass])
    kq = np.array(
        [
            [c.spring_stiffness, -c.spring_stiffness],
            [-c.spring_stiffness, c.spring_stiffness + c.tire_stiffness],
        ]
    )
    f_quarter = np.sqrt(np.linalg.eigvals(np.linalg.solve(mq, kq)).real.min()) / (2 * math.pi)
    assert np.min(np.abs(measured - f_quarter)) < 0.005 * f_quarter


def test_braking_pitches_nose_down_and_steady_pitch_matches_statics() -> None:
    cfg = load_config("config/sts.yaml")
    car = FullCar(cfg.vehicle, LinearDamper(3000.0), coil_time_constant=0.0)
    accel = -4.0  # braking
    for _ in range(6000):
        car.step(DT, [0.0] * 4, [0.0] * 4, long_accel=accel)
    assert car.theta > 0  # nose down (ISO 8855: theta about +y)
    fl, rl = CORNERS.index("fl"), CORNERS.index("rl")
    assert car.travel[fl] < 0 < car.travel[rl]  # front compresses, rear extends
    k_e = [kp * kt / (kp + kt) for kp, kt in zip(car.kp, car.kt, strict=True)]
    theta = (
        -car.mass * accel * car.cog_height / sum(k * x * x for k, x in zip(k_e, car.x, strict=True))
    )
    assert car.theta == pytest.approx(theta, rel=0.01)
    assert car.phi == pytest.approx(0.0, abs=1e-9)


def test_turning_left_rolls_the_body_to_the_right() -> None:
    cfg = load_config("config/sts.yaml")
    car = FullCar(cfg.vehicle, LinearDamper(3000.0), coil_time_constant=0.0)
    for _ in range(4000):
        car.step(DT, [0.0] * 4, [0.0] * 4, lat_accel=3.0)
    assert car.phi > 0  # +x roll lifts the left side
    assert car.travel[CORNERS.index("fl")] > 0 > car.travel[CORNERS.index("fr")]
    # the load moves to the outside (right) wheels
    assert car.tire_force[CORNERS.index("fr")] > 0 > car.tire_force[CORNERS.index("fl")]


def test_same_road_on_all_wheels_is_pure_heave() -> None:
    cfg = load_config("config/sts.yaml")
    car = FullCar(cfg.vehicle, MRDamperCharacteristic())
    for j in range(1000):
        zr = 0.01 * math.sin(2 * math.pi * 2.0 * j * DT)
        car.step(DT, [zr] * 4, [2.0] * 4)
    assert abs(car.theta) < 1e-9 and abs(car.phi) < 1e-9
    assert car.heave_accel == pytest.approx(car.corner_accel[0])


def test_bad_construction_arguments() -> None:
    with pytest.raises(ValueError, match="substeps"):
        QuarterCar(TABLE_2_1, LinearDamper(1.0), substeps=0)
    with pytest.raises(ValueError, match="method"):
        QuarterCar(TABLE_2_1, LinearDamper(1.0), method="euler")  # type: ignore[arg-type]
    cfg = load_config("config/sts.yaml")
    with pytest.raises(ValueError, match="four damper"):
        FullCar(cfg.vehicle, [LinearDamper(1.0)] * 3)


def test_stateful_damper_is_advanced_once_per_step_and_never_shared() -> None:
    from semiactive.control.damper_model import HystereticMRDamper, damper_variant

    var = damper_variant("thesis_hysteretic")
    q = QuarterCar(TABLE_2_1, var.characteristic(), coil_time_constant=0.0)
    q.set_state(0.0, 0.3, 0.0, 0.0)
    q.step(DT, [0.0], [2.0])
    d = q.damper
    assert isinstance(d, HystereticMRDamper) and d.z > 0.0  # moved towards tanh(v / v0) > 0
    cfg = load_config("config/sts.yaml")
    car = FullCar(cfg.vehicle, var.characteristic())
    assert len({id(x) for x in car.dampers}) == 4  # one state per corner
    car.set_state((0.0, 0.2, 0.0, 0.0, 0.0, 0.0), [0.0] * 4)
    car.step(DT, [0.0] * 4, [2.0] * 4)
    zs = [x.z for x in car.dampers]  # type: ignore[attr-defined]
    assert all(z > 0.0 for z in zs) and zs[0] == pytest.approx(zs[3])
    shared = var.characteristic()
    with pytest.raises(ValueError, match="cannot be shared"):
        FullCar(cfg.vehicle, [shared, shared, var.characteristic(), var.characteristic()])
