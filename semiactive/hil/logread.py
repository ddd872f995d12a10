"""Reading a HIL run back from the daemon's MCAP log: metrics, mode transitions, rejections.

The metrics use only what the daemon's log holds, i.e. what went over the bus:

* comfort: the sprung acceleration the daemon used each cycle -- the IMU's heave acceleration
  on a quarter car (its IMU sits on the corner's sprung mass), the estimator's corner
  acceleration (Eq 5.1) on a full car;
* handling: the WHEEL_LOAD validation sensor (thesis section 5.2), total load minus the static
  load ``Fstat`` of the corner, held between its frames;
* travel: the TRAVEL frame the cycle used; current and alphas: the cycle record.

They are put into a :class:`~semiactive.hil_sim.simulate.SimResult` on the cycle grid
``t = k dt``, so the offline comparison's table, JSON and plots
(:mod:`semiactive.hil_sim.compare`) print HIL runs unchanged.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from semiactive.config import CORNERS, Config
from semiactive.firmware_interface.codec import Database, FrameReceiver
from semiactive.firmware_interface.frames import WheelLoadSample
from semiactive.hil_sim.scenario import Scenario
from semiactive.hil_sim.simulate import BODY_CHANNELS, CORNER_CHANNELS, SimResult, road_heights
from semiactive.recording import (
    TOPIC_CAN_RX,
    TOPIC_CYCLE,
    TOPIC_EVENTS,
    iter_mcap_json,
    read_status,
)

LIFT_OFF_LOAD = 25.0
"""A measured total wheel load below this [N] counts as the tire off the ground (the sensor's
noise is 10 N rms and it cannot read below 0)."""


@dataclass
class RunLogData:
    """The parts of a daemon log a HIL run needs, in log order."""

    cycles: list[dict[str, Any]] = field(default_factory=list)
    wheel_load: list[tuple[float, float, float, float] | None] = field(default_factory=list)
    """The latest WHEEL_LOAD reading at each cycle (None before the first)."""
    events: list[dict[str, Any]] = field(default_factory=list)
    rx_frames: list[tuple[float, int, bytes, bool, float | None]] = field(default_factory=list)
    """(timestamp, id, data, extended, t of the daemon's latest cycle) of every received frame
    (for the rejection replay)."""


def nonempty(files: Iterable[Path]) -> list[Path]:
    """The log files that hold anything: a daemon killed with SIGKILL before its first chunk
    was written leaves an empty file (what it had not written is lost with it)."""
    return [p for p in files if p.is_file() and p.stat().st_size > 0]


def read_run(files: Sequence[Path], db: Database, *, keep_frames: bool = False) -> RunLogData:
    """Cycles, events and the wheel loads of the log ``files`` (in the order given; empty
    files skipped, a file cut short by a killed writer read up to its last complete chunk)."""
    wl = db.spec_for(WheelLoadSample).compiled
    out = RunLogData()
    latest: tuple[float, float, float, float] | None = None
    for path in nonempty(files):
        topics = [TOPIC_CAN_RX, TOPIC_CYCLE, TOPIC_EVENTS]
        for topic, log_time, payload in iter_mcap_json(path, topics, allow_truncated=True):
            if topic == TOPIC_CAN_RX:
                frame_id = int(payload["id"])
                data = bytes.fromhex(str(payload["data"]))
                if keep_frames:
                    last_t = out.cycles[-1].get("t") if out.cycles else None
                    out.rx_frames.append(
                        (
                            float(payload["timestamp"]),
                            frame_id,
                            data,
                            bool(payload["extended"]),
                            float(last_t) if last_t is not None else None,
                        )
                    )
                if frame_id == wl.frame_id and len(data) == wl.dlc:
                    values = wl.unpack(data)
                    if values is not None:
                        latest = (
                            float(values[0]),
                            float(values[1]),
                            float(values[2]),
                            float(values[3]),
                        )
            elif topic == TOPIC_CYCLE:
                payload.setdefault("log_time_ns", log_time)
                out.cycles.append(payload)
                out.wheel_load.append(latest)
            else:
                payload.setdefault("log_time_ns", log_time)
                # decided in the cycle being computed, whose record is written after it
                payload.setdefault("cycle_index", len(out.cycles))
                out.events.append(payload)
    return out


def transitions(data: RunLogData, dt: float | None = None) -> list[dict[str, Any]]:
    """Mode transitions and corner events, with the index of the cycle that made them
    (``cycle_index``, counted in the log from its first cycle) and that cycle's time ``t`` on
    the daemon's clock (in lockstep the node's ``k * dt``; ``cycle_index * dt`` if the log
    ends first; None without ``dt``)."""
    out = []
    for e in data.events:
        if e.get("kind") in ("mode", "corner"):
            idx = int(e.get("cycle_index", 0))
            t: float | None = None
            if idx < len(data.cycles) and data.cycles[idx].get("t") is not None:
                t = float(data.cycles[idx]["t"])
            elif dt is not None:
                t = idx * dt
            out.append(
                {
                    "cycle_index": idx,
                    "t": t,
                    "old": e.get("old"),
                    "new": e.get("new"),
                    "corner": e.get("corner"),
                    "reason": e.get("reason"),
                    "message": e.get("message"),
                    "log_time_ns": e.get("log_time_ns"),
                }
            )
    return out


def modes_per_cycle(data: RunLogData) -> list[str]:
    return [str(c.get("mode")) for c in data.cycles]


def replay_rejections(
    data: RunLogData, db: Database, cfg: Config, *, lockstep: bool
) -> dict[str, int]:
    """Rejections by ``MESSAGE:reason`` of the logged received frames, re-checked by a fresh
    receive path with the run's safety settings (where the daemon's own counters are not
    reachable: another process).

    The clock is the daemon's: in lockstep the time of its latest cycle (``k * dt``, what its
    receiver was given), else the frames' bus timestamps.
    """
    import can

    rx = FrameReceiver(db, cfg.safety)
    for ts, frame_id, payload, ext, cycle_t in data.rx_frames:
        msg = can.Message(
            timestamp=ts, arbitration_id=frame_id, data=payload, is_extended_id=ext, check=False
        )
        now = (cycle_t or 0.0) if lockstep else ts
        rx.receive(msg, now)
    counts: Counter[str] = Counter()
    for (name, reason), n in rx.rejections.items():
        counts[f"{name}:{reason.value}"] += n
    return dict(counts)


def rejections_from_status(files: Iterable[Path]) -> dict[str, int] | None:
    """The daemon's own rejection counters (``{"MESSAGE:reason": n}``): the ``rejections``
    field of the run's last ``/status`` record (counters since the daemon started; the daemon
    writes a last record at shutdown), or None if the log has no such record (an old log)."""
    out: dict[str, int] | None = None
    for path in nonempty(files):
        for payload in read_status(path, allow_truncated=True):
            counts = payload.get("rejections")
            if isinstance(counts, dict):
                out = {str(k): int(v) for k, v in counts.items()}
    return out


def _num(x: Any) -> float:
    return float(x) if x is not None else math.nan


def controlled_cycles(data: RunLogData) -> list[int]:
    """Indices of cycles after the first one that had an IMU reading (the run's t = 0)."""
    for i, c in enumerate(data.cycles):
        if c.get("heave_accel") is not None:
            return list(range(i, len(data.cycles)))
    return []


def _cycle_indices(
    data: RunLogData, cfg: Config, scenario: Scenario, align_to_first_imu: bool
) -> list[int]:
    """The cycles that stand for the scenario's ``t = 0, dt, ...`` (at most its duration)."""
    dt = 1.0 / cfg.controller.rate_hz
    idx = controlled_cycles(data) if align_to_first_imu else list(range(len(data.cycles)))
    return idx[: max(1, round(scenario.total_duration / dt))]


COVERAGE_SLACK_S = 0.05
"""How much of a scenario a log may miss at its end and still count as covering it [s]: a
real-time run's first IMU frame and its stop are a few cycles apart from the node's."""


def covered_seconds(
    data: RunLogData, cfg: Config, scenario: Scenario, *, align_to_first_imu: bool = False
) -> float:
    """Scenario time the log's control cycles cover [s] (issue 25 item 7: a log cut short by a
    full disk covered 15.2 of 20 s and its figures were printed as the run's)."""
    dt = 1.0 / cfg.controller.rate_hz
    idx = controlled_cycles(data) if align_to_first_imu else list(range(len(data.cycles)))
    if not idx:
        return 0.0
    # by the cycles' own times: a real-time run that missed deadlines ran fewer cycles than
    # its duration has periods, and still covers it
    first, last = data.cycles[idx[0]].get("t"), data.cycles[idx[-1]].get("t")
    if first is None or last is None:
        return min(len(idx) * dt, scenario.total_duration)
    return min(float(last) - float(first) + dt, scenario.total_duration)


def covers(seconds: float, scenario: Scenario) -> bool:
    """Whether ``seconds`` of log cover the scenario (within :data:`COVERAGE_SLACK_S`)."""
    return seconds >= scenario.total_duration - COVERAGE_SLACK_S


def sim_result(
    data: RunLogData,
    cfg: Config,
    scenario: Scenario,
    controller: str,
    *,
    corner: str = "fl",
    align_to_first_imu: bool = False,
) -> SimResult:
    """The run as a :class:`SimResult` on the cycle grid (see the module docstring).

    Lockstep logs have one cycle per node period from ``t = 0``; real-time logs start before
    the node, so ``align_to_first_imu`` drops the cycles before the first IMU reading.
    """
    dt = 1.0 / cfg.controller.rate_hz
    idx = _cycle_indices(data, cfg, scenario, align_to_first_imu)
    n = len(idx)
    if n == 0:
        raise ValueError("the daemon log has no control cycles")
    kind = scenario.vehicle
    corners: tuple[str, ...] = (corner,) if kind == "quarter" else CORNERS
    nc = len(corners)
    cols = [CORNERS.index(c) for c in corners]
    fstat = np.array([cfg.vehicle.corner(c).static_tire_force for c in corners])
    ch = {name: np.full((n, nc), math.nan) for name in CORNER_CHANNELS}
    body = {name: np.full(n, math.nan) for name in BODY_CHANNELS}
    for row, i in enumerate(idx):
        rec = data.cycles[i]
        heave = _num(rec.get("heave_accel"))
        body["heave_accel"][row] = heave
        body["roll_rate"][row] = _num(rec.get("roll_rate"))
        body["pitch_rate"][row] = _num(rec.get("pitch_rate"))
        est = rec.get("sprung_accel")
        travel = rec.get("travel_in") or [math.nan] * 4
        current = rec.get("current") or [math.nan] * 4
        load = data.wheel_load[i]
        for j, col in enumerate(cols):
            acc = heave if kind == "quarter" or not est else _num(est[col])
            ch["sprung_accel"][row, j] = acc
            ch["travel"][row, j] = _num(travel[col])
            ch["current_command"][row, j] = _num(current[col])
            if load is not None:
                ch["tire_force"][row, j] = load[col] - fstat[j]
                ch["in_contact"][row, j] = 1.0 if load[col] > LIFT_OFF_LOAD else 0.0
            for name in ("alpha", "alpha_f", "alpha_s", "force_demand"):
                values = rec.get(name)
                ch[name][row, j] = _num(values[col]) if values else math.nan
            est_ft = rec.get("tire_force")
            ch["tire_force_estimate"][row, j] = _num(est_ft[col]) if est_ft else math.nan
    # before the first IMU/WHEEL_LOAD reading nothing is known: the car is at rest
    for name in ("sprung_accel", "tire_force", "travel"):
        a = ch[name]
        a[np.isnan(a)] = 0.0
    ch["in_contact"][np.isnan(ch["in_contact"])] = 1.0
    body["heave_accel"][np.isnan(body["heave_accel"])] = 0.0
    t = np.arange(n, dtype=np.float64) * dt
    ch["road"] = road_heights(cfg, corners, scenario, t)
    return SimResult(
        vehicle=kind,
        controller=controller,
        scenario=scenario.name,
        dt=dt,
        t=t,
        corners=corners,
        static_tire_force=fstat,
        channels={**ch, **body},
        window=scenario.metrics_window(),
    )
