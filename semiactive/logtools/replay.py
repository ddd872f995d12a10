"""``semiactive replay``: the daemon's own cycle code against a recorded drive (process replay).

The received frames of a recording are fed, in their recorded order, to a
:class:`~semiactive.daemon.daemon.Daemon` that has no bus, no loop and no clock of its own
(:meth:`~semiactive.daemon.daemon.Daemon.start_offline`): each frame goes down the receive path
(:meth:`~semiactive.daemon.daemon.Daemon.feed`) and each cycle runs the same read -> update ->
write code as on the vehicle. Time comes from the log:

* ``trigger: sync`` (lockstep HIL): the SYNC frames in the log trigger the cycles and set the
  daemon's clock (``cycle * dt``), exactly as live. With the recording's own config, map and DBC
  (stored in its metadata by the daemon, :func:`~semiactive.daemon.daemon.recorded_inputs`) the
  replayed commands are bit-identical to the recorded ones.
* ``trigger: timer|imu``: the frames and cycles go in the log's own order (both are queued
  to the log on the daemon's loop, a frame as it is received, a cycle's record when it ends),
  each recorded cycle runs at its recorded time ``t`` with its recorded lateness and missed
  count. A frame's receive time on the daemon's clock was not recorded: it is estimated from
  the frame's log time (wall clock at receipt) against the cycle before it, so a frame right at
  a validity limit (a stale timeout) may be judged differently; such differences are reported.

The replay is open loop: the vehicle does not answer the replayed commands (the sensors are the
recorded ones). So with another config the report gives where and how much the commands change,
the damper force the replay config's map gives for both currents at the recorded rattle
velocity, and from that force change a first-order estimate of the comfort change
(``sprung_accel + dF/ms``); the tire-force estimate (Eq 4.4) is recomputed by the replay's
estimator, which the commands do not change within a cycle. For the closed-loop effect run the
controller against the simulated vehicle (``semiactive sim compare``, ``semiactive hil run``).
"""

from __future__ import annotations

import json
import math
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import can
import numpy as np

from semiactive.atomic import save_figure, write_text_atomic
from semiactive.config import CORNERS, Config, ConfigError, load_config, parse_config
from semiactive.daemon.daemon import Daemon
from semiactive.daemon.logwriter import RunLog
from semiactive.errors import UserError
from semiactive.recording import (
    TOPIC_CAN_RX,
    TOPIC_CYCLE,
    CycleRecord,
    RecordedFrame,
    RecordingError,
    inspect,
    iter_mcap_json,
    read_cycles,
    read_events,
    read_frames,
    read_metadata,
)

COMPARED_FLOAT32 = (
    "sprung_accel",
    "rattle_velocity",
    "tire_force",
    "alpha",
    "force_demand",
)
"""Estimator/adaptation outputs also compared (at float32, the precision the log keeps them
at); a difference here without a command difference is reported but is not a command change."""

_WHERE_LIMIT = 20
"""How many of the largest differing stretches the report lists."""


class ReplayError(UserError):
    """A recording cannot be replayed (no config in it, a config that does not fit, ...)."""


# ---- set-up ---------------------------------------------------------------------------------


def recording_config(path: Path, meta: Mapping[str, str], workdir: Path) -> Config:
    """The config the recording was made with, its map and DBC rebuilt from the metadata as
    files in ``workdir`` (read by the daemon's own loaders)."""
    text = meta.get("config_json", "")
    if not text:
        raise ReplayError(
            f"{path}: the recording holds no config (recorded by a daemon before "
            "semiactive replay existed): give the one it ran with, --config FILE"
        )
    try:
        data = json.loads(text)
        cfg = parse_config(data, source=f"<recorded in {path.name}>")
    except RecursionError:  # issue 25 item 6: a config_json nested 5000 deep
        raise ReplayError(f"{path}: the recorded config is nested too deep to be one") from None
    except ValueError:
        raise ReplayError(f"{path}: the recorded config is not valid JSON") from None
    vehicle_updates: dict[str, Any] = {}
    updates: dict[str, Any] = {}
    if meta.get("damper_map_text"):
        map_file = workdir / "damper_map.yaml"
        write_text_atomic(map_file, meta["damper_map_text"])
        vehicle_updates["damper_map"] = str(map_file)
    if meta.get("dbc_text"):
        dbc_file = workdir / "matrix.dbc"
        write_text_atomic(dbc_file, meta["dbc_text"])
        updates["dbc"] = str(dbc_file)
    if vehicle_updates:
        updates["vehicle"] = cfg.vehicle.model_copy(update=vehicle_updates)
    return cfg.model_copy(update=updates)


def replay_config(
    path: Path, meta: Mapping[str, str], config_file: str | None, workdir: Path
) -> Config:
    """The config to replay with: the recording's own, or ``config_file`` run the way the
    recording ran (its trigger; the rate must be the recording's)."""
    if config_file is None:
        return recording_config(path, meta, workdir)
    cfg = load_config(config_file)
    rate = meta.get("rate_hz")
    if rate is not None:
        try:
            recorded_rate = float(rate)
        except ValueError:
            raise ReplayError(f"{path}: recorded rate_hz {rate!r} is not a number") from None
        if not math.isclose(cfg.controller.rate_hz, recorded_rate, rel_tol=1e-12):
            raise ConfigError(
                f"{config_file}: controller.rate_hz {cfg.controller.rate_hz:g} is not the "
                f"recording's {recorded_rate:g} Hz: a replay keeps the recorded cycle timing"
            )
    trigger = meta.get("trigger", cfg.controller.trigger)
    if trigger not in ("timer", "imu", "sync"):
        raise ReplayError(f"{path}: recorded trigger {trigger!r} is not timer, imu or sync")
    ctl = cfg.controller.model_copy(update={"trigger": trigger})
    return cfg.model_copy(update={"controller": ctl})


class _CaptureBus(can.BusABC):
    """What the replayed daemon sends goes into the sink (nothing goes anywhere)."""

    def __init__(self) -> None:
        super().__init__(channel="replay")
        self.channel_info = "replay"

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        pass  # the daemon's on_sent hook records it (RunLog.frame "tx")

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return None, False


class _Sink(RunLog):
    """Takes the replayed daemon's log records in memory instead of queueing them to a file."""

    def __init__(self, cfg: Config) -> None:
        super().__init__(cfg.logging, {})
        self.cycles: list[dict[str, Any]] = []
        self.tx: list[can.Message] = []
        self.events: list[dict[str, Any]] = []

    def frame(self, direction: str, msg: Any, log_time_ns: int | None = None) -> None:
        if direction == "tx":
            self.tx.append(msg)

    def cycle(self, record: CycleRecord | Mapping[str, Any], log_time_ns: int) -> None:
        self.cycles.append(record.as_json() if isinstance(record, CycleRecord) else dict(record))

    def event(self, kind: str, message: str, log_time_ns: int | None = None, **fields: Any) -> None:
        self.events.append({"kind": kind, "message": message, **fields})

    def status(self, status: Mapping[str, Any], log_time_ns: int) -> None:
        pass  # the replayed run's counters are not compared


# ---- comparison -----------------------------------------------------------------------------


def _f(x: Any) -> float:
    """A record value as float (None -> nan: JSON logs write a missing value as null)."""
    return float("nan") if x is None else float(x)


def _four(rec: Mapping[str, Any], key: str) -> list[float]:
    v = rec.get(key)
    if v is None:
        return [math.nan] * len(CORNERS)
    return [_f(x) for x in v]


def _same64(a: float, b: float) -> bool:
    return a == b or (a != a and b != b)


def _same32(a: float, b: float) -> bool:
    return _same64(float(np.float32(a)), float(np.float32(b)))


@dataclass
class Comparison:
    """Recorded vs replayed cycles and frames, accumulated cycle by cycle."""

    t: list[float] = field(default_factory=list)
    current_rec: list[list[float]] = field(default_factory=list)
    current_new: list[list[float]] = field(default_factory=list)
    duty_rec: list[list[float]] = field(default_factory=list)
    duty_new: list[list[float]] = field(default_factory=list)
    rattle_velocity: list[list[float]] = field(default_factory=list)
    sprung_accel: list[list[float]] = field(default_factory=list)
    tire_force_rec: list[list[float]] = field(default_factory=list)
    tire_force_new: list[list[float]] = field(default_factory=list)
    duty_differs: int = 0
    current_differs: int = 0
    mode_differs: int = 0
    failsafe_differs: int = 0
    outputs_differ: int = 0
    first_difference: dict[str, Any] | None = None
    tx_compared: int = 0
    tx_differs: int = 0
    first_tx_difference: dict[str, Any] | None = None

    def add(self, rec: Mapping[str, Any], new: Mapping[str, Any]) -> None:
        t = _f(rec.get("t"))
        self.t.append(t)
        dr, dn = _four(rec, "duty"), _four(new, "duty")
        cr, cn = _four(rec, "current"), _four(new, "current")
        self.duty_rec.append(dr)
        self.duty_new.append(dn)
        self.current_rec.append(cr)
        self.current_new.append(cn)
        self.rattle_velocity.append(_four(rec, "rattle_velocity"))
        self.sprung_accel.append(_four(rec, "sprung_accel"))
        self.tire_force_rec.append(_four(rec, "tire_force"))
        self.tire_force_new.append(_four(new, "tire_force"))
        what = []
        if not all(_same64(a, b) for a, b in zip(dr, dn, strict=True)):
            self.duty_differs += 1
            what.append("duty")
        if not all(_same64(a, b) for a, b in zip(cr, cn, strict=True)):
            self.current_differs += 1
            what.append("current")
        if rec.get("mode") != new.get("mode"):
            self.mode_differs += 1
            what.append("mode")
        if [bool(x) for x in rec.get("failsafe") or ()] != [
            bool(x) for x in new.get("failsafe") or ()
        ]:
            self.failsafe_differs += 1
            what.append("failsafe")
        if not all(
            _same32(a, b)
            for key in COMPARED_FLOAT32
            for a, b in zip(_four(rec, key), _four(new, key), strict=True)
        ):
            self.outputs_differ += 1
            what.append("outputs")
        if what and self.first_difference is None:
            self.first_difference = {
                "cycle": rec.get("cycle"),
                "t_s": t,
                "fields": what,
                "recorded": {"mode": rec.get("mode"), "duty": dr, "current": cr},
                "replayed": {"mode": new.get("mode"), "duty": dn, "current": cn},
            }

    def add_tx(self, index: int, rec: RecordedFrame, new: can.Message) -> None:
        self.tx_compared += 1
        same = rec.arbitration_id == new.arbitration_id and rec.data == bytes(new.data)
        if not same:
            self.tx_differs += 1
            if self.first_tx_difference is None:
                self.first_tx_difference = {
                    "index": index,
                    "recorded": f"{rec.arbitration_id:03X}#{rec.data.hex().upper()}",
                    "replayed": f"{new.arbitration_id:03X}#{bytes(new.data).hex().upper()}",
                }


@dataclass
class ReplayResult:
    """One replay: the comparison and what it ran with."""

    recording: Path
    config_source: str
    trigger: str
    cfg: Config
    comparison: Comparison
    cycles_recorded: int
    cycles_replayed: int
    tx_recorded: int
    tx_replayed: int
    notes: list[str]
    damper_force: Any
    """The replay daemon's damper map (force(v, i)) for the force estimates."""

    @property
    def identical(self) -> bool:
        c = self.comparison
        return (
            self.cycles_recorded == self.cycles_replayed
            and c.duty_differs == 0
            and c.current_differs == 0
            and c.mode_differs == 0
            and c.failsafe_differs == 0
        )


def run_replay(
    path: str | Path, config_file: str | None = None, *, allow_truncated: bool = False
) -> ReplayResult:
    """Replay the recording at ``path`` with its own config (or ``config_file``);
    ``allow_truncated``: what a cut-short file (a SIGKILLed daemon) holds up to its last
    complete chunk (issue 25 item 12), with a note."""
    p = Path(path)
    meta = read_metadata(p)
    if not meta:
        raise RecordingError(f"{p}: no semiactive metadata: not a daemon recording")
    notes: list[str] = []
    with tempfile.TemporaryDirectory(prefix="semiactive-replay-") as tmp:
        cfg = replay_config(p, meta, config_file, Path(tmp))
        if cfg.security.authenticate:
            # the key is never in the log, and the sent frames' freshness values come from the
            # daemon's state file: neither can be rebuilt from the recording
            raise ReplayError(
                f"{config_file or p}: security.authenticate is set "
                f"({', '.join(cfg.security.authenticate)}): replay of SecOC-authenticated "
                "traffic is not supported"
            )
        cfg = cfg.model_copy(update={"logging": cfg.logging.model_copy(update={"enabled": False})})
        state = {"t": 0.0}
        daemon = Daemon(cfg, record=False, clock=lambda: state["t"])
    if meta.get("part", "1") != "1":
        notes.append(
            f"this is part {meta['part']} of a rotated log: the controller starts afresh here, "
            "so the first cycles may differ (replay part 1 for an exact comparison)"
        )
    events = read_events(p, allow_truncated=allow_truncated)
    reloads = [e for e in events if e.get("kind") == "reload" and e.get("ok", True)]
    if reloads:
        notes.append(
            f"the calibration was reloaded {len(reloads)} time(s) during the recording; the "
            "replay keeps the map of the start"
        )
    sink = _Sink(cfg)
    daemon.runlog = sink
    bus = _CaptureBus()
    daemon.start_offline(bus)
    try:
        return _drive(
            p,
            config_file or "recorded in the log",
            cfg,
            daemon,
            sink,
            state,
            _truncation_note(p, allow_truncated, notes),
            allow_truncated,
        )
    finally:
        bus.shutdown()


def _drive(
    p: Path,
    config_source: str,
    cfg: Config,
    daemon: Daemon,
    sink: _Sink,
    state: dict[str, float],
    notes: list[str],
    allow_truncated: bool = False,
) -> ReplayResult:
    cmp = Comparison()
    recorded = read_cycles(p, allow_truncated=allow_truncated)
    n_rec = n_new = 0
    rec_tx = iter(read_frames(p, directions=["tx"], allow_truncated=allow_truncated))
    n_tx_rec = 0
    tx_seen = 0

    pending: list[dict[str, Any]] = []  # a recorded cycle read ahead of its replayed one
    missing = 0  # replayed cycles whose record the log does not have (its queue dropped it)

    def drain() -> None:
        nonlocal n_rec, n_new, n_tx_rec, tx_seen, missing
        for new in sink.cycles:
            n_new += 1
            k = int(new["cycle"])
            # pair by cycle number: a record the log dropped must not shift every later pair
            while True:
                rec = pending.pop() if pending else next(recorded, None)
                if rec is None:
                    break
                n_rec += 1
                if int(rec.get("cycle", -1)) >= k:
                    break
            if rec is None:
                continue
            if int(rec.get("cycle", -1)) > k:
                pending.append(rec)
                n_rec -= 1
                missing += 1
                continue
            cmp.add(rec, new)
        sink.cycles.clear()
        for msg in sink.tx:
            fr = next(rec_tx, None)
            tx_seen += 1
            if fr is not None:
                n_tx_rec += 1
                cmp.add_tx(tx_seen - 1, fr, msg)
        sink.tx.clear()

    if cfg.controller.trigger == "sync":
        for fr in read_frames(p, directions=["rx"], allow_truncated=allow_truncated):
            daemon.feed(fr.to_message())
            drain()
    else:
        notes.append(
            f"trigger {cfg.controller.trigger}: the frames' receive times on the daemon's clock "
            "are taken from their log times (wall clock): a frame right at a validity limit "
            "may be judged differently"
        )
        origin = _clock_origin(p, allow_truncated)
        records = iter_mcap_json(p, [TOPIC_CAN_RX, TOPIC_CYCLE], allow_truncated=allow_truncated)
        for kind, item in _interleave(records, origin):
            if kind == "frame":
                assert isinstance(item, tuple)
                fr, t_est = item
                state["t"] = t_est
                daemon.feed(fr.to_message())
            else:
                assert isinstance(item, dict)
                state["t"] = _f(item.get("t"))
                lat = item.get("lateness_us")
                daemon.tick(
                    None if lat is None else round(float(lat) * 1000.0),
                    int(item.get("missed") or 0),
                )
            drain()
    drain()
    n_rec += len(pending) + sum(1 for _ in recorded)
    if missing:
        notes.append(
            f"{missing} replayed cycle(s) have no record in the log (dropped by its queue): "
            "not compared"
        )
    n_tx_rec += sum(1 for _ in rec_tx)
    if n_tx_rec > tx_seen:
        notes.append(
            f"{n_tx_rec - tx_seen} recorded frame(s) sent after the last replayed cycle (the "
            "daemon's failsafe command at stop) are not compared"
        )
    return ReplayResult(
        recording=p,
        config_source=config_source,
        trigger=cfg.controller.trigger,
        cfg=cfg,
        comparison=cmp,
        cycles_recorded=n_rec,
        cycles_replayed=n_new,
        tx_recorded=n_tx_rec,
        tx_replayed=tx_seen,
        notes=notes,
        damper_force=daemon.loaded.damper_map,
    )


def _frame_of(payload: Mapping[str, Any]) -> RecordedFrame:
    """A ``/can/rx`` record (the readers' JSON shape) as a frame."""
    try:
        return RecordedFrame(
            timestamp=float(payload["timestamp"]),
            arbitration_id=int(payload["id"]),
            data=bytes.fromhex(str(payload["data"])),
            is_extended=bool(payload.get("extended", False)),
            is_fd=bool(payload.get("fd", False)),
        )
    except (KeyError, TypeError, ValueError):
        raise RecordingError(f"bad frame record {dict(payload)!r}") from None


def _interleave(
    records: Iterator[tuple[str, int, dict[str, Any]]],
    origin_wall_ns: int | None = None,
) -> Iterator[tuple[str, tuple[RecordedFrame, float] | dict[str, Any]]]:
    """Frames and timer/imu cycles in the order the daemon handled them -- the log's own
    order: both are queued to the log on the loop, a frame as it is received, a cycle record at
    the end of its cycle -- each frame with its receive time on the daemon's clock.

    That time is the frame's log time (wall clock at receipt) less ``origin_wall_ns`` (the wall
    clock at the daemon clock's zero, in the ``tick`` event), held between the cycles it came
    between. Without the origin (older logs) it is estimated from the cycle before (its start
    on the wall clock: log time less execution time), which a loaded host makes less exact."""
    prev_t: float | None = None
    prev_wall_ns = 0.0
    held: list[tuple[RecordedFrame, int]] = []

    def receive_time(f_ns: int, t_next: float) -> float:
        if origin_wall_ns is not None:
            t = (f_ns - origin_wall_ns) * 1e-9
        elif prev_t is not None:
            t = prev_t + max(f_ns - prev_wall_ns, 0.0) * 1e-9
        else:
            t = t_next - (next_wall_ns - f_ns) * 1e-9
        lo = prev_t if prev_t is not None else 0.0
        return min(max(t, lo), max(t_next, lo))

    next_wall_ns = 0.0
    for topic, log_time_ns, payload in records:
        if topic == TOPIC_CYCLE:
            payload.setdefault("log_time_ns", log_time_ns)
            t = _f(payload.get("t"))
            next_wall_ns = log_time_ns - _f(payload.get("exec_us") or 0.0) * 1e3
            for fr, f_ns in held:
                yield "frame", (fr, receive_time(f_ns, t))
            held.clear()
            prev_t, prev_wall_ns = t, next_wall_ns
            yield "cycle", payload
        else:
            held.append((_frame_of(payload), log_time_ns))
    for fr, f_ns in held:  # after the last cycle
        yield "frame", (fr, receive_time(f_ns, math.inf))


def _truncation_note(path: Path, allow_truncated: bool, notes: list[str]) -> list[str]:
    """``notes`` with one saying how much of a truncated file is replayed."""
    if allow_truncated:
        ins = inspect(path)
        if ins.truncated or not ins.summary_present:
            notes.append(
                f"the recording is cut short ({ins.damage}): replayed up to its last complete "
                f"chunk, {ins.bytes_readable} of {ins.bytes_total} bytes"
            )
    return notes


def _clock_origin(path: Path, allow_truncated: bool = False) -> int | None:
    """The wall clock at the daemon clock's zero [ns] (the ``tick`` event), None if absent."""
    for ev in read_events(path, allow_truncated=allow_truncated):
        if ev.get("kind") == "tick" and ev.get("clock_origin_wall_ns") is not None:
            return int(ev["clock_origin_wall_ns"])
    return None


# ---- report ---------------------------------------------------------------------------------


def _rms(x: np.ndarray[Any, Any]) -> float | None:
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x * x))) if x.size else None


def _max_abs(x: np.ndarray[Any, Any]) -> float | None:
    x = x[np.isfinite(x)]
    return float(np.max(np.abs(x))) if x.size else None


def report(result: ReplayResult) -> dict[str, Any]:
    """The replay as a JSON-serialisable mapping (``--json``; the table prints from it)."""
    c = result.comparison
    t = np.asarray(c.t, dtype=float)
    n = len(c.t)
    shape = (n, len(CORNERS))

    def arr(rows: list[list[float]]) -> np.ndarray[Any, Any]:
        return np.asarray(rows, dtype=float).reshape(shape)

    cur_r, cur_n = arr(c.current_rec), arr(c.current_new)
    duty_r, duty_n = arr(c.duty_rec), arr(c.duty_new)
    v = arr(c.rattle_velocity)
    dmap = result.damper_force
    f_rec = dmap.forces(v, np.nan_to_num(cur_r))
    f_new = dmap.forces(v, np.nan_to_num(cur_n))
    f_rec[~np.isfinite(v)] = np.nan
    f_new[~np.isfinite(v)] = np.nan
    d_force = f_new - f_rec
    d_cur = cur_n - cur_r
    d_duty = duty_n - duty_r
    differs = ~((duty_r == duty_n) | (np.isnan(duty_r) & np.isnan(duty_n)))
    masses = [corner.sprung_mass for corner in result.cfg.vehicle.corner_list()]
    corners: dict[str, Any] = {}
    where: list[dict[str, Any]] = []
    for i, name in enumerate(CORNERS):
        col = differs[:, i]
        first = int(np.argmax(col)) if col.any() else None
        za = arr(c.sprung_accel)[:, i]
        corners[name] = {
            "cycles_differing": int(col.sum()),
            "first_difference_t_s": float(t[first]) if first is not None else None,
            "max_abs_duty_change": _max_abs(d_duty[:, i]) or 0.0,
            "max_abs_current_change_a": _max_abs(d_cur[:, i]) or 0.0,
            "rms_current_change_a": _rms(d_cur[:, i]) or 0.0,
            "mean_current_recorded_a": _mean(cur_r[:, i]),
            "mean_current_replayed_a": _mean(cur_n[:, i]),
            "damper_force_change_rms_n": _rms(d_force[:, i]),
            "damper_force_change_max_n": _max_abs(d_force[:, i]),
            "sprung_accel_rms_recorded_m_s2": _rms(za),
            "sprung_accel_rms_estimated_m_s2": _rms(za + d_force[:, i] / masses[i]),
            "tire_force_rms_recorded_n": _rms(arr(c.tire_force_rec)[:, i]),
            "tire_force_rms_replayed_n": _rms(arr(c.tire_force_new)[:, i]),
        }
        where.extend(_stretches(t, col, np.abs(d_cur[:, i]), name))
    where.sort(key=lambda w: (-w["max_abs_current_change_a"], -w["cycles"]))
    return {
        "recording": str(result.recording),
        "config": result.config_source,
        "trigger": result.trigger,
        "controller": result.cfg.controller.kind,
        "identical": result.identical,
        "cycles": {
            "recorded": result.cycles_recorded,
            "replayed": result.cycles_replayed,
            "compared": n,
        },
        "differences": {
            "duty": c.duty_differs,
            "current": c.current_differs,
            "mode": c.mode_differs,
            "failsafe": c.failsafe_differs,
            "estimator_outputs": c.outputs_differ,
        },
        "first_difference": c.first_difference,
        "tx_frames": {
            "recorded": result.tx_recorded,
            "replayed": result.tx_replayed,
            "compared": c.tx_compared,
            "differing": c.tx_differs,
            "first_difference": c.first_tx_difference,
        },
        "corners": corners,
        "where": where[:_WHERE_LIMIT],
        "where_total": len(where),
        "notes": result.notes,
    }


def _mean(x: np.ndarray[Any, Any]) -> float | None:
    x = x[np.isfinite(x)]
    return float(np.mean(x)) if x.size else None


def _stretches(
    t: np.ndarray[Any, Any], mask: np.ndarray[Any, Any], size: np.ndarray[Any, Any], corner: str
) -> list[dict[str, Any]]:
    """Runs of consecutive differing cycles of one corner: where, how long, how much."""
    out: list[dict[str, Any]] = []
    i, n = 0, len(mask)
    while i < n:
        if not mask[i]:
            i += 1
            continue
        j = i
        while j + 1 < n and mask[j + 1]:
            j += 1
        seg = size[i : j + 1]
        seg = seg[np.isfinite(seg)]
        out.append(
            {
                "corner": corner,
                "t_start_s": float(t[i]),
                "t_end_s": float(t[j]),
                "cycles": j - i + 1,
                "max_abs_current_change_a": float(seg.max()) if seg.size else 0.0,
            }
        )
        i = j + 1
    return out


def _g(x: float | None, fmt: str = ".3g") -> str:
    return "-" if x is None else format(x, fmt)


def format_table(rep: Mapping[str, Any]) -> str:
    """The report for a person: the verdict, one row per corner, the largest stretches."""
    cyc, diff, tx = rep["cycles"], rep["differences"], rep["tx_frames"]
    lines = [
        f"replay of {rep['recording']} (controller {rep['controller']}, trigger "
        f"{rep['trigger']}, config {rep['config']})",
        f"cycles: {cyc['recorded']} recorded, {cyc['replayed']} replayed, {cyc['compared']} "
        "compared",
        f"differences: duty in {diff['duty']} cycles, current {diff['current']}, mode "
        f"{diff['mode']}, failsafe {diff['failsafe']}, estimator outputs "
        f"{diff['estimator_outputs']}; sent frames: {tx['differing']} of {tx['compared']} "
        "differ",
        "verdict: IDENTICAL (bit-identical commands)" if rep["identical"] else "verdict: DIFFERENT",
    ]
    fd = rep.get("first_difference")
    if fd is not None:
        lines.append(
            f"first difference: cycle {fd['cycle']} at t={fd['t_s']:.4f} s "
            f"({', '.join(fd['fields'])})"
        )
    header = (
        f"{'corner':6} {'cycles':>7} {'max dI [A]':>10} {'rms dI [A]':>10} {'I rec [A]':>9} "
        f"{'I new [A]':>9} {'rms dF [N]':>10} {'zs rms rec':>10} {'zs rms est':>10} "
        f"{'Ft rms rec':>10} {'Ft rms new':>10}"
    )
    lines += ["", header, "-" * len(header)]
    for name, c in rep["corners"].items():
        lines.append(
            f"{name:6} {c['cycles_differing']:>7} {c['max_abs_current_change_a']:>10.4f} "
            f"{c['rms_current_change_a']:>10.4f} {_g(c['mean_current_recorded_a']):>9} "
            f"{_g(c['mean_current_replayed_a']):>9} {_g(c['damper_force_change_rms_n']):>10} "
            f"{_g(c['sprung_accel_rms_recorded_m_s2']):>10} "
            f"{_g(c['sprung_accel_rms_estimated_m_s2']):>10} "
            f"{_g(c['tire_force_rms_recorded_n']):>10} {_g(c['tire_force_rms_replayed_n']):>10}"
        )
    lines.append(
        "(zs rms: sprung acceleration [m/s^2], recorded and open-loop estimate with the damper "
        "force change dF/ms; Ft: tire-force estimate, Eq 4.4)"
    )
    if rep["where"]:
        lines += ["", f"largest differing stretches ({rep['where_total']} in all):"]
        for w in rep["where"][:10]:
            lines.append(
                f"  {w['corner']} t={w['t_start_s']:.3f}..{w['t_end_s']:.3f} s, "
                f"{w['cycles']} cycles, max |dI| {w['max_abs_current_change_a']:.4f} A"
            )
    for note in rep["notes"]:
        lines.append(f"note: {note}")
    return "\n".join(lines)


def plot(result: ReplayResult, target: Path) -> Path:
    """Recorded vs replayed coil current per corner (PNG, written atomically)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    c = result.comparison
    t = np.asarray(c.t, dtype=float)
    rec = np.asarray(c.current_rec, dtype=float).reshape(len(t), len(CORNERS))
    new = np.asarray(c.current_new, dtype=float).reshape(len(t), len(CORNERS))
    fig, axes = plt.subplots(len(CORNERS), 1, sharex=True, figsize=(10, 8))
    for i, (ax, name) in enumerate(zip(axes, CORNERS, strict=True)):
        ax.plot(t, rec[:, i], label="recorded", lw=1.0)
        ax.plot(t, new[:, i], label="replayed", lw=1.0, ls="--")
        ax.set_ylabel(f"{name} current [A]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="upper right")
    axes[0].set_title(
        f"replay of {result.recording.name}: controller {result.cfg.controller.kind} "
        f"({'identical' if result.identical else 'different'})"
    )
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    try:
        return save_figure(fig, target, dpi=100)
    finally:
        plt.close(fig)


def write_outputs(result: ReplayResult, rep: Mapping[str, Any], out: Path) -> Sequence[Path]:
    """``--out DIR``: replay.json, replay.txt and replay.png in ``out``."""
    if out.exists() and not out.is_dir():
        raise UserError(f"{out}: exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"{out}: cannot create: {exc.strerror or exc}") from None
    return [
        write_text_atomic(out / "replay.json", json.dumps(rep, indent=2) + "\n"),
        write_text_atomic(out / "replay.txt", format_table(rep) + "\n"),
        plot(result, out / "replay.png"),
    ]
