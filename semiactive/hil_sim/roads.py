"""Road height profiles in distance (thesis section 2.6): ISO 8608 classes, bumps, transitions.

A profile is sampled on a uniform grid in travelled distance, not in time, so that the rear
wheels can read the same track ``wheelbase`` metres later (delay ``wheelbase / V``) and a
varying speed needs no new profile. Each track (left, right) is its own :class:`RoadTrack`.

Two ways to make a random ISO 8608 road, both reproducible from a ``numpy.random.Generator``:

* :func:`white_noise_track` - the thesis's integrated white noise (Eq 2.27), written in distance
  ``dz/dx = Ks w(x)``: a single -2 slope, drifting like the thesis's Fig 2.10b unless a leak
  (a first-order high-pass at ``leak_n`` cycles/m, far below the band of interest) is set;
* :func:`spectral_track` - a sum of cosines with random phases and the amplitudes of the
  two-slope PSD (Eq 2.24), done as one inverse real FFT; its Welch PSD follows the ISO line.

:func:`bump_track` is the cosine bump of Eq 2.28 (negative height: a pothole),
:func:`step_track` a kerb step with a half-cosine ramp, :func:`sine_track` a washboard; a
``profile`` segment is a measured road read by :mod:`semiactive.hil_sim.road_files`.
:func:`concatenate` joins segments with each one shifted to start at the height where the
previous one ended, so a class transition (A for 20 s then C) does not put a step into the road.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from semiactive.hil_sim.scenario import (
    BumpSegment,
    Iso8608Segment,
    ProfileSegment,
    Scenario,
    SineSegment,
    StepSegment,
)
from semiactive.standards import iso8608

FloatArray = npt.NDArray[np.float64]

DEFAULT_DX = 0.01
"""Default spatial step [m]: 100 samples per metre, Nyquist 50 cycles/m (750 Hz at 15 m/s)."""


@dataclass(frozen=True)
class RoadTrack:
    """Road height ``heights[k]`` [m] at distance ``k * dx`` [m] along one wheel track.

    :meth:`height` interpolates linearly and holds the end values outside the profile (the car
    sits on level road before the start and after the end).
    """

    heights: FloatArray
    dx: float

    def __post_init__(self) -> None:
        if self.heights.ndim != 1 or self.heights.size < 2:
            raise ValueError("a road track needs at least two heights")
        if not self.dx > 0.0:
            raise ValueError(f"dx must be > 0 m (got {self.dx})")

    @property
    def length(self) -> float:
        """Length covered by the samples [m]."""
        return (self.heights.size - 1) * self.dx

    def height(self, distance: float) -> float:
        """Road height [m] at ``distance`` [m]."""
        return self.sampler()(distance)

    def heights_at(self, distance: npt.ArrayLike) -> FloatArray:
        """Vectorised :meth:`height` for an array of distances [m]."""
        grid = np.arange(self.heights.size) * self.dx
        return np.interp(np.asarray(distance, dtype=float), grid, self.heights)

    def sampler(self) -> TrackSampler:
        """A fast per-step reader over plain Python floats (for the simulation loop)."""
        return TrackSampler(self)


class TrackSampler:
    """Linear interpolation in a plain ``list`` of floats: ~10x cheaper per call than numpy."""

    __slots__ = ("_h", "_inv_dx", "_last")

    def __init__(self, track: RoadTrack) -> None:
        self._h: list[float] = [float(v) for v in track.heights]
        self._inv_dx = 1.0 / track.dx
        self._last = len(self._h) - 1

    def __call__(self, distance: float) -> float:
        pos = distance * self._inv_dx
        if pos <= 0.0:
            return self._h[0]
        k = int(pos)
        if k >= self._last:
            return self._h[self._last]
        h = self._h
        lo = h[k]
        return lo + (pos - k) * (h[k + 1] - lo)


def _n_samples(length: float, dx: float) -> int:
    if not length > 0.0:
        raise ValueError(f"segment length must be > 0 m (got {length})")
    return max(2, round(length / dx) + 1)


def flat_track(length: float, dx: float = DEFAULT_DX) -> RoadTrack:
    """Level road of ``length`` [m]."""
    return RoadTrack(np.zeros(_n_samples(length, dx)), dx)


def white_noise_track(
    gd0: float,
    length: float,
    rng: np.random.Generator,
    dx: float = DEFAULT_DX,
    n0: float = iso8608.THESIS_N0,
    leak_n: float = 0.0,
) -> RoadTrack:
    """Integrated white noise of Eq 2.27 in distance: ``Gd(n) = gd0 (n/n0)^-2`` [m].

    With unit one-sided white noise ``w`` and ``Ks`` from :func:`iso8608.spatial_white_noise_gain`,
    each step of ``dx`` adds a normal increment of variance ``Ks^2 dx / 2``. ``leak_n``
    [cycles/m] > 0 turns the integrator into ``Ks / (s + 2 pi leak_n)`` so the height stays
    bounded; the PSD is then ``gd0 (n0/n)^2 / (1 + (leak_n/n)^2)``.
    """
    n = _n_samples(length, dx)
    ks = iso8608.spatial_white_noise_gain(gd0, n0)
    steps = rng.standard_normal(n - 1) * (ks * math.sqrt(dx / 2.0))
    heights = np.empty(n)
    heights[0] = 0.0
    if leak_n > 0.0:
        decay = math.exp(-2.0 * math.pi * leak_n * dx)
        z = 0.0
        for k, inc in enumerate(steps.tolist(), start=1):
            z = decay * z + inc
            heights[k] = z
    else:
        np.cumsum(steps, out=heights[1:])
    return RoadTrack(heights, dx)


def spectral_track(
    gd0: float,
    length: float,
    rng: np.random.Generator,
    dx: float = DEFAULT_DX,
    n0: float = iso8608.THESIS_N0,
    n_min: float = 0.01,
    n_max: float | None = None,
    w_low: float = iso8608.LOW_SLOPE,
    w_high: float = iso8608.HIGH_SLOPE,
) -> RoadTrack:
    """Sum of cosines with random phases following the two-slope PSD of Eq 2.24 [m].

    ``z(x) = sum_k A_k cos(2 pi n_k x + phi_k)``, ``n_k = k / L``, ``A_k = sqrt(2 Gd(n_k) / L)``
    for ``n_min <= n_k <= n_max`` (default: up to the grid's Nyquist frequency), ``phi_k``
    uniform in [0, 2 pi). Evaluated as one inverse real FFT, so the profile is periodic in ``L``
    (the FFT length covers at least ``length``, and at least ``1 / n_min`` so that the lowest
    wave is resolved); it is cut to ``length``.
    """
    n = _n_samples(length, dx)
    n_fft = max(n, math.ceil(1.0 / (n_min * dx)) if n_min > 0.0 else n)
    n_fft += n_fft % 2
    span = n_fft * dx
    freqs = np.arange(n_fft // 2 + 1) / span
    top = 0.5 / dx if n_max is None else min(n_max, 0.5 / dx)
    band = (freqs >= max(n_min, 1.0 / span)) & (freqs <= top)
    amp = np.zeros_like(freqs)
    amp[band] = np.sqrt(
        2.0 * iso8608.two_slope_spatial_psd(freqs[band], gd0, n0, w_low, w_high) / span
    )
    phases = rng.uniform(0.0, 2.0 * math.pi, size=freqs.size)
    # irfft(X)[m] = (1/N) sum_k (X_k e^{i..} + c.c.) = (2/N) sum_k Re(X_k e^{i..}) for 0<k<N/2.
    spectrum = 0.5 * n_fft * amp * np.exp(1j * phases)
    heights = np.fft.irfft(spectrum, n=n_fft)[:n]
    return RoadTrack(np.asarray(heights - heights[0], dtype=float), dx)


def bump_track(
    height: float,
    bump_length: float,
    start: float,
    length: float,
    dx: float = DEFAULT_DX,
) -> RoadTrack:
    """Cosine bump of Eq 2.28 on level road: ``zr = hb (1 - cos(2 pi (x - x0) / Lb))`` [m].

    ``height`` is the full bump height (``hb = height / 2``), ``bump_length`` is ``Lb`` [m],
    ``start`` is ``x0`` [m] from the beginning of the segment of ``length`` [m]. A negative
    height makes a pothole of the same shape.
    """
    if not bump_length > 0.0:
        raise ValueError(f"bump length must be > 0 m (got {bump_length})")
    if start < 0.0 or start + bump_length > length + 1e-9:
        raise ValueError(
            f"bump from {start:g} m to {start + bump_length:g} m "
            f"does not fit a {length:g} m segment"
        )
    x = np.arange(_n_samples(length, dx)) * dx
    inside = (x >= start) & (x <= start + bump_length)
    heights = np.zeros_like(x)
    heights[inside] = (
        0.5 * height * (1.0 - np.cos(2.0 * math.pi * (x[inside] - start) / bump_length))
    )
    return RoadTrack(heights, dx)


def step_track(
    height: float,
    ramp: float,
    start: float,
    length: float,
    dx: float = DEFAULT_DX,
) -> RoadTrack:
    """Kerb step on level road: ``z = h (1 - cos(pi (x - x0) / Lr)) / 2`` on the ramp, ``h``
    after it [m] (``height`` h, ``ramp`` Lr [m], ``start`` x0 [m]; negative h: a step down).

    The half-cosine ramp keeps height and slope continuous, the way a tyre's contact patch
    envelops the edge of a kerb (its length is of the order of the ramp).
    """
    if not ramp > 0.0:
        raise ValueError(f"ramp length must be > 0 m (got {ramp})")
    if start < 0.0 or start + ramp > length + 1e-9:
        raise ValueError(
            f"step ramp from {start:g} m to {start + ramp:g} m does not fit a {length:g} m segment"
        )
    x = np.arange(_n_samples(length, dx)) * dx
    phase = np.clip((x - start) / ramp, 0.0, 1.0)
    return RoadTrack(0.5 * height * (1.0 - np.cos(math.pi * phase)), dx)


def sine_track(
    amplitude: float,
    wavelength: float,
    start: float,
    length: float,
    dx: float = DEFAULT_DX,
) -> RoadTrack:
    """Washboard on level road: ``z = A sin(2 pi (x - x0) / lambda)`` for ``x >= x0`` [m].

    It starts at zero height (continuous with the level road before it); at the speed ``V``
    it excites the car at ``V / lambda`` Hz.
    """
    if not wavelength > 0.0:
        raise ValueError(f"wavelength must be > 0 m (got {wavelength})")
    x = np.arange(_n_samples(length, dx)) * dx
    heights = np.where(
        x >= start, amplitude * np.sin(2.0 * math.pi * (x - start) / wavelength), 0.0
    )
    return RoadTrack(np.asarray(heights, dtype=float), dx)


def concatenate(segments: Sequence[RoadTrack]) -> RoadTrack:
    """Join segments end to start, each shifted to begin where the previous one ended."""
    if not segments:
        raise ValueError("no road segments")
    dx = segments[0].dx
    if any(abs(s.dx - dx) > 1e-12 for s in segments):
        raise ValueError("road segments must share one dx")
    parts = [segments[0].heights]
    level = float(segments[0].heights[-1])
    for seg in segments[1:]:
        shifted = seg.heights[1:] - seg.heights[0] + level
        parts.append(shifted)
        level = float(shifted[-1])
    return RoadTrack(np.concatenate(parts), dx)


def scenario_tracks(scenario: Scenario) -> tuple[RoadTrack, RoadTrack]:
    """(left, right) tracks of a scenario's road, reproducible from ``scenario.seed``.

    Random segments draw from independent child streams of the seed per segment and track;
    ``road.tracks: identical`` gives the right track the left one's heights.
    """
    spec = scenario.road
    dx = spec.dx
    seeds = np.random.SeedSequence(scenario.seed).spawn(2 * len(spec.segments))
    left: list[RoadTrack] = []
    right: list[RoadTrack] = []
    for k, (seg, length) in enumerate(zip(spec.segments, scenario.segment_lengths(), strict=True)):
        if isinstance(seg, Iso8608Segment):
            gd0 = iso8608.road_class_gd0(seg.road_class)
            make = spectral_track if seg.method == "spectral" else white_noise_track
            lt = make(gd0, length, np.random.default_rng(seeds[2 * k]), dx=dx)
            rt = (
                lt
                if spec.tracks == "identical"
                else make(gd0, length, np.random.default_rng(seeds[2 * k + 1]), dx=dx)
            )
        elif isinstance(seg, BumpSegment | StepSegment | SineSegment):
            if isinstance(seg, BumpSegment):
                event = bump_track(seg.height, seg.bump_length, seg.at, length, dx)
            elif isinstance(seg, StepSegment):
                event = step_track(seg.height, seg.ramp, seg.at, length, dx)
            else:
                wavelength = seg.wavelength or scenario.speed / float(seg.frequency or 1.0)
                event = sine_track(seg.amplitude, wavelength, seg.at, length, dx)
            flat = flat_track(length, dx)
            lt = event if seg.tracks in ("both", "left") else flat
            rt = event if seg.tracks in ("both", "right") else flat
        elif isinstance(seg, ProfileSegment):
            road = scenario.profile_road(k)
            zl, zr = road.heights(seg.start, _n_samples(length, dx), dx)
            lt = RoadTrack(seg.scale * zl, dx)
            rt = RoadTrack(seg.scale * zr, dx)
        else:
            lt = rt = flat_track(length, dx)
        left.append(lt)
        right.append(rt)
    return concatenate(left), concatenate(right)
