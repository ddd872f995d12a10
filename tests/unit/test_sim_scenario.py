"""Scenario files: the shipped ones load; every bad input gets a clear, located error."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from semiactive.errors import UserError
from semiactive.hil_sim.scenario import (
    ScenarioError,
    load_scenario,
    parse_scenario,
    scenario_names,
)

GOOD = {
    "speed": 10.0,
    "road": {"segments": [{"kind": "flat", "length": 20.0}]},
}


def test_shipped_scenarios_match_the_thesis() -> None:
    assert {"rough", "bump", "pitching"} <= set(scenario_names())
    rough = load_scenario("rough")
    assert rough.speed == 15.0 and rough.total_duration == pytest.approx(40.0)
    assert [s.road_class for s in rough.road.segments] == ["A", "C"]  # type: ignore[union-attr]
    assert rough.segment_lengths() == [300.0, 300.0]
    bump = load_scenario("bump")
    seg = bump.road.segments[0]
    assert (bump.speed, seg.height, seg.bump_length, seg.at) == (10.0, 0.06, 1.5, 5.0)  # type: ignore[union-attr]
    pitching = load_scenario("pitching")
    t = np.arange(0, 5, 0.001)
    ax, ay = pitching.acceleration_inputs(t)
    assert ax.max() == pytest.approx(4.0) and ax.min() == pytest.approx(-4.0)
    assert not ay.any()
    assert not ax[t < 1.0].any()  # starts at t = 1 s


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"speed": -1}, "speed: Input should be greater than 0"),
        ({"speed": None}, "speed: Input should be a valid number"),
        ({"colour": "red"}, "colour: unknown key"),
        ({"road": {"segments": []}}, "road.segments: List should have at least 1 item"),
        ({"road": {"segments": [{"kind": "flat"}]}}, "give exactly one of length [m] or duration"),
        (
            {"road": {"segments": [{"kind": "iso8608", "class": "Q", "length": 5}]}},
            "unknown road class 'Q'",
        ),
        ({"road": {"segments": [{"kind": "gravel", "length": 5}]}}, "road.segments.0"),
        (
            {"road": {"segments": [{"kind": "bump", "length": 2.0, "at": 1.0}]}},
            "does not fit the 2 m segment",
        ),
        (
            {"road": {"segments": [{"kind": "step", "height": 0.0, "length": 5}]}},
            "a step needs a non-zero height",
        ),
        (
            {"road": {"segments": [{"kind": "step", "height": 0.1, "at": 4.95, "length": 5}]}},
            "step ramp from 4.95 m to 5.05 m does not fit the 5 m segment",
        ),
        (
            {"road": {"segments": [{"kind": "sine", "amplitude": 0.01, "length": 5}]}},
            "give exactly one of wavelength [m] or frequency [Hz]",
        ),
        (
            {
                "road": {
                    "segments": [
                        {
                            "kind": "sine",
                            "amplitude": 0.01,
                            "wavelength": 1,
                            "frequency": 2,
                            "length": 5,
                        }
                    ]
                }
            },
            "give exactly one of wavelength [m] or frequency [Hz]",
        ),
        (
            {
                "road": {
                    "segments": [
                        {"kind": "sine", "amplitude": 0.01, "wavelength": 1, "at": 5, "length": 5}
                    ]
                }
            },
            "washboard start 5 m is not inside the 5 m segment",
        ),
        (
            {
                "road": {
                    "segments": [{"kind": "sine", "amplitude": -0.01, "wavelength": 1, "length": 5}]
                }
            },
            "amplitude: Input should be greater than 0",
        ),
        (
            {
                "road": {
                    "segments": [
                        {
                            "kind": "profile",
                            "file": "r.csv",
                            "format": "csv",
                            "length": 1,
                            "duration": 1,
                        }
                    ]
                }
            },
            "give at most one of length [m] or duration [s]",
        ),
        (
            {
                "suite": {
                    "family": "event",
                    "vehicles": ["quarter"],
                    "case": {"kind": "bump", "speed": 10},
                }
            },
            "vehicles must be [quarter, full] or [full]",
        ),
        (
            {
                "suite": {
                    "family": "manoeuvre",
                    "vehicles": ["quarter", "full"],
                    "case": {"kind": "slalom", "speed": 10},
                }
            },
            "a manoeuvre (pitch/roll, one-sided) is for the full car: [full]",
        ),
        (
            {
                "suite": {
                    "family": "bumpy",
                    "vehicles": ["full"],
                    "case": {"kind": "x", "speed": 10},
                }
            },
            "suite.family: Input should be 'random', 'event', 'manoeuvre' or 'mixed'",
        ),
        (
            {
                "suite": {
                    "family": "event",
                    "vehicles": ["full"],
                    "case": {"kind": "x", "speed": 10, "colour": 1},
                }
            },
            "suite.case.colour: unknown key",
        ),
        ({"metrics": {"start": 5.0}}, "metrics.end must be after metrics.start"),
        ({"metrics": {"end": 99.0}}, "after the end of the run"),
        (
            {"manoeuvres": [{"axis": "longitudinal", "amplitude": 1, "start": 3, "end": 2}]},
            "end must be after start",
        ),
    ],
)
def test_bad_scenarios_name_the_source_and_the_key(change: dict, message: str) -> None:
    data = {**GOOD, **change}
    if change.get("speed", 0) is None:
        data.pop("speed")
        message = "speed: required key missing"
    with pytest.raises(ScenarioError) as err:
        parse_scenario(data, source="my.yaml")
    text = str(err.value)
    assert text.startswith("my.yaml: ")
    assert message in text, text
    assert isinstance(err.value, UserError)


def test_file_errors(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match=r"unknown scenario 'nope'.*bump"):
        load_scenario("nope")
    with pytest.raises(ScenarioError, match="file not found"):
        load_scenario(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("speed: [1,\n", encoding="utf-8")
    with pytest.raises(ScenarioError, match="invalid YAML at line"):
        load_scenario(bad)
    lst = tmp_path / "list.yaml"
    lst.write_text("- 1\n- 2\n", encoding="utf-8")
    with pytest.raises(ScenarioError, match="expected a mapping"):
        load_scenario(lst)


def test_duration_defaults_to_the_road_and_distance_follows_the_speed() -> None:
    sc = parse_scenario({**GOOD, "road": {"segments": [{"kind": "flat", "duration": 3.0}]}})
    assert sc.total_duration == pytest.approx(3.0)
    assert sc.road_length == pytest.approx(30.0)
    t = np.array([0.0, 1.0, 2.5])
    np.testing.assert_allclose(sc.distance_at(t), [0.0, 10.0, 25.0])
