"""Quarter-car transfer functions (Eq 2.21-2.23), quadrature and the cost functions of §3.1."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import linalg

from semiactive.analysis.costs import CostModel, FrequencyGrid
from semiactive.analysis.network import Damper, Spring
from semiactive.analysis.quarter_car import QuarterCar, Road
from semiactive.errors import UserError
from semiactive.standards.iso2631 import wk_gain

CAR = QuarterCar()  # Table 3.1
KP, DP = 40_000.0, 1500.0


def _y1(s: np.ndarray) -> np.ndarray:
    return np.asarray((Spring(KP) | Damper(DP)).admittance(s))


def test_transfer_functions_satisfy_the_equations_of_motion() -> None:
    s = 2j * np.pi * np.geomspace(0.01, 100.0, 50)
    y = _y1(s)
    hs, ht, hsu = CAR.h_sprung(s, y), CAR.h_tire(s, y), CAR.h_susp(s, y)
    hu = ht + 1.0  # zu / zr
    ms, mu, kt = CAR.sprung_mass, CAR.unsprung_mass, CAR.tire_stiffness
    assert np.allclose(hsu, hs - hu)
    assert np.allclose(ms * s**2 * hs, -y * s * (hs - hu))  # Eq 2.19
    assert np.allclose(mu * s**2 * hu, y * s * (hs - hu) - kt * ht)  # Eq 2.20
    # dynamic tire force -kt (zu - zr) carries both masses (docs/architecture.md)
    assert np.allclose(-kt * ht, s**2 * (ms * hs + mu * hu))


def test_static_and_high_frequency_limits() -> None:
    lo, hi = 2j * np.pi * np.array([1e-5]), 2j * np.pi * np.array([1e4])
    assert abs(CAR.h_sprung(lo, _y1(lo))[0]) == pytest.approx(1.0, abs=1e-6)
    assert abs(CAR.h_tire(lo, _y1(lo))[0]) < 1e-6
    assert abs(CAR.h_tire(hi, _y1(hi))[0]) == pytest.approx(1.0, rel=1e-3)  # wheel stands still


def test_grid_integrates_a_resonance_exactly() -> None:
    # int_0^inf |1/(s^2 + 2 z w s + w^2)|^2 df = 1/(8 z w^3)
    zeta, wn = 0.02, 2 * math.pi * 1.3
    grid = FrequencyGrid.build([], f_low=1e-4, f_high=1e4, dense_band_hz=(0.2, 50.0))
    s = 2j * np.pi * grid.f
    integrand = np.abs(1.0 / (s**2 + 2 * zeta * wn * s + wn**2)) ** 2
    below_grid = 1e-4 / wn**4  # the flat part left out under f_low
    exact = 1.0 / (8 * zeta * wn**3) - below_grid
    assert grid.weights @ integrand == pytest.approx(exact, rel=1e-7)
    assert grid.weights.sum() == pytest.approx(1e4 - 1e-4, rel=1e-9)
    assert grid.coarse_weights.sum() == pytest.approx(1e4 - 1e-4, rel=1e-6)


def test_quarter_car_matches_a_state_space_lyapunov_solution() -> None:
    # Road velocity as white noise of one-sided PSD gv: the -2 road everywhere (Eq 2.27).
    ms, mu, kt = CAR.sprung_mass, CAR.unsprung_mass, CAR.tire_stiffness
    gv = 1e-4
    # x = [zs - zu, zu - zr, vs, vu], input w = dzr/dt
    a = np.array(
        [
            [0, 0, 1, -1],
            [0, 0, 0, 1],
            [-KP / ms, 0, -DP / ms, DP / ms],
            [KP / mu, -kt / mu, DP / mu, -DP / mu],
        ]
    )
    b = np.array([[0.0], [-1.0], [0.0], [0.0]])
    p = linalg.solve_continuous_lyapunov(a, -(b @ b.T) * gv / 2.0)
    var_tire = kt**2 * p[1, 1]
    c_acc = np.array([-KP / ms, 0.0, -DP / ms, DP / ms])
    var_acc = c_acc @ p @ c_acc

    grid = FrequencyGrid.build([], f_low=1e-4, f_high=1e5, dense_band_hz=(0.2, 60.0))
    s = 2j * np.pi * grid.f
    y = _y1(s)
    zr_psd = gv / (2 * np.pi * grid.f) ** 2
    tire = grid.weights @ (np.abs(kt * CAR.h_tire(s, y)) ** 2 * zr_psd)
    acc = grid.weights @ (np.abs(s**2 * CAR.h_sprung(s, y)) ** 2 * zr_psd)
    assert tire == pytest.approx(var_tire, rel=1e-4)
    assert acc == pytest.approx(var_acc, rel=1e-4)


def test_cost_model_is_eq_3_7_and_3_13() -> None:
    road = Road()
    model = CostModel(CAR, road)
    c = model.evaluate(Spring(KP) | Damper(DP))
    # brute-force trapezoid on a very fine grid, written out from the equations
    f = np.geomspace(1e-3, 100.0, 400_001)
    s = 2j * np.pi * f
    y = _y1(s)
    v, g0 = road.speed, road.gd0
    sg = np.where(
        f <= v / (2 * np.pi),
        g0 / v * (2 * np.pi * f / v) ** -2.0,
        g0 / v * (2 * np.pi * f / v) ** -1.5,
    )
    a2 = np.trapezoid((2 * np.pi * f) ** 4 * np.abs(wk_gain(f) * CAR.h_sprung(s, y)) ** 2 * sg, f)
    f2 = np.trapezoid(np.abs(CAR.tire_stiffness * CAR.h_tire(s, y)) ** 2 * sg, f)
    assert c.comfort == pytest.approx(math.sqrt(a2), rel=1e-6)
    assert c.tire == pytest.approx(math.sqrt(f2), rel=1e-6)
    assert c.comfort_rel_error < 1e-6 and c.tire_rel_error < 1e-6


def test_costs_scale_with_the_square_root_of_road_roughness() -> None:
    net = Spring(KP) | Damper(DP)
    b = CostModel(CAR, Road.of_class("B")).evaluate(net)
    d = CostModel(CAR, Road.of_class("d")).evaluate(net)
    assert d.comfort / b.comfort == pytest.approx(4.0, rel=1e-12)  # 16x the roughness
    assert d.tire / b.tire == pytest.approx(4.0, rel=1e-12)


def test_lightly_damped_design_is_flagged_by_the_error_estimate() -> None:
    c = CostModel(CAR, Road()).evaluate(Spring(KP) | Damper(30.0))
    assert max(c.comfort_rel_error, c.tire_rel_error) > 1e-4


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"sprung_mass": -400.0}, "sprung mass must be a positive number of kg"),
        ({"unsprung_mass": 0.0}, "unsprung mass must be a positive"),
        ({"tire_stiffness": math.nan}, "tire stiffness must be a positive"),
    ],
)
def test_bad_quarter_car_is_a_user_error(kwargs: dict[str, float], message: str) -> None:
    with pytest.raises(UserError, match=message):
        QuarterCar(**kwargs)


def test_bad_road_is_a_user_error() -> None:
    with pytest.raises(UserError, match="speed must be a positive"):
        Road(speed=-1.0)
    with pytest.raises(UserError, match="roughness"):
        Road(gd0=0.0)
    with pytest.raises(UserError, match="unknown ISO 8608 road class 'Z'"):
        Road.of_class("Z")
