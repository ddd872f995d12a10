"""Filter design helpers of the estimator: Tustin against scipy, DF2T section against lfilter."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import bilinear, lfilter

from semiactive.control.filters import (
    Biquad1,
    frequency_response,
    highpass_integrator_biquad,
    lowpass_derivative_biquads,
    prewarped,
    tustin,
)

DT = 1e-3


def test_tustin_matches_scipy_bilinear() -> None:
    num, den = (0.0, 3.0, 5.0), (1.0, 40.0, 900.0)
    b, a = bilinear(num, den, fs=1.0 / DT)
    got = tustin(num, den, DT)
    assert np.allclose(got[:3], b / a[0])
    assert np.allclose(got[3:], a[1:] / a[0])


def test_prewarping_puts_the_corner_exactly() -> None:
    lp = lowpass_derivative_biquads(30.0, DT)[0]
    assert abs(frequency_response(lp, 30.0, DT)) == pytest.approx(1 / math.sqrt(2), rel=1e-9)
    assert abs(frequency_response(lp, 0.0, DT)) == pytest.approx(1.0, rel=1e-12)
    with pytest.raises(ValueError, match="Nyquist"):
        prewarped(500.0, DT)


def test_highpass_integrator_has_no_dc_gain() -> None:
    assert abs(frequency_response(highpass_integrator_biquad(0.5, DT), 0.0, DT)) < 1e-12


def test_direct_form_section_equals_lfilter_and_primes() -> None:
    bq = highpass_integrator_biquad(0.5, DT)
    x = np.sin(np.arange(3000) * 0.01) + 0.3
    f = Biquad1(bq)
    got = np.array([f.update(float(v)) for v in x])
    b0, b1, b2, a1, a2 = bq
    y = (b0 + b1 + b2) / (1 + a1 + a2)
    zi = np.array([b1 - a1 * y + b2 - a2 * y, b2 - a2 * y]) * x[0]
    want, _ = lfilter([b0, b1, b2], [1.0, a1, a2], x, zi=zi)
    assert np.allclose(got, want, atol=1e-12)
    f.reset()
    assert not f.primed
