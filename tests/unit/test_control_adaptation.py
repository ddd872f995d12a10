"""Alpha adaptation of section 4.4.1 (Fig 4.7/4.8): fast and slow branches, limits, recovery."""

from __future__ import annotations

import itertools
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from semiactive.config import AdaptiveConfig
from semiactive.control.adaptation import AlphaAdaptation, fast_error

DT = 1e-3
FSTAT = 555 * 9.81
CFG = AdaptiveConfig()


def test_h_of_u_shape() -> None:
    assert fast_error(0.0, 0.8, 1.0) == 0.0
    assert fast_error(0.8, 0.8, 1.0) == 0.0
    assert fast_error(0.9, 0.8, 1.0) == pytest.approx(0.5)
    assert fast_error(-0.9, 0.8, 1.0) == pytest.approx(0.5)  # symmetric
    assert fast_error(1.0, 0.8, 1.0) == 1.0
    assert fast_error(-3.0, 0.8, 1.0) == 1.0


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_fast_branch_is_a_first_order_response_with_tau_f(sign: float) -> None:
    # slow branch switched off (tiny gain) to see alpha_f alone in alpha as well
    cfg = AdaptiveConfig(slow_gain=1e-12)
    ad = AlphaAdaptation(cfg, FSTAT, DT)
    force = sign * 0.9 * FSTAT  # h = 0.5
    for n in range(1, 301):
        af, _, alpha = ad.update(force)
        expected = 0.5 * (1.0 - math.exp(-n * DT / cfg.tau_f))
        assert af == pytest.approx(expected, rel=1e-9, abs=1e-12)
        assert alpha == pytest.approx(af, abs=1e-9)
    # after one time constant: 63 % of the way
    ad.reset()
    n_tau = round(cfg.tau_f / DT)
    for _ in range(n_tau):
        af, _, _ = ad.update(force)
    assert af == pytest.approx(0.5 * (1 - math.exp(-1)), rel=1e-6)


def test_below_threshold_the_fast_branch_stays_zero() -> None:
    ad = AlphaAdaptation(CFG, FSTAT, DT)
    for n in range(2000):
        af, _, _ = ad.update(0.79 * FSTAT * math.sin(n * 0.07))
        assert af == 0.0


def _sine_run(
    ad: AlphaAdaptation, rms_ratio: float, seconds: float
) -> list[tuple[float, float, float]]:
    amp = rms_ratio * math.sqrt(2.0) * FSTAT
    w = 2 * math.pi * 7.0
    return [ad.update(amp * math.sin(w * n * DT)) for n in range(round(seconds / DT))]


def test_rms_above_one_sixth_drives_alpha_s_up_and_it_returns_to_zero() -> None:
    ad = AlphaAdaptation(CFG, FSTAT, DT)
    out = _sine_run(ad, 0.25, 2.0)  # peaks 0.35 Fstat: fast branch silent
    assert all(a[0] == 0.0 for a in out)
    assert ad.rms_ratio() == pytest.approx(0.25, rel=0.01)
    alpha_s = [a[1] for a in out]
    assert all(b >= a for a, b in itertools.pairwise(alpha_s))  # rising
    # once the window is full the slope is slow_gain * (0.25 - 1/6) per second
    slope = (alpha_s[1999] - alpha_s[1499]) / 0.5
    assert slope == pytest.approx(CFG.slow_gain * (0.25 - CFG.slow_target), rel=0.02)
    # excitation stops: RMS decays over the window T, then alpha_s integrates back to 0
    rest = [ad.update(0.0) for _ in range(round(4.0 / DT))]
    assert rest[-1] == (0.0, 0.0, 0.0)
    assert ad.rms_ratio() == 0.0


def test_rms_below_target_keeps_alpha_s_at_zero() -> None:
    ad = AlphaAdaptation(CFG, FSTAT, DT)
    out = _sine_run(ad, 0.1, 3.0)
    assert max(a[1] for a in out) == 0.0


def test_alpha_s_is_clamped_to_one_and_alpha_is_min_of_one_and_the_sum() -> None:
    ad = AlphaAdaptation(CFG, FSTAT, DT)
    for n in range(3000):
        af, als, alpha = ad.update(0.95 * FSTAT * (1 if (n // 40) % 2 else -1))
        assert 0.0 <= als <= 1.0
        assert alpha == min(1.0, af + als)
    assert als == 1.0
    assert alpha == 1.0
    # and recovery of both from saturation
    for _ in range(round(5.0 / DT)):
        af, als, alpha = ad.update(0.0)
    assert (af < 1e-6, als, alpha < 1e-6) == (True, 0.0, True)


def test_window_length_and_rms_of_a_constant() -> None:
    ad = AlphaAdaptation(AdaptiveConfig(rms_window=0.5), FSTAT, DT)
    assert ad.window_samples == 500
    for _ in range(250):
        ad.update(0.3 * FSTAT)
    assert ad.rms_ratio() == pytest.approx(0.3 * math.sqrt(0.5))  # half-filled window
    for _ in range(2000):
        ad.update(0.3 * FSTAT)
    assert ad.rms_ratio() == pytest.approx(0.3, rel=1e-12)


def test_nan_holds_the_previous_values() -> None:
    ad = AlphaAdaptation(CFG, FSTAT, DT)
    for _ in range(50):
        before = ad.update(0.9 * FSTAT)
    assert ad.update(math.nan) == before
    assert ad.rms_ratio() > 0


def test_bad_arguments() -> None:
    with pytest.raises(ValueError, match="static_tire_force"):
        AlphaAdaptation(CFG, 0.0, DT)
    with pytest.raises(ValueError, match="dt"):
        AlphaAdaptation(CFG, FSTAT, 0.0)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-3.0, 3.0, allow_nan=False), min_size=1, max_size=300))
def test_alphas_stay_in_range(ratios: list[float]) -> None:
    ad = AlphaAdaptation(AdaptiveConfig(rms_window=0.05), FSTAT, DT)
    for r in ratios:
        af, als, alpha = ad.update(r * FSTAT)
        assert 0.0 <= af <= 1.0
        assert 0.0 <= als <= 1.0
        assert alpha == min(1.0, af + als)
