"""Calibration logs from the simulated car (hil_sim), and checks that they are what a real run
gives: the offline loop's sensor samples become frames with the firmware interface's encoder at
the DBC cycle times and are written with the daemon's McapRecorder (/can/rx).

Other calibration tests import :func:`write_sim_log` from here.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from semiactive.config import Config, builtin_config_path, load_config
from semiactive.firmware_interface.codec import FrameEncoder, load_database
from semiactive.firmware_interface.frames import (
    AmplifierStatus,
    ImuSample,
    TravelSample,
    WheelLoadSample,
)
from semiactive.hil_sim.scenario import Scenario, parse_scenario
from semiactive.hil_sim.simulate import SimResult, run_open_loop
from semiactive.recording import McapRecorder, read_frames

QUIET = 3.0
import os
ROAD = os.environ.get("ROAD", "iso8608")
"""Standing-still start of the simulated runs [s] (the plan's quiet start)."""


def sts_config() -> Config:
    return load_config(builtin_config_path())


def pitching_scenario(duration: float, seed: int = 3, quiet: float = QUIET) -> Scenario:
    """Harsh accelerating and braking on a smooth road (thesis 5.3), after a quiet start.

    Two square waves of different periods add up to pitching of varying harshness (soft to
    harsh, as the plan asks the driver), so the extrema spread over the velocity range. The
    car stands still during the quiet start (flat road, no manoeuvre): speed is constant in the
    model, so the road is flat for the first ``quiet`` seconds of travel.
    """
    speed = 10.0
    return parse_scenario(
        {
            "name": "calibration-pitching",
            "vehicle": "full",
            "speed": speed,
            "duration": duration,
            "seed": seed,
            "road": {
                "segments": [
                    {"kind": "flat", "length": speed * quiet},
                    {"kind": ROAD, "class": "A", "length": speed * duration + 20.0} if ROAD == "iso8608" else {"kind": "flat", "length": speed * duration + 20.0},
                ]
            },
            "manoeuvres": [
                {
                    "axis": "longitudinal",
                    "shape": "square",
                    "amplitude": 3.0,
                    "period": 2.0,
                    "rise_time": 0.12,
                    "start": quiet,
                },
                {
                    "axis": "longitudinal",
                    "shape": "square",
                    "amplitude": 1.5,
                    "period": 2.9,
                    "rise_time": 0.2,
                    "start": quiet,
                },
            ],
        }
    )


def _cycle_times(db: Any) -> dict[type, float]:
    names = {
        ImuSample: "IMU",
        TravelSample: "TRAVEL",
        WheelLoadSample: "WHEEL_LOAD",
        AmplifierStatus: "AMPLIFIER_STATUS",
    }
    return {t: float(db.spec_by_name(n).cycle_time) for t, n in names.items()}


def write_frames(result: SimResult, path: Path, db: Any | None = None) -> int:
    """Turn ``result.sensors`` into frames at the DBC cycle times and record them as MCAP.

    Each frame carries the latest sensor reading at its send time (sample and hold, as the
    sensor nodes do). Returns the number of frames written.
    """
    db = db or load_database()
    sensors = result.sensors
    assert sensors is not None
    enc = FrameEncoder(db)
    cycle = _cycle_times(db)
    streams = {
        ImuSample: ("imu", lambda v: ImuSample(float(v[0]), float(v[1]), float(v[2]))),
        TravelSample: ("travel", lambda v: TravelSample(tuple(float(x) for x in v))),
        WheelLoadSample: ("wheel_load", lambda v: WheelLoadSample(tuple(float(x) for x in v))),
        AmplifierStatus: ("current", lambda v: AmplifierStatus(tuple(float(x) for x in v))),
    }
    events: list[tuple[float, int, Any]] = []
    end = float(result.t[-1])
    for order, (kind, (name, make)) in enumerate(streams.items()):
        times, values = sensors.times[name], sensors.values[name]
        # a sensor node sends its cycle with the newest reading; 0.1 ms offsets keep the
        # frames of one millisecond in a realistic bus order
        send = np.arange(0.0, end, cycle[kind]) + 1e-4 * order
        idx = np.searchsorted(times, send + 1e-9, side="right") - 1
        for ts, k in zip(send.tolist(), idx.tolist(), strict=True):
            if k >= 0:
                events.append((ts, order, make(values[k])))
    events.sort(key=lambda e: (e[0], e[1]))
    rec = McapRecorder(path, {"source": "test_calibration_simlog"})
    try:
        for ts, _, sample in events:
            msg = enc.encode(sample, timestamp=ts)
            rec.message("rx", msg)
    finally:
        rec.close()
    return len(events)


def simulate_plan(
    schedule: Sequence[tuple[float, float]], seed: int = 3, quiet: float = QUIET
) -> SimResult:
    """The full car driving the plan: quiet start at the first current, then the steps."""
    steps = [(schedule[0][0], quiet), *schedule]
    duration = sum(d for _, d in steps)
    return run_open_loop(sts_config(), pitching_scenario(duration, seed, quiet), steps)


@lru_cache(maxsize=4)
def _cached_run(schedule: tuple[tuple[float, float], ...], seed: int) -> SimResult:
    return simulate_plan(schedule, seed)


def write_sim_log(
    path: Path, schedule: Sequence[tuple[float, float]], seed: int = 3
) -> tuple[Path, SimResult]:
    """A calibration MCAP of the simulated car executing ``schedule`` (cached per schedule)."""
    result = _cached_run(tuple((float(c), float(d)) for c, d in schedule), seed)
    write_frames(result, path)
    return path, result


SMALL_PLAN = ((0.0, 4.0), (2.1, 4.0))


def test_sim_log_has_every_stream_at_its_dbc_rate(tmp_path: Path) -> None:
    path, result = write_sim_log(tmp_path / "run.mcap", SMALL_PLAN)
    counts: dict[int, int] = {}
    for fr in read_frames(path):
        counts[fr.arbitration_id] = counts.get(fr.arbitration_id, 0) + 1
    db = load_database()
    duration = float(result.t[-1])
    for name in ("IMU", "TRAVEL", "WHEEL_LOAD", "AMPLIFIER_STATUS"):
        spec = db.spec_by_name(name)
        expected = duration / spec.cycle_time
        assert counts[spec.frame_id] == pytest.approx(expected, abs=2), name


def test_sim_log_currents_follow_the_schedule() -> None:
    result = _cached_run(SMALL_PLAN, 3)
    assert result.sensors is not None
    t = result.sensors.times["current"]
    cur = result.sensors.values["current"]
    late = (t > QUIET + 4.5) & (t < QUIET + 7.5)
    assert np.median(cur[late], axis=0) == pytest.approx([2.1] * 4, abs=0.02)
    early = t < QUIET + 3.5
    assert np.abs(np.median(cur[early], axis=0)).max() < 0.02
