"""Read one recorded run into sensor time series, decoding every frame with the DBC.

Frames come from :func:`semiactive.recording.read_frames` (the daemon's MCAP ``/can/rx`` or a
python-can log: candump ``.log``, ``.asc``, ``.blf``, ...). Each frame goes through the firmware
interface's :class:`~semiactive.firmware_interface.codec.FrameReceiver`, the same checks as the
daemon (DLC, rolling counter, CRC), so a corrupted frame is rejected and counted, never used.
What the calibration needs, per sensor stream with its own time stamps:

* IMU: heave acceleration (gravity removed) [m/s^2], roll and pitch rate [rad/s];
* travel ``zs - zu`` per corner [m];
* wheel load (total vertical tire force) per corner [N];
* amplifier status: measured coil current per corner [A].

Bad input gets one clear :class:`~semiactive.recording.RecordingError` each: an empty log, a
log whose frames do not fit the DBC (IDs it does not know at all, or known IDs with another
length), a log without one of the needed streams.
"""

from __future__ import annotations

import hashlib
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from semiactive.config import SafetyConfig
from semiactive.recording import RecordedFrame, RecordingError, read_frames

FloatArray = npt.NDArray[np.float64]

STREAMS = ("imu", "travel", "wheel_load", "amplifier")
"""The streams a calibration needs, in the order they are reported."""

_STREAM_MESSAGES = {
    "imu": "IMU",
    "travel": "TRAVEL",
    "wheel_load": "WHEEL_LOAD",
    "amplifier": "AMPLIFIER_STATUS",
}


@dataclass
class Series:
    """Samples of one stream: ``time`` [s] (ascending) and ``values`` [n, k]."""

    time: FloatArray
    values: FloatArray

    @property
    def count(self) -> int:
        return int(self.time.size)

    def span(self) -> tuple[float, float]:
        return (float(self.time[0]), float(self.time[-1])) if self.count else (0.0, 0.0)


@dataclass
class DecodeStats:
    """What happened to the frames of one log."""

    frames: int = 0
    """Frames read (received direction only)."""
    decoded: Counter[str] = field(default_factory=Counter)
    """Accepted samples per message name."""
    rejected: Counter[str] = field(default_factory=Counter)
    """Frames the receiver rejected, per ``message:reason`` (crc, counter_jump, ...)."""
    wrong_length: Counter[int] = field(default_factory=Counter)
    """Frames of a known ID whose length differs from the DBC, per ID."""
    unknown_ids: Counter[int] = field(default_factory=Counter)
    """Frames whose ID the DBC does not define, per ID."""

    def as_dict(self) -> dict[str, Any]:
        return {
            "frames": self.frames,
            "decoded": dict(sorted(self.decoded.items())),
            "rejected": dict(sorted(self.rejected.items())),
            "wrong_length": {f"0x{k:03X}": v for k, v in sorted(self.wrong_length.items())},
            "unknown_ids": {f"0x{k:03X}": v for k, v in sorted(self.unknown_ids.items())},
        }


@dataclass
class LogSignals:
    """The four sensor streams of one log plus where they came from."""

    path: Path
    sha256: str
    imu: Series
    """heave_accel, roll_rate, pitch_rate."""
    travel: Series
    """travel per corner (fl, fr, rl, rr)."""
    wheel_load: Series
    """total vertical tire load per corner."""
    current: Series
    """measured coil current per corner."""
    stats: DecodeStats

    def streams(self) -> dict[str, Series]:
        return {
            "imu": self.imu,
            "travel": self.travel,
            "wheel_load": self.wheel_load,
            "amplifier": self.current,
        }


def sha256_of(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def expected_frame_count(path: Path) -> int | None:
    """Messages in an MCAP's summary (for a progress bar), None when unknown."""
    if path.suffix.lower() != ".mcap":
        return None
    try:
        from mcap.reader import make_reader

        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
        if summary is None or summary.statistics is None:
            return None
        return int(summary.statistics.message_count)
    except Exception:  # a truncated file has no summary: the reader says so later
        return None


def _message_index(db: Any) -> dict[int, tuple[str, int]]:
    """Frame ID -> (message name, DBC length) of the database."""
    return {int(m.frame_id): (str(m.name), int(m.dlc)) for m in db.specs}


def read_log_signals(
    path: str | Path,
    db: Any,
    safety: SafetyConfig,
    *,
    allow_truncated: bool = False,
    progress: Callable[[Iterable[RecordedFrame], int | None, str], Iterable[RecordedFrame]]
    | None = None,
) -> LogSignals:
    """Decode one log (see module doc). ``progress(frames, total, label)`` wraps the iterator."""
    from semiactive.firmware_interface.codec import FrameReceiver
    from semiactive.firmware_interface.frames import (
        AmplifierStatus,
        ImuSample,
        TravelSample,
        WheelLoadSample,
    )

    p = Path(path)
    frames: Iterable[RecordedFrame] = read_frames(
        p, directions=("rx",), allow_truncated=allow_truncated
    )
    if progress is not None:
        frames = progress(frames, expected_frame_count(p), p.name)
    index = _message_index(db)
    receiver = FrameReceiver(
        db, safety, accept={ImuSample, TravelSample, WheelLoadSample, AmplifierStatus}
    )
    stats = DecodeStats()
    cols: dict[str, tuple[list[float], list[tuple[float, ...]]]] = {s: ([], []) for s in STREAMS}
    for fr in frames:
        stats.frames += 1
        known = index.get(fr.arbitration_id)
        if known is None:
            stats.unknown_ids[fr.arbitration_id] += 1
            continue
        name, length = known
        if len(fr.data) != length:
            stats.wrong_length[fr.arbitration_id] += 1
            continue
        sample = receiver.receive(fr.to_message(), fr.timestamp)
        if sample is None:
            continue
        stats.decoded[name] += 1
        if isinstance(sample, ImuSample):
            row: tuple[float, ...] = (sample.heave_accel, sample.roll_rate, sample.pitch_rate)
            stream = "imu"
        elif isinstance(sample, TravelSample):
            row, stream = tuple(sample.travel), "travel"
        elif isinstance(sample, WheelLoadSample):
            row, stream = tuple(sample.load), "wheel_load"
        elif isinstance(sample, AmplifierStatus):
            row, stream = tuple(sample.current), "amplifier"
        else:
            continue
        cols[stream][0].append(fr.timestamp)
        cols[stream][1].append(row)
    for (name, reason), n in receiver.rejections.items():
        stats.rejected[f"{name}:{reason.value}"] += n
    _check_content(p, stats, index, cols)
    series = {s: _series(*cols[s]) for s in STREAMS}
    return LogSignals(
        p,
        sha256_of(p),
        series["imu"],
        series["travel"],
        series["wheel_load"],
        series["amplifier"],
        stats,
    )


def _series(times: list[float], rows: list[tuple[float, ...]]) -> Series:
    t = np.asarray(times, dtype=float)
    v = np.asarray(rows, dtype=float)
    order = np.argsort(t, kind="stable")
    t, v = t[order], v[order]
    # duplicates (the same frame logged twice) would make interpolation ill-defined
    keep = np.concatenate(([True], np.diff(t) > 0)) if t.size else np.zeros(0, dtype=bool)
    return Series(t[keep], v[keep])


def _ids(counter: Counter[int], n: int = 5) -> str:
    return ", ".join(f"0x{k:03X}" for k, _ in counter.most_common(n))


def _check_content(
    p: Path,
    stats: DecodeStats,
    index: dict[int, tuple[str, int]],
    cols: dict[str, tuple[list[float], list[tuple[float, ...]]]],
) -> None:
    if stats.frames == 0:
        raise RecordingError(f"{p}: the log contains no received CAN frames")
    known = stats.frames - sum(stats.unknown_ids.values())
    if known == 0:
        raise RecordingError(
            f"{p}: the DBC does not match this log: none of its {stats.frames} frames has an ID "
            f"the DBC defines (IDs seen: {_ids(stats.unknown_ids)}; the DBC has "
            + ", ".join(f"0x{k:03X}" for k in sorted(index))
            + ")"
        )
    bad_len = sum(stats.wrong_length.values())
    if bad_len > 0.05 * known:
        fid = stats.wrong_length.most_common(1)[0][0]
        name, length = index[fid]
        raise RecordingError(
            f"{p}: the DBC does not match this log: {bad_len} of {known} frames with DBC IDs "
            f"have another length than the DBC says (e.g. {name} 0x{fid:03X}: DBC {length} "
            "bytes)"
        )
    missing = [s for s in STREAMS if len(cols[s][0]) < 2]
    if missing:
        names = ", ".join(f"{s} ({_STREAM_MESSAGES[s]})" for s in missing)
        detail = ""
        rejected = sum(stats.rejected.values())
        if rejected:
            detail = f"; {rejected} frames were rejected by the counter/CRC checks"
        unknown = sum(stats.unknown_ids.values())
        if unknown:
            detail += (
                f"; {unknown} frames have IDs the DBC does not define "
                f"({_ids(stats.unknown_ids)}): was the log recorded with this DBC?"
            )
        raise RecordingError(
            f"{p}: the log lacks signals the calibration needs: no valid {names} frames in "
            f"{stats.frames} frames{detail} (needs IMU, TRAVEL, WHEEL_LOAD and "
            "AMPLIFIER_STATUS)"
        )
