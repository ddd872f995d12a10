"""ISO 2631-1 Wk weighting: analog gain vs Table 3, digital filter vs analog gain."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy import signal

from semiactive.standards.iso2631 import (
    WK,
    WK_TABLE,
    TabulatedWeight,
    wk_filter,
    wk_gain,
    wk_response,
    wk_sos,
    wk_weighted_rms,
)

FS = 1000.0


@pytest.mark.parametrize("row", WK_TABLE, ids=lambda r: f"{r.nominal_hz:g}Hz")
def test_analog_gain_matches_table_3(row: TabulatedWeight) -> None:
    assert float(wk_gain(row.nominal_hz)) == pytest.approx(row.weight, rel=0.01)


def test_table_covers_0p1_to_400_hz_in_third_octaves() -> None:
    nominal = [r.nominal_hz for r in WK_TABLE]
    assert nominal[0] == 0.1 and nominal[-1] == 400.0
    ratios = np.diff(np.log10(nominal))
    assert np.allclose(ratios, 0.1, atol=0.012)
    assert [r.band for r in WK_TABLE] == list(range(-10, 27))


def test_upward_step_needs_distinct_f5_f6() -> None:
    # f5 = f6 (a tempting typo) removes the step: the gain at 1 Hz would no longer be ~0.48.
    flat = dataclasses.replace(WK, f6_hz=WK.f5_hz)
    assert float(wk_gain(1.0)) == pytest.approx(0.482, rel=0.01)
    assert float(wk_gain(1.0, flat)) > 0.9


def test_response_is_complex_and_gain_is_its_modulus() -> None:
    f = np.array([0.5, 5.0, 50.0])
    h = wk_response(f)
    assert h.dtype == np.complex128
    assert np.allclose(np.abs(h), wk_gain(f))


def test_digital_response_matches_analog_gain_0p5_to_80_hz() -> None:
    f = np.geomspace(0.5, 80.0, 500)
    _, h = signal.sosfreqz(wk_sos(FS), worN=f, fs=FS)
    assert np.max(np.abs(np.abs(h) / wk_gain(f) - 1.0)) < 0.01


@pytest.mark.parametrize("f_hz", [0.5, 1.0, 2.5, 4.0, 8.0, 12.5, 31.5, 63.0, 80.0])
def test_filtered_sine_amplitude_matches_analog_gain(f_hz: float) -> None:
    # Whole number of periods after the 0.4 Hz high-pass has settled; RMS ratio = gain.
    periods = max(4, math.ceil(2.0 * f_hz))
    settle = 20.0
    t = np.arange(0.0, settle + periods / f_hz, 1.0 / FS)
    x = np.sin(2.0 * math.pi * f_hz * t)
    y = wk_filter(x, FS)
    tail = t >= settle
    n = round(periods / f_hz * FS)
    ratio = np.sqrt(np.mean(y[tail][-n:] ** 2)) / np.sqrt(np.mean(x[tail][-n:] ** 2))
    assert ratio == pytest.approx(float(wk_gain(f_hz)), rel=0.01)


def test_weighted_rms_of_a_sine() -> None:
    f_hz, amp = 5.0, 2.0
    t = np.arange(0.0, 30.0, 1.0 / FS)
    rms = wk_weighted_rms(amp * np.sin(2 * math.pi * f_hz * t), FS, settle_s=20.0)
    assert rms == pytest.approx(amp / math.sqrt(2.0) * float(wk_gain(f_hz)), rel=0.01)


def test_sos_is_a_fresh_copy() -> None:
    a = wk_sos(FS)
    a[0, 0] = 123.0
    assert wk_sos(FS)[0, 0] != 123.0


@pytest.mark.parametrize("fs", [0.0, -5.0, math.nan, 150.0])
def test_bad_sample_rate_is_rejected(fs: float) -> None:
    with pytest.raises(ValueError, match="sample rate"):
        wk_sos(fs)


def test_low_rate_without_band_limit() -> None:
    sos = wk_sos(150.0, band_limit=False)
    assert sos.shape == (3, 6)
    f = np.geomspace(0.5, 37.5, 50)
    _, h = signal.sosfreqz(sos, worN=f, fs=150.0)
    # Warping that close to Nyquist costs accuracy: the documented worst case is ~9 %.
    assert np.max(np.abs(np.abs(h) / wk_gain(f, band_limit=False) - 1.0)) < 0.1


def test_rms_rejects_too_short_signal() -> None:
    with pytest.raises(ValueError, match="settle_s"):
        wk_weighted_rms(np.zeros(100), FS, settle_s=1.0)
