"""ISO 8608 road PSD (thesis section 2.6.1, Eq 2.24-2.27, Table 2.4)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from semiactive.errors import UserError
from semiactive.standards import iso8608


def test_class_table_is_the_geometric_means_of_table_2_4() -> None:
    expected = {"A": 4, "B": 16, "C": 64, "D": 256, "E": 1024, "F": 4096, "G": 16384, "H": 65536}
    for cls, value in expected.items():
        assert iso8608.road_class_gd0(cls) == pytest.approx(value * 1e-6)
    assert iso8608.road_class_gd0(" c ") == iso8608.road_class_gd0("C")


def test_other_reference_frequency_describes_the_same_line() -> None:
    gd_iso = iso8608.road_class_gd0("C", n0=iso8608.ISO_N0)
    # same PSD value at any n on the -2 branch whichever reference is used
    for n in (0.02, 0.1, 0.15):
        a = iso8608.spatial_psd(n, iso8608.road_class_gd0("C"))
        b = iso8608.spatial_psd(n, gd_iso, n0=iso8608.ISO_N0)
        assert a == pytest.approx(b)
    with pytest.raises(ValueError, match="n0"):
        iso8608.road_class_gd0("A", n0=1.0)


def test_unknown_class_is_a_user_error_listing_the_classes() -> None:
    with pytest.raises(UserError, match="A, B, C, D, E, F, G, H"):
        iso8608.road_class_gd0("Z")


def test_two_slopes_meet_at_the_break_and_have_slopes_2_and_1_5() -> None:
    gd0 = 64e-6
    n0 = iso8608.THESIS_N0
    assert iso8608.two_slope_spatial_psd(n0, gd0) == pytest.approx(gd0)
    lo = iso8608.two_slope_spatial_psd(np.array([n0 / 10, n0]), gd0)
    hi = iso8608.two_slope_spatial_psd(np.array([n0, n0 * 10]), gd0)
    assert math.log10(lo[0] / lo[1]) == pytest.approx(2.0)
    assert math.log10(hi[0] / hi[1]) == pytest.approx(1.5)
    assert isinstance(iso8608.two_slope_spatial_psd(0.3, gd0), float)


def test_temporal_psd_is_spatial_psd_over_speed_eq_2_25() -> None:
    gd0, v = 16e-6, 15.0
    f = np.array([0.5, 1.0, 5.0, 20.0])
    np.testing.assert_allclose(
        iso8608.two_slope_temporal_psd(f, v, gd0), iso8608.two_slope_spatial_psd(f / v, gd0) / v
    )
    np.testing.assert_allclose(iso8608.temporal_psd(f, v, gd0), iso8608.spatial_psd(f / v, gd0) / v)
    # Eq 2.26 written out for f <= f0 = V / (2 pi)
    f_low = 1.0
    assert iso8608.two_slope_temporal_psd(f_low, v, gd0) == pytest.approx(
        gd0 / v * (2 * math.pi * f_low / v) ** -2.0
    )
    with pytest.raises(ValueError, match="speed"):
        iso8608.temporal_psd(1.0, 0.0, gd0)


def test_white_noise_gain_matches_the_minus_2_line_eq_2_27() -> None:
    gd0, v = 64e-6, 20.0
    k = iso8608.integrated_white_noise_gain(gd0, v)
    assert k == pytest.approx(math.sqrt(gd0 * v))  # the thesis's K for n0 = 1/(2 pi)
    for f in (0.3, 2.0, 10.0):
        assert k**2 / (2 * math.pi * f) ** 2 == pytest.approx(iso8608.temporal_psd(f, v, gd0))
    ks = iso8608.spatial_white_noise_gain(gd0)
    assert ks * math.sqrt(v) == pytest.approx(k)
