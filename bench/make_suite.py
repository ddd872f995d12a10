"""Write the road suite scenarios/suite/ (docs/suite.md): suite.yaml, tune/*.yaml, check/*.yaml
and the two synthetic "measured" road files in roads/.

The YAML files are the suite (ordinary scenario files, reviewed and committed); this script is
how they were made, so a change of the rule is made here and the files are rewritten:

    .venv/bin/python bench/make_suite.py [--root scenarios/suite]

Every parameter below comes from the lists of docs/suite.md ("The split rule"); nothing here
was chosen by looking at a controller's result.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from semiactive.hil_sim import roads
from semiactive.hil_sim.road_files import write_opencrg
from semiactive.hil_sim.scenario import parse_scenario

ROOT = Path(__file__).resolve().parents[1] / "scenarios" / "suite"

SEEDS = {"tune": list(range(101, 107)), "check": list(range(201, 207))}

LEAD_S = 1.0  # s of level road before an event (estimator and filters settled)
SETTLE_S = 3.0  # s after it: body mode ~1.1-1.5 Hz at zeta ~0.3 has decayed to < 5 %
EVENT_METRICS_START = 0.5  # s
RANDOM_S = 20.0
RANDOM_METRICS_START = 1.0
WHEEL_RADIUS_M = 0.33  # m: a 17-inch passenger-car wheel (235/50 R17: 0.33 m)


def kerb_ramp(height: float) -> float:
    """Horizontal distance [m] over which the centre of a wheel of radius R rolling onto (or
    off) a square step of height h rises: sqrt(2 R h - h^2), the geometric filter of the tyre;
    the point-contact tyre model is given that ramp instead of the square edge."""
    h = abs(height)
    return round(math.sqrt(2.0 * WHEEL_RADIUS_M * h - h * h), 3)


@dataclass
class Road:
    stem: str
    family: str
    vehicles: list[str]
    kind: str
    speed: float
    size: str | None
    description: str
    segments: list[str]
    duration: float | None = None
    metrics_start: float = EVENT_METRICS_START
    manoeuvres: list[str] = field(default_factory=list)
    speed_profile: list[tuple[float, float]] = field(default_factory=list)
    comment: str = ""

    def yaml(self, seed: int) -> str:
        vehicle = "full" if self.vehicles == ["full"] else "quarter"
        out = [f"# {self.comment or self.description}", f"name: {self.stem}"]
        out.append(f"description: {json.dumps(self.description)}")
        out += [f"vehicle: {vehicle}", f"speed: {self.speed:g}            # m/s"]
        if self.duration is not None:
            out.append(f"duration: {self.duration:g}          # s")
        out.append(f"seed: {seed}               # the suite runs every seed of its set")
        out += ["road:", "  segments:"]
        out += [f"    - {s}" for s in self.segments]
        if self.manoeuvres:
            out.append("manoeuvres:")
            out += [f"  - {m}" for m in self.manoeuvres]
        if self.speed_profile:
            out.append("speed_profile:")
            out += [f"  - {{t: {t:g}, speed: {v:g}}}" for t, v in self.speed_profile]
        out.append(f"metrics: {{start: {self.metrics_start:g}}}")
        size = "null" if self.size is None else f'"{self.size}"'
        vehicles = ", ".join(self.vehicles)
        out.append(
            f"suite: {{family: {self.family}, vehicles: [{vehicles}], "
            f"case: {{kind: {self.kind}, speed: {self.speed:g}, size: {size}}}}}"
        )
        return "\n".join(out) + "\n"


BOTH = ["quarter", "full"]
FULL = ["full"]


def random_road(road_class: str, speed: float) -> Road:
    return Road(
        stem=f"random-{road_class}-{speed:g}",
        family="random",
        vehicles=BOTH,
        kind=f"iso8608-{road_class}",
        speed=speed,
        size=None,
        description=f"ISO 8608 class {road_class} (spectral, Eq 2.24) for {RANDOM_S:g} s at "
        f"{speed:g} m/s",
        segments=[f"{{kind: iso8608, class: {road_class}, duration: {RANDOM_S:g}}}"],
        metrics_start=RANDOM_METRICS_START,
    )


def _event(
    stem: str,
    kind: str,
    speed: float,
    size: str,
    event_m: float,
    segment: str,
    description: str,
    vehicles: list[str] = BOTH,
    family: str = "event",
) -> Road:
    """One event at t = LEAD_S on level road, SETTLE_S after it; ``segment`` gets ``at`` and
    ``length`` filled in."""
    at = LEAD_S * speed
    length = at + event_m + SETTLE_S * speed
    duration = length / speed
    seg = segment.replace("{at}", f"{at:g}").replace("{length}", f"{length:g}")
    return Road(stem, family, vehicles, kind, speed, size, description, [seg], duration)


def bump(height: float, length: float, speed: float, tracks: str = "both") -> Road:
    pothole = height < 0
    what = "pothole" if pothole else "bump"
    size = f"{abs(height):g}x{length:.1f}"
    side = "" if tracks == "both" else f"-{tracks}"
    stem = f"{what}{side}-{size}-{speed:g}"
    text = (
        f"cosine {what} (Eq 2.28{', negative' if pothole else ''}) {abs(height) * 100:g} cm "
        f"{'deep' if pothole else 'high'}, {length:g} m long at {speed:g} m/s, at t = "
        f"{LEAD_S:g} s, {'left track only' if tracks == 'left' else 'both tracks'}"
    )
    return _event(
        stem,
        what + side,
        speed,
        size,
        length,
        f"{{kind: bump, height: {height:g}, bump_length: {length:g}, at: {{at}}, "
        f"length: {{length}}, tracks: {tracks}}}",
        text,
        vehicles=BOTH if tracks == "both" else FULL,
        family="event" if tracks == "both" else "manoeuvre",
    )


def kerb(height: float, speed: float) -> Road:
    up = height > 0
    what = "kerb-up" if up else "kerb-down"
    size = f"{abs(height):.2f}"
    ramp = kerb_ramp(height)
    return _event(
        f"{what}-{size}-{speed:g}",
        what,
        speed,
        size,
        ramp,
        f"{{kind: step, height: {height:g}, ramp: {ramp:g}, at: {{at}}, length: {{length}}}}",
        f"kerb step {'up' if up else 'down'} {abs(height) * 100:g} cm at {speed:g} m/s, at t = "
        f"{LEAD_S:g} s, both tracks; half-cosine ramp {ramp:g} m = sqrt(2 R h - h^2), the rise "
        f"of the centre of a {WHEEL_RADIUS_M:g} m wheel",
    )


def washboard(which: str, freq: float, amplitude: float, speed: float) -> Road:
    size = f"{freq:g}Hz/{amplitude:.3f}"
    wash_s = 4.0
    lead = LEAD_S * speed
    return Road(
        stem=f"washboard-{which}-{freq:g}Hz-{speed:g}",
        family="event",
        vehicles=BOTH,
        kind=f"washboard-{which}",
        speed=speed,
        size=size,
        description=f"washboard near the {which} frequency: {amplitude * 1000:g} mm amplitude "
        f"at {freq:g} Hz (wavelength {speed / freq:.3g} m at {speed:g} m/s) for {wash_s:g} s",
        segments=[
            f"{{kind: flat, length: {lead:g}}}",
            f"{{kind: sine, amplitude: {amplitude:g}, frequency: {freq:g}, duration: {wash_s:g}}}",
            f"{{kind: flat, duration: {SETTLE_S:g}}}",
        ],
    )


def manoeuvre(kind: str, speed: float) -> Road:
    if kind == "brake-accel":
        m = (
            "{axis: longitudinal, shape: square, amplitude: 3.0, period: 5.0, rise_time: 0.3, "
            "start: 1.0}"
        )
        text = "braking and accelerating +-3 m/s^2 (5 s period, 0.3 s swing)"
    else:
        m = "{axis: lateral, shape: sine, amplitude: 4.0, period: 3.0, start: 1.0}"
        text = "slalom: lateral acceleration +-4 m/s^2, 3 s period"
    return Road(
        stem=f"{kind}-B-{speed:g}",
        family="manoeuvre",
        vehicles=FULL,
        kind=kind,
        speed=speed,
        size=None,
        description=f"{text} on an ISO 8608 class B road at {speed:g} m/s (the speed is held: "
        "the manoeuvre only pitches/rolls the body)",
        segments=[f"{{kind: iso8608, class: B, duration: {RANDOM_S:g}}}"],
        metrics_start=RANDOM_METRICS_START,
        manoeuvres=[m],
    )


def mixed(base: float, profile: list[tuple[float, float]], segments: list[str]) -> Road:
    """A long drive: ``profile`` (t [s], speed [m/s]) points, the road as ``segments``; the
    longitudinal acceleration of each speed change is a constant manoeuvre (it pitches)."""
    manoeuvres = []
    for (t0, v0), (t1, v1) in itertools.pairwise(profile):
        if v1 != v0:
            a = (v1 - v0) / (t1 - t0)
            manoeuvres.append(
                f"{{axis: longitudinal, shape: constant, amplitude: {a:.4g}, start: {t0:g}, "
                f"end: {t1:g}}}"
            )
    duration = profile[-1][0]
    speeds = sorted({v for _, v in profile})
    return Road(
        stem=f"mixed-{base:g}",
        family="mixed",
        vehicles=BOTH,
        kind="mixed",
        speed=base,
        size=None,
        description=f"a {duration:g} s mixed drive at {', '.join(f'{v:g}' for v in speeds)} m/s: "
        "ISO classes A-C, bumps and potholes, speed changes that pitch the body",
        segments=segments,
        duration=duration,
        metrics_start=RANDOM_METRICS_START,
        manoeuvres=manoeuvres,
        speed_profile=profile,
    )


def _travelled(profile: list[tuple[float, float]]) -> float:
    return sum(0.5 * (v0 + v1) * (t1 - t0) for (t0, v0), (t1, v1) in itertools.pairwise(profile))


def measured(set_name: str, speed: float, road_class: str, seed: int, fmt: str) -> Road:
    ext = "csv" if fmt == "csv" else "crg"
    name = f"{set_name}-measured-{road_class}.{ext}"
    return Road(
        stem=f"measured-{road_class}-{speed:g}",
        family="random",
        vehicles=BOTH,
        kind=f"measured-{road_class}",
        speed=speed,
        size=None,
        description=f"road read from roads/{name} ({'CSV' if fmt == 'csv' else 'OpenCRG KRBI'})"
        f": NOT measured, synthetic ISO 8608 class {road_class} tracks (seed {seed}); no real "
        "measured road is available to the project",
        segments=[
            f"{{kind: profile, file: ../roads/{name}, format: {fmt}, duration: {RANDOM_S:g}}}"
        ],
        metrics_start=RANDOM_METRICS_START,
        comment=f"The file-road path of the suite (issue 20): {fmt} written by bench/make_suite.py",
    )


def write_measured(
    root: Path, set_name: str, road_class: str, seed: int, fmt: str, length: float
) -> None:
    """Left/right tracks of an ISO 8608 ``road_class`` road as the suite's random roads make
    them (spectral, Eq 2.24, independent tracks from ``seed``), sampled every 5 cm."""
    dx = 0.05
    spec = {
        "speed": 10.0,
        "seed": seed,
        "road": {
            "dx": dx,
            "segments": [{"kind": "iso8608", "class": road_class, "length": length}],
        },
    }
    left_track, right_track = roads.scenario_tracks(parse_scenario(spec))
    left, right = left_track.heights, right_track.heights
    path = root / "roads" / f"{set_name}-measured-{road_class}.{'csv' if fmt == 'csv' else 'crg'}"
    path.parent.mkdir(parents=True, exist_ok=True)
    distance = np.arange(left.size) * dx
    if fmt == "csv":
        lines = ["distance_m,left_m,right_m"]
        lines += [
            f"{d:.2f},{zl:.6f},{zr:.6f}" for d, zl, zr in zip(distance, left, right, strict=True)
        ]
        path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    else:
        # long sections at the Table 4.1 car's wheel tracks and on the reference line (the mean)
        v = np.array([-0.79, 0.0, 0.79])
        z = np.column_stack([right, 0.5 * (left + right), left])
        write_opencrg(
            path,
            dx,
            v,
            z,
            "KRBI",
            comment=f"semiactive road suite, set {set_name}: SYNTHETIC, not measured.\n"
            f"ISO 8608 class {road_class} (thesis Eq 2.24, spectral), independent tracks from seed "
            f"{seed};\nreference line: the mean of the two. bench/make_suite.py",
        )


def tune_set() -> list[Road]:
    profile = [(0, 12), (15, 12), (20, 20), (35, 20), (40, 28), (50, 28), (55, 12), (62, 12)]
    segs = [
        "{kind: iso8608, class: B, length: 250}",
        "{kind: bump, height: 0.04, bump_length: 1.0, at: 10, length: 30}",
        "{kind: iso8608, class: C, length: 250}",
        "{kind: bump, height: -0.05, bump_length: 0.8, at: 10, length: 30}",
        "{kind: iso8608, class: A, length: 450}",
        "{kind: iso8608, class: B, length: 100}",
        "{kind: bump, height: 0.08, bump_length: 2.0, at: 10, length: 30}",
        "{kind: iso8608, class: B, length: 40}",
    ]
    assert _travelled([(float(t), float(v)) for t, v in profile]) < 1180.0
    return [
        random_road("A", 28),
        random_road("B", 20),
        random_road("C", 20),
        random_road("D", 12),
        random_road("E", 6),
        bump(0.04, 1.0, 20),
        bump(0.08, 2.0, 12),
        bump(0.12, 3.0, 6),
        bump(-0.03, 0.5, 28),
        bump(-0.05, 0.8, 20),
        bump(-0.08, 1.2, 12),
        kerb(0.08, 6),
        kerb(-0.08, 12),
        washboard("body", 1.3, 0.020, 20),
        washboard("wheel", 10.0, 0.005, 12),
        bump(0.08, 2.0, 20, tracks="left"),
        bump(-0.05, 0.8, 12, tracks="left"),
        manoeuvre("brake-accel", 12),
        manoeuvre("slalom", 20),
        mixed(20, [(float(t), float(v)) for t, v in profile], segs),
        measured("tune", 20, "C", 101, "csv"),
    ]


def check_set() -> list[Road]:
    profile = [(0, 15), (12, 15), (17, 25), (32, 25), (37, 35), (45, 35), (52, 10), (60, 10)]
    segs = [
        "{kind: iso8608, class: B, length: 280}",
        "{kind: bump, height: 0.03, bump_length: 0.8, at: 10, length: 30}",
        "{kind: iso8608, class: C, length: 300}",
        "{kind: bump, height: -0.025, bump_length: 0.4, at: 10, length: 30}",
        "{kind: iso8608, class: A, length: 450}",
        "{kind: iso8608, class: B, length: 200}",
        "{kind: bump, height: -0.04, bump_length: 0.6, at: 10, length: 30}",
        "{kind: iso8608, class: C, length: 60}",
    ]
    assert _travelled([(float(t), float(v)) for t, v in profile]) < 1380.0
    return [
        random_road("A", 35),
        random_road("A", 15),  # the thesis's class A at 15 m/s: an exam question now
        random_road("B", 25),
        random_road("C", 15),  # the thesis's class C at 15 m/s
        random_road("D", 10),
        random_road("E", 5),
        bump(0.03, 0.8, 25),
        bump(0.06, 1.5, 10),  # the thesis's bump (Fig 4.10)
        bump(0.10, 2.5, 5),
        bump(-0.025, 0.4, 35),
        bump(-0.04, 0.6, 15),
        bump(-0.07, 1.0, 8),
        kerb(0.10, 5),
        kerb(-0.12, 8),
        washboard("body", 1.1, 0.025, 15),
        washboard("wheel", 11.0, 0.004, 10),
        bump(0.06, 1.5, 15, tracks="left"),
        bump(-0.04, 0.6, 10, tracks="left"),
        manoeuvre("brake-accel", 10),
        manoeuvre("slalom", 15),
        mixed(15, [(float(t), float(v)) for t, v in profile], segs),
        measured("check", 25, "C", 201, "opencrg"),
    ]


SUITE_YAML = """\
# The road suite (docs/suite.md; issue 20 item 3). Each set is the directory of the same name:
# ordinary scenario files with a `suite:` block ({{family, vehicles, case: {{kind, speed, size}}}}).
# Parameters may be chosen on the tune set only; the check set reports how the choice falls.
# Written by bench/make_suite.py from the lists of docs/suite.md.
sets:
  tune:
    seeds: [{tune}]     # road and sensor noise
  check:
    seeds: [{check}]
"""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, default=ROOT)
    args = ap.parse_args(argv)
    root: Path = args.root
    for set_name, make in (("tune", tune_set), ("check", check_set)):
        d = root / set_name
        d.mkdir(parents=True, exist_ok=True)
        for old in d.glob("*.yaml"):
            old.unlink()
        for road in make():
            (d / f"{road.stem}.yaml").write_text(road.yaml(SEEDS[set_name][0]), encoding="utf-8")
    write_measured(root, "tune", "C", 101, "csv", 20.0 * 20 + 10.0)
    write_measured(root, "check", "C", 201, "opencrg", 20.0 * 25 + 10.0)
    (root / "suite.yaml").write_text(
        SUITE_YAML.format(
            tune=", ".join(map(str, SEEDS["tune"])), check=", ".join(map(str, SEEDS["check"]))
        ),
        encoding="utf-8",
    )
    print(f"wrote {root}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
