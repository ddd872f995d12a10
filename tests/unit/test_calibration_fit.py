"""The numerical pieces of the calibration: step segmentation, extrema, monotone PCHIP fit,
acceptance checks and tabulation, on inputs whose answer is known analytically."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from semiactive.calibration.extrema import ExtremaPoints, find_extrema, zero_phase_lowpass
from semiactive.calibration.fit import (
    CurrentCurve,
    FitSettings,
    check_curves,
    fit_curve,
    force_table,
    pava_nonincreasing,
    velocity_grid,
)
from semiactive.calibration.segment import group_currents, segment_current
from semiactive.control.damper_model import MRDamperCharacteristic

TRUE = MRDamperCharacteristic()


def _points(v: np.ndarray, f: np.ndarray) -> ExtremaPoints:
    return ExtremaPoints(np.arange(v.size, dtype=float), v, f)


def _mr_points(current: float, vmax: float = 0.5, n: int = 60, seed: int = 0) -> ExtremaPoints:
    rng = np.random.default_rng(seed)
    v = np.concatenate([rng.uniform(0.02, vmax, n), -rng.uniform(0.02, vmax, n)])
    return _points(v, TRUE.force_array(v, current))


# -- PAVA -------------------------------------------------------------------------------------


def test_pava_known_answers() -> None:
    assert pava_nonincreasing([1.0, 3.0, 2.0], [1, 1, 1]).tolist() == [2.0, 2.0, 2.0]
    assert pava_nonincreasing([3.0, 1.0, 2.0], [1, 1, 1]).tolist() == [3.0, 1.5, 1.5]
    assert pava_nonincreasing([3.0, 1.0, 2.0], [1, 1, 3]).tolist() == [3.0, 1.75, 1.75]


@given(
    st.lists(
        st.tuples(st.floats(-1e4, 1e4, allow_nan=False), st.floats(0.1, 10.0, allow_nan=False)),
        min_size=1,
        max_size=40,
    )
)
def test_pava_is_nonincreasing_and_keeps_the_weighted_mean(
    pairs: list[tuple[float, float]],
) -> None:
    y = np.array([p[0] for p in pairs])
    w = np.array([p[1] for p in pairs])
    out = pava_nonincreasing(y, w)
    assert out.shape == y.shape
    assert np.all(np.diff(out) <= 1e-9 * (1 + np.abs(out[:-1])))
    assert np.sum(w * out) == pytest.approx(np.sum(w * y), rel=1e-9, abs=1e-6)
    if np.all(np.diff(y) <= 0):
        np.testing.assert_allclose(out, y)


# -- curve fit --------------------------------------------------------------------------------


@pytest.mark.parametrize("current", [0.0, 1.26, 4.2])
def test_fit_through_exact_points_follows_the_damper(current: float) -> None:
    curve = fit_curve(current, _mr_points(current), bins_per_side=10)
    lo, hi = curve.covered
    v = np.linspace(lo, hi, 500)
    ref = TRUE.force_array(v, current)
    rel = np.sqrt(np.mean((curve.force(v) - ref) ** 2)) / np.sqrt(np.mean(ref**2))
    assert rel < 0.03
    assert curve.force(np.array([0.0]))[0] == 0.0
    assert curve.residual_rms() < 0.05 * np.sqrt(np.mean(curve.points.force**2))


@settings(max_examples=40, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(-1.0, 1.0, allow_nan=False).filter(lambda x: abs(x) > 1e-3),
            st.floats(-3000, 3000, allow_nan=False),
        ),
        min_size=2,
        max_size=60,
    )
)
def test_fit_is_always_passive_and_monotone(pairs: list[tuple[float, float]]) -> None:
    v = np.array([p[0] for p in pairs])
    f = np.array([p[1] for p in pairs])
    curve = fit_curve(1.0, _points(v, f))
    grid = np.linspace(-1.5, 1.5, 301)
    fd = curve.force(grid)
    assert np.all(np.diff(fd) <= 1e-6)  # never pushes with the velocity more as it grows
    assert np.all(fd * grid <= 1e-9)  # passive: opposes the velocity
    assert fd[150] == 0.0


def test_a_side_without_points_is_mirrored() -> None:
    v = np.linspace(0.05, 0.4, 20)
    curve = fit_curve(2.0, _points(v, TRUE.force_array(v, 2.0)))
    assert curve.mirrored_side == "negative"
    assert curve.force(np.array([-0.2]))[0] == pytest.approx(-curve.force(np.array([0.2]))[0])


def test_no_points_at_all_is_an_error() -> None:
    with pytest.raises(ValueError, match="no extrema"):
        fit_curve(1.0, _points(np.zeros(0), np.zeros(0)))


# -- checks -----------------------------------------------------------------------------------


def _curves(currents: list[float], vmax: float = 0.5, n: int = 40) -> list[CurrentCurve]:
    return [fit_curve(c, _mr_points(c, vmax, n, seed=k)) for k, c in enumerate(currents)]


def test_good_curves_pass_the_checks() -> None:
    assert check_curves(_curves([0.0, 2.1, 4.2]), FitSettings()) == []


def test_too_few_extrema_is_refused() -> None:
    problems = check_curves(_curves([0.0, 2.1], n=3), FitSettings(min_extrema=12))
    assert len([p for p in problems if "too few extrema" in p]) == 2
    assert "3 at positive and 3 at negative velocity" in problems[0]


def test_too_little_coverage_is_refused() -> None:
    problems = check_curves(_curves([0.0, 2.1], vmax=0.06), FitSettings(min_coverage=0.1))
    assert any("0.00 A: too little velocity coverage" in p for p in problems)


def test_force_decreasing_with_current_is_refused() -> None:
    # the 4.2 A step carries the 0 A damper: |Fd| drops with current
    swapped = [fit_curve(0.0, _mr_points(4.2)), fit_curve(4.2, _mr_points(0.0, seed=1))]
    (problem,) = check_curves(swapped, FitSettings())
    assert problem.startswith("force not increasing with current")
    assert "4.20 A" in problem and "0.00 A" in problem


# -- tabulation -------------------------------------------------------------------------------


def test_table_is_passive_zero_at_rest_and_monotone_in_current() -> None:
    curves = _curves([0.0, 1.0, 2.0, 4.2])
    grid = velocity_grid(curves, FitSettings(velocity_points=41))
    assert grid.size == 41 and grid[20] == 0.0 and grid[-1] == pytest.approx(0.5, abs=0.05)
    table, adjust = force_table(curves, grid)
    assert table.shape == (4, 41)
    assert np.all(table * grid[None, :] <= 0.0)
    assert np.all(table[:, 20] == 0.0)
    assert np.all(np.diff(np.abs(table), axis=0) >= 0.0)
    assert adjust < 1.0  # exact data needs no repair


def test_beyond_its_data_a_stiff_current_follows_a_softer_ones_shape() -> None:
    # two viscous dampers: the soft one measured to 0.5 m/s, the stiff one only to 0.1 m/s
    v_soft = np.linspace(-0.5, 0.5, 41)
    v_stiff = np.linspace(-0.1, 0.1, 41)
    soft = fit_curve(0.0, _points(v_soft, -1000.0 * v_soft))
    stiff = fit_curve(1.0, _points(v_stiff, -5000.0 * v_stiff))
    grid = np.linspace(-0.5, 0.5, 101)
    table, _ = force_table([soft, stiff], grid)
    edge = stiff.knots_velocity[-1]
    beyond = grid > edge + 1e-9
    slope = np.diff(table[1][beyond]) / np.diff(grid[beyond])
    np.testing.assert_allclose(slope, -1000.0, rtol=1e-6)  # the soft damper's slope
    assert table[1][-1] == pytest.approx(-5000.0 * edge - 1000.0 * (0.5 - edge), rel=1e-6)


# -- segmentation -----------------------------------------------------------------------------


def test_segments_of_a_noisy_staircase() -> None:
    rng = np.random.default_rng(1)
    t = np.arange(0.0, 30.0, 0.01)
    levels = np.select([t < 10, t < 20], [0.0, 2.1], 4.2)
    i = levels + rng.normal(0, 0.005, t.size)
    i[1500] = 3.0  # one glitched frame
    steps = segment_current(t, i, tolerance=0.1, min_duration=2.0, settle=0.5)
    assert [round(s.current, 2) for s in steps] == [0.0, 2.1, 4.2]
    for s, (a, b) in zip(steps, [(0, 10), (10, 20), (20, 30)], strict=True):
        assert s.start == pytest.approx(a + 0.5, abs=0.02)
        assert s.end == pytest.approx(b - 0.5, abs=0.02)


def test_a_ramp_is_no_step_and_short_steps_are_dropped() -> None:
    t = np.arange(0.0, 10.0, 0.01)
    assert segment_current(t, 0.4 * t) == []
    short = np.where((t > 4) & (t < 5.5), 1.0, 0.0)
    steps = segment_current(t, short)
    assert [round(s.current, 2) for s in steps] == [0.0, 0.0]


def test_group_currents() -> None:
    assert group_currents([2.1, 0.01, 0.0, 2.12, 4.2], 0.1) == pytest.approx([0.005, 2.11, 4.2])
    assert group_currents([], 0.1) == []


# -- extrema ----------------------------------------------------------------------------------


def test_extrema_of_a_linear_damper_on_a_sine_sweep() -> None:
    dt = 0.001
    t = np.arange(0.0, 10.0, dt)
    amp = 0.1 + 0.04 * np.floor(t)  # a different amplitude each second
    v = amp * np.sin(2 * np.pi * 1.0 * t)
    f = -800.0 * v
    pts = find_extrema(t, v, f, min_velocity=0.02)
    assert pts.count == 20  # one per half period
    np.testing.assert_allclose(np.abs(pts.velocity), 0.1 + 0.04 * np.floor(pts.time), rtol=1e-4)
    np.testing.assert_allclose(pts.force, -800.0 * pts.velocity, rtol=1e-9)


def test_small_wiggles_are_not_extrema() -> None:
    t = np.arange(0.0, 4.0, 0.001)
    v = 0.005 * np.sin(2 * np.pi * 3 * t)
    assert find_extrema(t, v, -v, min_velocity=0.02).count == 0


def test_zero_phase_lowpass_passes_pitching_and_stops_wheel_hop() -> None:
    dt = 0.001
    t = np.arange(0.0, 20.0, dt)
    mid = slice(5000, 15000)
    slow = np.sin(2 * np.pi * 1.5 * t)
    hop = np.sin(2 * np.pi * 11.0 * t)
    passed = zero_phase_lowpass(slow, 8.0, dt)
    np.testing.assert_allclose(passed[mid], slow[mid], atol=1e-4)  # no loss, no lag
    # 4th order run twice: |H|^2 = 1 / (1 + (11/8)^8) = 0.072 at the wheel-hop frequency
    assert np.abs(zero_phase_lowpass(hop, 8.0, dt)[mid]).max() == pytest.approx(0.0725, abs=0.002)
