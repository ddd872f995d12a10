"""Simulation scenarios: YAML in, typed and validated :class:`Scenario` out.

A scenario says what the simulated car drives over and how: the vehicle model, the road as a
list of segments (ISO 8608 classes, level road, cosine bumps and potholes of thesis section 2.6,
kerb steps, washboard sines, measured roads from OpenCRG or CSV files), the speed,
the duration, manoeuvres (longitudinal/lateral acceleration that pitch and roll the body, e.g.
the periodic accelerating and braking of section 5.3), the random seed and the metrics window.
Errors use the style of :mod:`semiactive.config`: one line per problem naming the file and the
key path, raised as :class:`ScenarioError` (a :class:`~semiactive.errors.UserError`).

The names ``rough`` and ``bump`` (any file stem in the repository's ``scenarios/``) resolve to
``scenarios/<name>.yaml``; anything else is a path. The schema is a set of strict pydantic models,
so later issues extend it by adding fields or segment kinds (faults, speed profiles).

Example (``scenarios/rough.yaml``)::

    name: rough
    vehicle: quarter
    speed: 15.0            # m/s
    seed: 1
    road:
      segments:
        - {kind: iso8608, class: A, duration: 20}   # s at the scenario speed
        - {kind: iso8608, class: C, duration: 20}
    metrics: {start: 1.0}
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal

import numpy as np
import numpy.typing as npt
from pydantic import ConfigDict, Field, ValidationError, model_validator

from semiactive.config import (
    PHYSICAL_RANGES,
    ConfigError,
    StrictModel,
    _format_errors,
    load_yaml,
)
from semiactive.hil_sim.faults import Fault
from semiactive.standards.iso8608 import ROAD_CLASSES

if TYPE_CHECKING:
    from semiactive.hil_sim.road_files import FileRoad

FloatArray = npt.NDArray[np.float64]

SCENARIO_DIR = Path(__file__).resolve().parents[2] / "scenarios"
"""The repository's scenario directory (names given without a path resolve here)."""

MAX_DURATION_S = 3600.0
"""Longest simulated run [s]: an hour of driving (the HIL log of an hour is ~2 GB)."""
MAX_ROAD_POINTS = 20_000_000
"""Most road-profile points per track (160 MB of float64)."""

Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]
MAX_BUMP_HEIGHT_M = PHYSICAL_RANGES["scenario bump height"].hi
"""Largest bump or pothole [m] (semiactive.config.PHYSICAL_RANGES); at 1e6 m the sensor model
overflowed (issue 25 item 6)."""
MAX_SEED = 2**63 - 1
"""Seeds are 0..2^63-1 (numpy's SeedSequence refuses a negative one with a traceback)."""


class ScenarioError(ConfigError):
    """A scenario file is missing, unreadable or invalid; ``str()`` is the user message."""


class _Strict(StrictModel):
    # StrictModel: no inf/nan, no true-as-number or text-as-number (semiactive.config)
    model_config = ConfigDict(
        extra="forbid", frozen=True, populate_by_name=True, allow_inf_nan=False
    )


class _Segment(_Strict):
    """Common to all road segments: how long, as a distance or as a time at the speed."""

    length: Positive | None = Field(None, description="segment length [m]")
    duration: Positive | None = Field(None, description="segment duration at the speed [s]")

    @model_validator(mode="after")
    def _one_extent(self) -> _Segment:
        if (self.length is None) == (self.duration is None):
            raise ValueError("give exactly one of length [m] or duration [s]")
        return self


class Iso8608Segment(_Segment):
    """Random road of an ISO 8608 class (Table 2.4)."""

    kind: Literal["iso8608"]
    road_class: str = Field(alias="class", description="A (very good) .. H")
    method: Literal["spectral", "white_noise"] = Field(
        "spectral",
        description="spectral: random-phase cosines on the two-slope PSD (Eq 2.24); "
        "white_noise: integrated white noise (Eq 2.27)",
    )

    @model_validator(mode="after")
    def _known_class(self) -> Iso8608Segment:
        if self.road_class.strip().upper() not in ROAD_CLASSES:
            raise ValueError(
                f"unknown road class {self.road_class!r}: expected one of {', '.join(ROAD_CLASSES)}"
            )
        return self


class FlatSegment(_Segment):
    """Level road."""

    kind: Literal["flat"]


class BumpSegment(_Segment):
    """Level road with a cosine bump (Eq 2.28) across the chosen tracks."""

    kind: Literal["bump"]
    height: Annotated[float, Field(ge=-MAX_BUMP_HEIGHT_M, le=MAX_BUMP_HEIGHT_M)] = Field(
        0.06, description="bump height [m] (negative: pothole)"
    )
    bump_length: Positive = Field(1.5, description="bump length Lb along the road [m]")
    at: NonNegative = Field(0.0, description="bump start from the segment start [m]")
    tracks: Literal["both", "left", "right"] = "both"


class StepSegment(_Segment):
    """Level road with a kerb step of ``height`` at ``at``, ramped over ``ramp`` metres.

    The ramp is a half cosine, ``z = h (1 - cos(pi (x - at) / ramp)) / 2``, so height and slope
    are continuous; after it the road stays ``height`` higher (negative: a step down).
    """

    kind: Literal["step"]
    height: float = Field(description="step height [m] (+ = up a kerb, - = down)")
    ramp: Positive = Field(
        0.1, description="ramp length [m] (a real tyre envelops a kerb over ~0.1-0.2 m)"
    )
    at: NonNegative = Field(0.0, description="ramp start from the segment start [m]")
    tracks: Literal["both", "left", "right"] = "both"

    @model_validator(mode="after")
    def _nonzero(self) -> StepSegment:
        if self.height == 0.0:
            raise ValueError("a step needs a non-zero height")
        return self


class SineSegment(_Segment):
    """Washboard: ``z = amplitude sin(2 pi (x - at) / wavelength)`` from ``at`` to the end.

    ``frequency`` [Hz] instead of ``wavelength`` means ``wavelength = speed / frequency`` at the
    scenario's ``speed`` (with a speed profile the frequency then drifts with the speed).
    """

    kind: Literal["sine"]
    amplitude: Positive = Field(description="amplitude [m] (half the peak-to-peak height)")
    wavelength: Positive | None = Field(None, description="wavelength along the road [m]")
    frequency: Positive | None = Field(None, description="temporal frequency at `speed` [Hz]")
    at: NonNegative = Field(0.0, description="washboard start from the segment start [m]")
    tracks: Literal["both", "left", "right"] = "both"

    @model_validator(mode="after")
    def _one_period(self) -> SineSegment:
        if (self.wavelength is None) == (self.frequency is None):
            raise ValueError("give exactly one of wavelength [m] or frequency [Hz]")
        return self


class ProfileSegment(_Strict):
    """A measured road from a file (:mod:`semiactive.hil_sim.road_files`).

    ``file`` is relative to the scenario file (to the working directory for a scenario that
    was not read from a file). The segment covers the file's road from
    ``start`` [m] for ``length`` [m] or ``duration`` [s] (default: to the end of the file).
    OpenCRG: the left and right wheel tracks run at ``v = offset +- track_width / 2``.
    """

    kind: Literal["profile"]
    file: str = Field(min_length=1, description="road file, relative to the scenario file")
    format: Literal["opencrg", "csv"]
    offset: float = Field(
        0.0, description="OpenCRG: lateral offset v [m] of the car's centre line (+ = left)"
    )
    track_width: Positive = Field(
        1.58, description="OpenCRG: lateral distance between the wheel tracks [m] (the car's)"
    )
    scale: Positive = Field(1.0, description="factor on the file's elevations")
    start: NonNegative = Field(0.0, description="where in the file the segment starts [m]")
    length: Positive | None = Field(None, description="segment length [m] (default: the file)")
    duration: Positive | None = Field(None, description="segment duration at the speed [s]")

    @model_validator(mode="after")
    def _extent(self) -> ProfileSegment:
        if self.length is not None and self.duration is not None:
            raise ValueError("give at most one of length [m] or duration [s]")
        if self.format == "csv" and self.offset != 0.0:
            raise ValueError("offset applies to OpenCRG files only (a CSV holds the tracks)")
        return self


RoadSegment = Annotated[
    Iso8608Segment | FlatSegment | BumpSegment | StepSegment | SineSegment | ProfileSegment,
    Field(discriminator="kind"),
]


class RoadSpec(_Strict):
    segments: list[RoadSegment] = Field(min_length=1)
    dx: Positive = Field(0.01, description="spatial step of the profile [m]")
    tracks: Literal["independent", "identical"] = Field(
        "independent", description="left and right random tracks independent or the same"
    )


class Manoeuvre(_Strict):
    """A vehicle acceleration input that pitches (longitudinal) or rolls (lateral) the body."""

    axis: Literal["longitudinal", "lateral"]
    shape: Literal["sine", "square", "constant"] = "sine"
    amplitude: float = Field(description="acceleration amplitude [m/s^2] (+ = forward/left)")
    period: Positive = Field(2.0, description="period of sine/square [s]")
    rise_time: NonNegative = Field(
        0.1, description="square: time to swing between +-amplitude [s] (jerk limit)"
    )
    start: NonNegative = Field(0.0, description="from this time [s]")
    end: Positive | None = Field(None, description="until this time [s] (default: the end)")

    @model_validator(mode="after")
    def _ordered(self) -> Manoeuvre:
        if self.end is not None and self.end <= self.start:
            raise ValueError("end must be after start")
        if self.shape == "square" and self.rise_time >= self.period / 2:
            raise ValueError("rise_time must be shorter than half the period")
        return self

    def evaluate(self, t: FloatArray) -> FloatArray:
        """This manoeuvre's acceleration [m/s^2] at times ``t`` [s]."""
        tau = t - self.start
        if self.shape == "constant":
            a = np.full_like(t, self.amplitude)
        elif self.shape == "sine":
            a = self.amplitude * np.sin(2.0 * math.pi * tau / self.period)
        else:
            phase = np.mod(tau, self.period)
            half = 0.5 * self.period
            r = max(self.rise_time, 1e-9)
            # trapezoid: ramps up over r, holds +A, ramps to -A around half, holds, ramps back
            up = np.clip(phase / r, 0.0, 1.0)
            down = np.clip((phase - half) / r, 0.0, 1.0)
            back = np.clip((phase - self.period + r) / r, 0.0, 1.0)
            a = self.amplitude * (up - 2.0 * down + back)
        end = math.inf if self.end is None else self.end
        return np.where((t >= self.start) & (t < end), a, 0.0)


class MetricsWindow(_Strict):
    start: NonNegative = Field(0.0, description="metrics from this time [s]")
    end: Positive | None = Field(None, description="metrics until this time [s] (default: end)")


class SpeedPoint(_Strict):
    """One point of a piecewise-linear speed profile."""

    t: NonNegative = Field(description="time [s]")
    speed: Positive = Field(description="forward speed [m/s]")


SUITE_FAMILIES = ("random", "event", "manoeuvre", "mixed")
"""Road families of the suite (docs/suite.md)."""


class SuiteCase(_Strict):
    """The (kind, speed, size) a suite road instantiates; the split rule keeps them disjoint."""

    kind: str = Field(min_length=1, description="road type, e.g. iso8608-B, bump, kerb-up")
    speed: Positive = Field(description="speed of the case [m/s] (one of its set's speeds)")
    size: str | None = Field(None, description="event size label, e.g. 0.06x1.5; null: none")


class SuiteInfo(_Strict):
    """What a scenario is in the road suite (scenarios/suite/, docs/suite.md)."""

    family: Literal["random", "event", "manoeuvre", "mixed"]
    vehicles: list[Literal["quarter", "full"]]
    case: SuiteCase

    @model_validator(mode="after")
    def _vehicle_sets(self) -> SuiteInfo:
        if self.vehicles not in (["quarter", "full"], ["full"]):
            raise ValueError("vehicles must be [quarter, full] or [full]")
        if self.family == "manoeuvre" and self.vehicles != ["full"]:
            raise ValueError("a manoeuvre (pitch/roll, one-sided) is for the full car: [full]")
        return self


class Scenario(_Strict):
    name: str = "scenario"
    description: str = ""
    vehicle: Literal["quarter", "full"] = "quarter"
    speed: Positive = Field(description="forward speed [m/s]")
    duration: Positive | None = Field(None, description="simulated time [s] (default: the road)")
    seed: Annotated[int, Field(ge=0, le=MAX_SEED)] = Field(
        0, description="seed of the road and the sensor noise (numpy's SeedSequence: >= 0)"
    )
    road: RoadSpec
    manoeuvres: list[Manoeuvre] = Field(default_factory=list)
    metrics: MetricsWindow = Field(default_factory=MetricsWindow)
    speed_profile: list[SpeedPoint] = Field(
        default_factory=list,
        description="piecewise-linear speed [m/s] over time, held before the first and after "
        "the last point; empty = constant ``speed``",
    )
    faults: list[Fault] = Field(
        default_factory=list,
        description="faults on the timeline (semiactive.hil_sim.faults), acted out by the "
        "vehicle node of HIL runs; the offline simulation ignores them",
    )

    suite: SuiteInfo | None = Field(
        None, description="the scenario's place in the road suite (scenarios/suite/)"
    )

    source: str = Field("<memory>", exclude=True)

    @model_validator(mode="after")
    def _consistent(self) -> Scenario:
        if self.total_duration > MAX_DURATION_S:
            raise ValueError(
                f"the run lasts {self.total_duration:.3g} s, more than {MAX_DURATION_S:g} s "
                "(an hour of driving; split it into several scenarios)"
            )
        points = self.road_length / self.road.dx
        if points > MAX_ROAD_POINTS:
            raise ValueError(
                f"the road is {self.road_length:.3g} m at dx {self.road.dx:g} m: {points:.3g} "
                f"profile points, more than {MAX_ROAD_POINTS:.0e}"
            )
        for k, (seg, length) in enumerate(
            zip(self.road.segments, self.segment_lengths(), strict=True)
        ):
            if isinstance(seg, BumpSegment) and seg.at + seg.bump_length > length + 1e-9:
                raise ValueError(
                    f"road.segments.{k}: bump from {seg.at:g} m to "
                    f"{seg.at + seg.bump_length:g} m does not fit the {length:g} m segment"
                )
            if isinstance(seg, StepSegment) and seg.at + seg.ramp > length + 1e-9:
                raise ValueError(
                    f"road.segments.{k}: step ramp from {seg.at:g} m to "
                    f"{seg.at + seg.ramp:g} m does not fit the {length:g} m segment"
                )
            if isinstance(seg, SineSegment) and seg.at >= length:
                raise ValueError(
                    f"road.segments.{k}: washboard start {seg.at:g} m is not inside the "
                    f"{length:g} m segment"
                )
            if isinstance(seg, ProfileSegment):
                available = self.profile_road(k).length - seg.start
                if length > available + 1e-9:
                    raise ValueError(
                        f"road.segments.{k}: {length:g} m from {seg.start:g} m is longer than "
                        f"the file's road ({self.profile_road(k).length:g} m)"
                    )
        end = self.metrics.end if self.metrics.end is not None else self.total_duration
        if end > self.total_duration + 1e-9:
            raise ValueError(
                f"metrics.end {end:g} s is after the end of the run ({self.total_duration:g} s)"
            )
        if end <= self.metrics.start:
            raise ValueError("metrics.end must be after metrics.start")
        times = [p.t for p in self.speed_profile]
        if any(times[i + 1] <= times[i] for i in range(len(times) - 1)):
            raise ValueError("speed_profile times must increase")
        return self

    def segment_lengths(self) -> list[float]:
        """Length of each road segment [m] (durations converted at the scenario speed; a
        profile without either runs to the end of its file)."""
        out = []
        for k, s in enumerate(self.road.segments):
            if s.length is not None:
                out.append(s.length)
            elif s.duration is not None:
                out.append(s.duration * self.speed)
            else:  # a ProfileSegment without an extent: to the end of its file
                assert isinstance(s, ProfileSegment)
                rest = self.profile_road(k).length - s.start
                if not rest > 0.0:
                    raise ScenarioError(
                        f"{self.source}: road.segments.{k}: start {s.start:g} m is not before "
                        f"the end of the file's road ({self.profile_road(k).length:g} m)"
                    )
                out.append(rest)
        return out

    def profile_path(self, seg: ProfileSegment) -> Path:
        """The file of a profile segment: absolute, or relative to the scenario file."""
        path = Path(seg.file).expanduser()
        if path.is_absolute() or self.source == "<memory>":
            return path
        return Path(self.source).parent / path

    def profile_road(self, k: int) -> FileRoad:
        """The measured road of profile segment ``k`` (read once per file version)."""
        from semiactive.hil_sim.road_files import load_road_file

        seg = self.road.segments[k]
        assert isinstance(seg, ProfileSegment)
        try:
            return load_road_file(
                self.profile_path(seg), seg.format, offset=seg.offset, track_width=seg.track_width
            )
        except ScenarioError as exc:
            raise ScenarioError(f"{self.source}: road.segments.{k}: {exc}") from None

    @property
    def road_length(self) -> float:
        return sum(self.segment_lengths())

    @property
    def total_duration(self) -> float:
        """Simulated time [s]: ``duration`` or the time to drive the whole road."""
        return self.duration if self.duration is not None else self.road_length / self.speed

    def metrics_window(self) -> tuple[float, float]:
        end = self.metrics.end if self.metrics.end is not None else self.total_duration
        return self.metrics.start, end

    def speed_at(self, t: FloatArray) -> FloatArray:
        """Forward speed [m/s] at times ``t``: ``speed_profile`` interpolated, else ``speed``."""
        if self.speed_profile:
            tp = [p.t for p in self.speed_profile]
            vp = [p.speed for p in self.speed_profile]
            return np.asarray(np.interp(t, tp, vp), dtype=float)
        return np.full_like(t, self.speed)

    def distance_at(self, t: FloatArray) -> FloatArray:
        """Distance travelled [m] at times ``t`` (trapezoidal integral of the speed)."""
        v = self.speed_at(t)
        out = np.zeros_like(t)
        if t.size > 1:
            out[1:] = np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))
        return out + v[0] * t[0]

    def acceleration_inputs(self, t: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(longitudinal, lateral) acceleration [m/s^2] at times ``t`` from the manoeuvres."""
        ax = np.zeros_like(t)
        ay = np.zeros_like(t)
        for m in self.manoeuvres:
            (ax if m.axis == "longitudinal" else ay)[:] += m.evaluate(t)
        return ax, ay


def parse_scenario(data: Any, source: str = "<memory>") -> Scenario:
    """Validate an already-parsed YAML document."""
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: (top level): expected a mapping, got {type(data).__name__}")
    try:
        return Scenario.model_validate({**data, "source": source})
    except ValidationError as err:
        raise ScenarioError(_format_errors(source, err)) from None


def scenario_names() -> list[str]:
    """Names that resolve to files in :data:`SCENARIO_DIR`."""
    if not SCENARIO_DIR.is_dir():
        return []
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))


def resolve_scenario_path(name_or_path: str | Path) -> Path:
    """``rough`` -> ``scenarios/rough.yaml``; a path is returned as given."""
    text = str(name_or_path)
    if "/" not in text and not text.endswith((".yaml", ".yml")):
        candidate = SCENARIO_DIR / f"{text}.yaml"
        if candidate.is_file():
            return candidate
        known = ", ".join(scenario_names()) or "none found"
        raise ScenarioError(
            f"unknown scenario {text!r}: give a YAML file or one of: {known} (in {SCENARIO_DIR})"
        )
    return Path(text)


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load and validate a scenario by name (``rough``, ``bump``) or path."""
    path = resolve_scenario_path(name_or_path)
    try:
        data = load_yaml(path)
    except ConfigError as exc:
        raise ScenarioError(str(exc)) from None
    return parse_scenario(data, source=str(path))
