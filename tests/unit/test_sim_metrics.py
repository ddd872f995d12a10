"""Ride/handling metrics (Table 5.1 figures, Fig 4.9 running RMS and PSD)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from semiactive.hil_sim import metrics
from semiactive.standards.iso2631 import wk_gain

FS = 1000.0


def test_rms_peak_and_percent_change() -> None:
    t = np.arange(0, 10, 1 / FS)
    x = 2.0 * np.sin(2 * math.pi * 3.0 * t)
    assert metrics.rms(x) == pytest.approx(2.0 / math.sqrt(2), rel=1e-3)
    assert metrics.peak(-x) == pytest.approx(2.0, rel=1e-4)
    assert metrics.percent_change(0.9, 1.0) == pytest.approx(-10.0)
    assert math.isnan(metrics.percent_change(1.0, 0.0))
    with pytest.raises(ValueError, match="empty"):
        metrics.rms([])


def test_wk_weighted_rms_of_a_sine_is_its_rms_times_the_wk_gain() -> None:
    t = np.arange(0, 20, 1 / FS)
    f = 5.0
    a = np.sin(2 * math.pi * f * t)
    m = metrics.corner_metrics(a, a * 0, a * 0, np.ones_like(a, bool), FS, start=round(5 * FS))
    assert m.accel_wk_rms == pytest.approx(float(wk_gain(f)) / math.sqrt(2), rel=0.01)
    assert m.accel_rms == pytest.approx(1 / math.sqrt(2), rel=1e-3)


def test_running_rms_and_lift_off_time() -> None:
    x = np.concatenate([np.zeros(1000), np.full(2000, 3.0)])
    r = metrics.running_rms(x, FS, window=1.0)
    assert r[999] == 0.0
    assert r[1499] == pytest.approx(3.0 * math.sqrt(0.5))
    assert r[-1] == pytest.approx(3.0)
    contact = np.ones(3000, bool)
    contact[100:150] = False
    assert metrics.lift_off_time(contact, FS) == pytest.approx(0.05)


def test_psd_finds_the_tone() -> None:
    t = np.arange(0, 30, 1 / FS)
    f, p = metrics.sprung_accel_psd(np.sin(2 * math.pi * 1.5 * t), FS)
    assert f[np.argmax(p)] == pytest.approx(1.5, abs=0.1)
    # Parseval: the integral of the one-sided PSD is the variance
    assert np.trapezoid(p, f) == pytest.approx(0.5, rel=0.05)
