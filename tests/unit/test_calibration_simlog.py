"""Calibration logs from the simulated car (hil_sim), and checks that they are what a real run
gives: the offline loop's sensor samples become frames with the firmware interface's encoder at
the DBC cycle times and are written with the daemon's McapRecorder (/can/rx).

Other calibration tests import :func:`write_sim_log` and :func:`run_cli` from here.
"""

from __future__ import annotations

import contextlib
import io
from collections.abc import Sequence
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from semiactive.cli import main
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
"""Standing-still start of the simulated runs [s] (the plan's quiet start)."""


def sts_config() -> Config:
    return load_config(builtin_config_path())


HARSHNESS = (0.6, 1.5, 2.6, 3.8, 5.2)
"""Peak longitudinal accelerations [m/s^2] the simulated driver cycles through, one 2 s
accelerate-brake cycle each (soft to harsh, as the plan asks)."""


def pitching_scenario(
    duration: float,
    seed: int = 3,
    quiet: float = QUIET,
    road_class: str | None = None,
    harshness: Sequence[float] = HARSHNESS,
) -> Scenario:
    """Harsh accelerating and braking in a straight line (thesis 5.3) after a quiet start.

    Square-wave accelerate/brake cycles of 2 s whose amplitude steps through ``harshness``, so
    the velocity extrema spread from small to large speeds. The road is smooth and level (the
    plan's test track) unless ``road_class`` names an ISO 8608 class. During the quiet start
    there is no manoeuvre and the road is flat (the model's speed is constant, so "standing
    still" is a flat stretch).
    """
    speed = 10.0
    period = 2.0
    rest = (
        {"kind": "iso8608", "class": road_class, "length": speed * duration + 20.0}
        if road_class
        else {"kind": "flat", "length": speed * duration + 20.0}
    )
    n = int(np.ceil((duration - quiet) / period))
    manoeuvres = [
        {
            "axis": "longitudinal",
            "shape": "square",
            "amplitude": harshness[k % len(harshness)],
            "period": period,
            "rise_time": 0.12,
            "start": quiet + k * period,
            "end": quiet + (k + 1) * period,
        }
        for k in range(n)
    ]
    return parse_scenario(
        {
            "name": "calibration-pitching",
            "vehicle": "full",
            "speed": speed,
            "duration": duration,
            "seed": seed,
            "road": {"segments": [{"kind": "flat", "length": speed * quiet}, rest]},
            "manoeuvres": manoeuvres,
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
    schedule: Sequence[tuple[float, float]],
    seed: int = 3,
    quiet: float = QUIET,
    road_class: str | None = None,
) -> SimResult:
    """The full car driving the plan: quiet start at the first current, then the steps."""
    steps = [(schedule[0][0], quiet), *schedule]
    duration = sum(d for _, d in steps)
    scenario = pitching_scenario(duration, seed, quiet, road_class)
    return run_open_loop(sts_config(), scenario, steps)


@lru_cache(maxsize=4)
def _cached_run(
    schedule: tuple[tuple[float, float], ...], seed: int, road_class: str | None
) -> SimResult:
    return simulate_plan(schedule, seed, road_class=road_class)


def write_sim_log(
    path: Path,
    schedule: Sequence[tuple[float, float]],
    seed: int = 3,
    road_class: str | None = None,
) -> tuple[Path, SimResult]:
    """A calibration MCAP of the simulated car executing ``schedule`` (cached per schedule)."""
    result = _cached_run(tuple((float(c), float(d)) for c, d in schedule), seed, road_class)
    write_frames(result, path)
    return path, result


def run_cli(args: list[str]) -> tuple[int, str, str]:
    """``semiactive ARGS`` in process: (exit code, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(args)
    return rc, out.getvalue(), err.getvalue()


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
    result = _cached_run(SMALL_PLAN, 3, None)
    assert result.sensors is not None
    t = result.sensors.times["current"]
    cur = result.sensors.values["current"]
    late = (t > QUIET + 4.5) & (t < QUIET + 7.5)
    assert np.median(cur[late], axis=0) == pytest.approx([2.1] * 4, abs=0.02)
    early = t < QUIET + 3.5
    assert np.abs(np.median(cur[early], axis=0)).max() < 0.02
