"""Road profiles of thesis section 2.6: ISO 8608 synthesis, the cosine bump, transitions."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy import signal

from semiactive.hil_sim import roads
from semiactive.hil_sim.scenario import parse_scenario
from semiactive.standards import iso8608


def test_spectral_profile_follows_the_two_slope_iso_line_within_2_db() -> None:
    # 8 km at 5 cm: Welch segments of 410 m (0.0024 cycles/m bins), ~38 averages
    gd0 = iso8608.road_class_gd0("C")
    dx = 0.05
    track = roads.spectral_track(gd0, 8000.0, np.random.default_rng(7), dx=dx, n_min=0.005)
    f, p = signal.welch(track.heights, fs=1 / dx, nperseg=8192)
    band = (f >= 0.05) & (f <= 5.0)
    err_db = 10 * np.log10(p[band] / iso8608.two_slope_spatial_psd(f[band], gd0))
    assert np.all(np.abs(err_db) < 2.0), (err_db.min(), err_db.max())


def test_white_noise_profile_follows_the_minus_2_line_in_third_octaves() -> None:
    # Eq 2.27 is a random process: per-bin Welch estimates scatter by a few dB, so compare
    # one-third-octave band averages (each holds many bins) with the single-slope line.
    gd0 = iso8608.road_class_gd0("A")
    dx = 0.05
    track = roads.white_noise_track(gd0, 16000.0, np.random.default_rng(3), dx=dx, leak_n=0.002)
    f, p = signal.welch(track.heights, fs=1 / dx, nperseg=8192)
    f, p = f[1:], p[1:]
    ref = iso8608.spatial_psd(f, gd0) / (1 + (0.002 / f) ** 2)
    edges = 0.05 * 2 ** (np.arange(0, 21) / 3)  # 0.05 .. 5 cycles/m
    for lo, hi in itertools.pairwise(edges):
        sel = (f >= lo) & (f < hi)
        err_db = 10 * np.log10(p[sel].mean() / ref[sel].mean())
        assert abs(err_db) < 2.0, (lo, hi, err_db)


def test_profiles_are_reproducible_from_the_seed() -> None:
    a = roads.spectral_track(1e-5, 50.0, np.random.default_rng(1))
    b = roads.spectral_track(1e-5, 50.0, np.random.default_rng(1))
    c = roads.spectral_track(1e-5, 50.0, np.random.default_rng(2))
    np.testing.assert_array_equal(a.heights, b.heights)
    assert not np.array_equal(a.heights, c.heights)


def test_cosine_bump_eq_2_28() -> None:
    track = roads.bump_track(0.06, 1.5, start=5.0, length=10.0, dx=0.01)
    assert track.height(4.99) == 0.0
    assert track.height(5.75) == pytest.approx(0.06)  # top at the middle: 2 hb
    assert track.height(5.0 + 0.375) == pytest.approx(0.03)  # hb (1 - cos(pi/2))
    assert track.height(6.51) == 0.0
    assert track.heights.max() == pytest.approx(0.06)
    with pytest.raises(ValueError, match="does not fit"):
        roads.bump_track(0.06, 1.5, start=9.0, length=10.0)


def test_track_interpolates_and_holds_the_ends() -> None:
    track = roads.RoadTrack(np.array([0.0, 1.0, 3.0]), 0.5)
    sample = track.sampler()
    assert sample(0.25) == pytest.approx(0.5)
    assert sample(0.75) == pytest.approx(2.0)
    assert sample(-3.0) == 0.0 and sample(10.0) == 3.0
    np.testing.assert_allclose(track.heights_at([0.25, 0.75, 10.0]), [0.5, 2.0, 3.0])


def test_class_transition_is_continuous_and_4x_rougher() -> None:
    scenario = parse_scenario(
        {
            "speed": 15.0,
            "seed": 4,
            "road": {
                "segments": [
                    {"kind": "iso8608", "class": "A", "length": 400.0},
                    {"kind": "iso8608", "class": "C", "length": 400.0},
                ]
            },
        }
    )
    left, right = roads.scenario_tracks(scenario)
    assert left.length == pytest.approx(800.0)
    h = left.heights
    k = round(400.0 / left.dx)
    steps = np.abs(np.diff(h))
    assert steps[k - 1] < 5 * np.median(steps[k : k + 1000]) + 1e-6  # no step at the junction
    # Gd(C) = 16 Gd(A): the slope (dominated by short waves) is 4x larger in RMS
    ratio = np.std(np.diff(h[k:])) / np.std(np.diff(h[:k]))
    assert ratio == pytest.approx(4.0, rel=0.15)
    assert not np.array_equal(left.heights, right.heights)  # independent tracks


def test_kerb_step_is_continuous_and_holds_its_height() -> None:
    track = roads.step_track(0.1, 0.2, start=1.0, length=3.0, dx=0.01)
    assert track.height(0.99) == 0.0
    assert track.height(1.1) == pytest.approx(0.05)  # half-way up the half-cosine ramp
    assert track.height(1.2) == pytest.approx(0.1) and track.height(3.0) == pytest.approx(0.1)
    slope = np.diff(track.heights) / 0.01
    # peak slope h pi / (2 Lr); a 1 cm chord of the 20 cm ramp reads 0.4 % low
    assert slope.max() == pytest.approx(0.1 * np.pi / (2 * 0.2), rel=5e-3)
    assert abs(slope[0]) < 1e-12 and abs(slope[-1]) < 1e-12
    down = roads.step_track(-0.12, 0.15, start=0.5, length=2.0)
    assert down.heights[-1] == pytest.approx(-0.12)
    with pytest.raises(ValueError, match="does not fit"):
        roads.step_track(0.1, 0.2, start=2.9, length=3.0)


def test_washboard_sine_and_its_frequency_at_the_speed() -> None:
    track = roads.sine_track(0.005, 0.8, start=0.4, length=4.0, dx=0.01)
    x = np.arange(track.heights.size) * 0.01
    want = np.where(x >= 0.4, 0.005 * np.sin(2 * np.pi * (x - 0.4) / 0.8), 0.0)
    np.testing.assert_allclose(track.heights, want, atol=1e-15)
    sc = parse_scenario(
        {
            "speed": 12.0,
            "road": {
                "segments": [
                    {"kind": "flat", "length": 3.0},
                    {"kind": "sine", "amplitude": 0.005, "frequency": 10.0, "duration": 1.0},
                ]
            },
        }
    )
    left, right = roads.scenario_tracks(sc)
    z = left.heights[300:]
    # 10 Hz at 12 m/s: wavelength 1.2 m, ten periods in 12 m
    x = np.arange(z.size) * left.dx
    np.testing.assert_allclose(z, 0.005 * np.sin(2 * np.pi * x / 1.2), atol=1e-12)
    np.testing.assert_array_equal(left.heights, right.heights)


@pytest.mark.parametrize("kind", ["bump", "step", "sine"])
def test_one_sided_events(kind: str) -> None:
    seg = {
        "bump": {"kind": "bump", "height": -0.05, "bump_length": 0.8, "at": 1.0},
        "step": {"kind": "step", "height": 0.1, "at": 1.0},
        "sine": {"kind": "sine", "amplitude": 0.01, "wavelength": 2.0, "at": 1.0},
    }[kind]
    for side in ("left", "right"):
        sc = parse_scenario(
            {"speed": 10.0, "road": {"segments": [{**seg, "length": 5.0, "tracks": side}]}}
        )
        left, right = roads.scenario_tracks(sc)
        hit, level = (left, right) if side == "left" else (right, left)
        assert np.abs(hit.heights).max() > 0.0
        assert not level.heights.any()
