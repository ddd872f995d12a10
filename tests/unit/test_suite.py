"""The road suite (docs/suite.md): every road loads and drives; the tune and check sets obey the
split rule (no shared case, seed, speed or size; every road type in both)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from semiactive.config import load_config
from semiactive.hil_sim.roads import scenario_tracks
from semiactive.hil_sim.scenario import MetricsWindow, ScenarioError, load_scenario
from semiactive.hil_sim.simulate import simulate
from semiactive.hil_sim.suite import FAMILIES, SETS, SUITE_DIR, load_suite, suite_cases

ROOT = Path(__file__).resolve().parents[2]
CFG = load_config(ROOT / "config" / "sts.yaml")

# docs/suite.md, "The split rule" (the lists a set's parameters are drawn from)
RULE = {
    "tune": {
        "seeds": set(range(101, 107)),
        "speeds": {6.0, 12.0, 20.0, 28.0},
        "bump": {"0.04x1.0", "0.08x2.0", "0.12x3.0"},
        "pothole": {"0.03x0.5", "0.05x0.8", "0.08x1.2"},
        "kerb": {"0.08"},
        "washboard": {"1.3Hz/0.020", "10Hz/0.005"},
    },
    "check": {
        "seeds": set(range(201, 207)),
        "speeds": {5.0, 8.0, 10.0, 15.0, 25.0, 35.0},
        "bump": {"0.03x0.8", "0.06x1.5", "0.1x2.5"},
        "pothole": {"0.025x0.4", "0.04x0.6", "0.07x1.0"},
        "kerb": {"0.10", "0.12"},
        "washboard": {"1.1Hz/0.025", "11Hz/0.004"},
    },
}
# docs/suite.md, "Road types": (family, case kinds, vehicles) every set has one of
ROAD_TYPES = [
    *[("random", f"iso8608-{c}", ("quarter", "full")) for c in "ABCDE"],
    ("event", "bump", ("quarter", "full")),
    ("event", "pothole", ("quarter", "full")),
    ("event", "kerb-up", ("quarter", "full")),
    ("event", "kerb-down", ("quarter", "full")),
    ("event", "washboard-body", ("quarter", "full")),
    ("event", "washboard-wheel", ("quarter", "full")),
    ("manoeuvre", "bump-left", ("full",)),
    ("manoeuvre", "pothole-left", ("full",)),
    ("manoeuvre", "brake-accel", ("full",)),
    ("manoeuvre", "slalom", ("full",)),
    ("mixed", "mixed", ("quarter", "full")),
]


@pytest.fixture(scope="module")
def suite() -> dict[str, object]:
    return {name: load_suite(name) for name in SETS}


def test_sets_load_with_their_seeds(suite: dict) -> None:
    total = 0
    for name in SETS:
        s = suite[name]
        assert s.name == name and set(s.seeds) == RULE[name]["seeds"]
        assert len(s.roads) >= 19
        total += len(s.roads)
        for road in s.roads:
            assert road.set == name and road.name.startswith(f"{name}/")
            assert road.path.is_absolute() and road.path.is_file()
            assert road.family in FAMILIES
            assert road.vehicles in (("quarter", "full"), ("full",))
        assert len({r.name for r in s.roads}) == len(s.roads)
    assert total >= 24


def test_every_road_type_in_both_sets_with_its_vehicles(suite: dict) -> None:
    for name in SETS:
        have = {(r.family, r.case[0], r.vehicles) for r in suite[name].roads}
        for family, kind, vehicles in ROAD_TYPES:
            assert (family, kind, vehicles) in have, (name, kind)
        # three bump sizes and three pothole sizes at three speeds
        for kind in ("bump", "pothole"):
            cases = [r.case for r in suite[name].roads if r.case[0] == kind]
            assert len({c[2] for c in cases}) == 3 and len({c[1] for c in cases}) == 3
        # at least one road read from a file (a profile segment)
        assert any(r.case[0].startswith("measured") for r in suite[name].roads)


def test_tune_and_check_share_no_case_seed_speed_or_size(suite: dict) -> None:
    tune, check = suite["tune"], suite["check"]
    assert not suite_cases(tune) & suite_cases(check)
    assert not set(tune.seeds) & set(check.seeds)
    speeds = {n: {r.case[1] for r in suite[n].roads} for n in SETS}
    sizes = {n: {r.case[2] for r in suite[n].roads} - {None} for n in SETS}
    assert not speeds["tune"] & speeds["check"]
    assert not sizes["tune"] & sizes["check"]
    assert len(suite_cases(tune)) == len(tune.roads) * len(tune.seeds)


def test_parameters_come_from_the_lists_of_the_rule(suite: dict) -> None:
    for name in SETS:
        rule = RULE[name]
        for road in suite[name].roads:
            kind, speed, size = road.case
            assert speed in rule["speeds"], road.name
            sc = load_scenario(road.path)
            for p in sc.speed_profile:
                assert p.speed in rule["speeds"], road.name
            group = kind.split("-")[0]
            if group in ("bump", "pothole", "kerb", "washboard"):
                assert size in rule[group], (road.name, size)
            else:
                assert size is None, road.name


@pytest.mark.parametrize("name", SETS)
def test_every_road_builds_and_drives_a_short_prefix(suite: dict, name: str) -> None:
    for road in suite[name].roads:
        sc = load_scenario(road.path)
        left, right = scenario_tracks(sc)
        assert np.isfinite(left.heights).all() and np.isfinite(right.heights).all()
        # the road covers the drive (to within the rounding of a duration in the file)
        assert left.length >= sc.distance_at(np.array([sc.total_duration]))[0] - sc.road.dx
        short = sc.model_copy(update={"duration": 0.2, "metrics": MetricsWindow(start=0.0)})
        for vehicle in road.vehicles:
            res = simulate(CFG, short, vehicle)  # type: ignore[arg-type]
            assert np.isfinite(res.channels["sprung_accel"]).all(), (road.name, vehicle)


def test_bad_suites(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="unknown suite set 'exam'"):
        load_suite("exam")
    with pytest.raises(ScenarioError, match="suite file not found"):
        load_suite("tune", tmp_path)
    root = tmp_path / "suite"
    shutil.copytree(SUITE_DIR, root)
    (root / "suite.yaml").write_text("sets:\n  tune: {seeds: [1, 1]}\n  check: {seeds: [2]}\n")
    with pytest.raises(ScenarioError, match=r"sets.tune.seeds: seeds must be unique"):
        load_suite("tune", root)
    (root / "suite.yaml").write_text("sets:\n  tune: {seeds: [1]}\n  exam: {seeds: [2]}\n")
    with pytest.raises(ScenarioError, match="unknown set 'exam'"):
        load_suite("tune", root)
    (root / "suite.yaml").write_text("sets:\n  tune: {seeds: [1]}\n")
    with pytest.raises(ScenarioError, match=r"sets.check: required key missing"):
        load_suite("check", root)
    (root / "suite.yaml").write_text("sets:\n  tune: {seeds: [1]}\n  check: {seeds: [2]}\n")
    assert load_suite("tune", root).seeds == (1,)
    bump = root / "tune" / "bump-0.04x1.0-20.yaml"
    text = bump.read_text()
    bump.write_text(text.replace("case: {kind: bump, speed: 20", "case: {kind: bump, speed: 12"))
    with pytest.raises(ScenarioError, match=r"suite.case.speed 12 m/s is not the scenario.s speed"):
        load_suite("tune", root)
    bump.write_text(
        text.replace("vehicle: quarter", "vehicle: full").replace("[quarter, full]", "[full]")
    )
    load_suite("tune", root)  # a full-car-only event is allowed
    bump.write_text(text.replace("[quarter, full]", "[full]"))
    with pytest.raises(ScenarioError, match=r"vehicle .quarter. is not one of suite.vehicles"):
        load_suite("tune", root)
    bump.write_text("\n".join(line for line in text.splitlines() if not line.startswith("suite:")))
    with pytest.raises(ScenarioError, match="suite: required key missing"):
        load_suite("tune", root)
    bump.unlink()
    for f in (root / "tune").glob("*.yaml"):
        f.unlink()
    with pytest.raises(ScenarioError, match="no scenario files"):
        load_suite("tune", root)


def test_the_committed_suite_is_what_its_generator_writes(tmp_path: Path) -> None:
    """bench/make_suite.py and scenarios/suite/ agree (a rule change is made in the script and
    the files rewritten, never one without the other)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    res = subprocess.run(
        [sys.executable, str(ROOT / "bench" / "make_suite.py"), "--root", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
        env=env,
    )
    assert res.returncode == 0, res.stderr
    written = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*") if p.is_file())
    shipped = sorted(p.relative_to(SUITE_DIR) for p in SUITE_DIR.rglob("*") if p.is_file())
    assert written == shipped
    for rel in written:
        assert (tmp_path / rel).read_bytes() == (SUITE_DIR / rel).read_bytes(), rel
