"""The recording format: MCAP files with JSON channels, and readers for them and python-can logs.

One run of the daemon (or of the offline simulation, which writes the same format) is one MCAP
file with these channels, each with a JSON schema so Foxglove and the ``mcap`` CLI open it:

==================  =====================================================================
``/can/rx``         every frame received: ``{timestamp, id, data (hex), dlc, extended, fd}``
``/can/tx``         every frame sent, same schema
``/control/cycle``  one record per control cycle (inputs, estimator outputs, alphas, force,
                    current, duty, mode, lateness): :class:`CycleRecord`, schema from its fields
``/events``         mode transitions, faults, reloads: ``{kind, message, ...}``
==================  =====================================================================

``timestamp`` is the bus timestamp of the frame [s]; the MCAP ``log_time`` is nanoseconds on the
writer's clock. The recorder is not thread-safe and not rate-limited: the daemon wraps it in its
own queue and writer thread.

Readers accept MCAP and every format ``can.LogReader`` knows (candump ``.log``, ``.asc``,
``.blf``, ``.csv``, ...). A file that cannot be read raises :class:`RecordingError` naming it.
"""

from __future__ import annotations

import json
import struct
import types
import typing
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Annotated, Any, BinaryIO, Literal

from semiactive.errors import UserError

TOPIC_CAN_RX = "/can/rx"
TOPIC_CAN_TX = "/can/tx"
TOPIC_CYCLE = "/control/cycle"
TOPIC_EVENTS = "/events"
PROFILE = "semiactive"
FORMAT_VERSION = "1"

Direction = Literal["rx", "tx"]

_FRAME_SCHEMA = {
    "title": "semiactive.CanFrame",
    "type": "object",
    "properties": {
        "timestamp": {"type": "number", "description": "bus timestamp [s]"},
        "id": {"type": "integer", "description": "arbitration id"},
        "data": {"type": "string", "description": "payload, hex"},
        "dlc": {"type": "integer"},
        "extended": {"type": "boolean"},
        "fd": {"type": "boolean"},
    },
    "required": ["timestamp", "id", "data"],
}
_EVENT_SCHEMA = {
    "title": "semiactive.Event",
    "type": "object",
    "properties": {"kind": {"type": "string"}, "message": {"type": "string"}},
    "required": ["kind", "message"],
}


Corners4 = tuple[float, float, float, float]
Estimates4 = tuple[float | None, float | None, float | None, float | None]
"""Per-corner values in the order fl, fr, rl, rr; None where a value is not finite (JSON has
no NaN)."""


@dataclass(slots=True)
class CornerOutputs:
    """What the control step computed for each corner in one cycle (Fig 4.5 estimator outputs,
    section 4.4.1 alphas, Eq 4.10 force demand); absent when no step ran."""

    sprung_accel: Annotated[Estimates4, "zs'' [m/s^2] (Eq 5.1 at the corner)"]
    travel: Annotated[Estimates4, "zs - zu [m], low-passed (Fig 4.5)"]
    sprung_velocity: Annotated[Estimates4, "zs' [m/s] (high-passed integral, Fig 4.5)"]
    rattle_velocity: Annotated[Estimates4, "d/dt (zs - zu) [m/s]"]
    rattle_accel: Annotated[Estimates4, "d2/dt2 (zs - zu) [m/s^2]"]
    unsprung_velocity: Annotated[Estimates4, "zu' [m/s]"]
    unsprung_accel: Annotated[Estimates4, "zu'' [m/s^2]"]
    tire_force: Annotated[Estimates4, "dynamic tire force estimate [N] (Eq 4.4)"]
    alpha_f: Annotated[Estimates4, "fast adaptation alpha_f (Fig 4.7)"]
    alpha_s: Annotated[Estimates4, "slow adaptation alpha_s (Fig 4.8)"]
    alpha: Annotated[Estimates4, "alpha of Eq 4.10 (0 comfort .. 1 handling)"]
    force_demand: Annotated[Estimates4, "damper force demand [N]; null for current controllers"]


@dataclass(slots=True)
class CycleRecord:
    """One ``/control/cycle`` record: its fields are the log schema (:data:`CYCLE_SCHEMA`);
    per-corner lists in the order fl, fr, rl, rr, SI units. :meth:`as_json` is what is
    written; the keys of :class:`CornerOutputs` are at the top level, present only when the
    control step ran."""

    cycle: Annotated[int, "cycle number since start"]
    t: Annotated[float, "daemon time [s] (monotonic since start, or SYNC cycle * dt)"]
    mode: Annotated[str, "controller mode (INIT, WAIT_SENSORS, ACTIVE, DEGRADED, FAILSAFE)"]
    failsafe: Annotated[tuple[bool, bool, bool, bool], "corner at its failsafe current"]
    heave_accel: Annotated[
        float | None, "IMU vertical acceleration [m/s^2]; null without a valid IMU"
    ]
    roll_rate: Annotated[float | None, "IMU roll rate p [rad/s]"]
    pitch_rate: Annotated[float | None, "IMU pitch rate q [rad/s]"]
    travel_in: Annotated[Corners4, "received suspension travel [m] (0 before the first frame)"]
    current: Annotated[Corners4, "coil current commanded [A]"]
    duty: Annotated[Corners4, "PWM duty commanded (0..1)"]
    sent: Annotated[bool, "the damper command frame was sent"]
    lateness_us: Annotated[float | None, "tick lateness [us] (timer trigger only)"]
    missed: Annotated[int, "deadlines missed before this tick"]
    sync_cycle: Annotated[int | None, "SYNC cycle answered (sync trigger only)"]
    exec_us: Annotated[float, "execution time of the cycle [us]"]
    outputs: Annotated[CornerOutputs | None, "control step outputs (flattened into the record)"]

    def as_json(self) -> dict[str, Any]:
        """The record as written (JSON-serialisable)."""
        rec: dict[str, Any] = {
            "cycle": self.cycle,
            "t": self.t,
            "mode": self.mode,
            "failsafe": self.failsafe,
            "heave_accel": self.heave_accel,
            "roll_rate": self.roll_rate,
            "pitch_rate": self.pitch_rate,
            "travel_in": self.travel_in,
            "current": self.current,
            "duty": self.duty,
            "sent": self.sent,
            "lateness_us": self.lateness_us,
            "missed": self.missed,
            "sync_cycle": self.sync_cycle,
            "exec_us": self.exec_us,
        }
        out = self.outputs
        if out is not None:
            for name in OUTPUT_FIELDS:
                rec[name] = getattr(out, name)
        return rec


OUTPUT_FIELDS = tuple(f.name for f in fields(CornerOutputs))
"""The keys a record has when the control step ran, in order."""


def _json_type(hint: Any) -> dict[str, Any]:
    """JSON schema of a record field's type (int, float, str, bool, tuples, optional)."""
    args = typing.get_args(hint)
    if typing.get_origin(hint) in (types.UnionType, typing.Union):
        (one,) = [a for a in args if a is not type(None)]
        schema = _json_type(one)
        schema["type"] = [schema["type"], "null"]
        return schema
    if typing.get_origin(hint) is tuple:
        n = len(args)
        return {"type": "array", "items": _json_type(args[0]), "minItems": n, "maxItems": n}
    names = {int: "integer", float: "number", str: "string", bool: "boolean"}
    return {"type": names[hint]}


def _cycle_schema() -> dict[str, Any]:
    props: dict[str, Any] = {}
    required = []
    for cls in (CycleRecord, CornerOutputs):
        for name, hint in typing.get_type_hints(cls, include_extras=True).items():
            if name == "outputs":
                continue  # flattened: its fields are properties of the record
            base, doc = typing.get_args(hint)
            props[name] = {**_json_type(base), "description": doc}
            if cls is CycleRecord:
                required.append(name)
    return {
        "title": "semiactive.ControlCycle",
        "type": "object",
        "description": "one control cycle: inputs, estimator outputs, adaptation, outputs "
        "(SI units; per-corner arrays in the order fl, fr, rl, rr)",
        "properties": props,
        "required": required,
    }


CYCLE_SCHEMA = _cycle_schema()
"""JSON schema of ``/control/cycle``, made from :class:`CycleRecord`'s fields."""


class RecordingError(UserError):
    """A recording is missing, empty, truncated, corrupted or lacks what was asked for."""


@dataclass(frozen=True, slots=True)
class RecordedFrame:
    """One CAN frame from a recording (any supported format)."""

    timestamp: float
    arbitration_id: int
    data: bytes
    is_extended: bool = False
    is_fd: bool = False
    direction: Direction = "rx"


def _compression() -> Any:
    from mcap.writer import CompressionType

    try:
        import zstandard  # noqa: F401

        return CompressionType.ZSTD
    except ImportError:  # pragma: no cover - zstandard is a dependency; stay usable without
        return CompressionType.NONE


class McapRecorder:
    """Writes one MCAP file in the format above. Not thread-safe; ``close()`` finishes the file.

    Chunks are written as they fill (``chunk_size`` bytes), so a process killed mid-run leaves a
    file that :func:`read_frames` etc. read up to the last complete chunk with
    ``allow_truncated=True``.
    """

    def __init__(
        self,
        path: str | Path,
        metadata: Mapping[str, str] | None = None,
        chunk_size: int = 256 * 1024,
    ) -> None:
        from mcap.writer import Writer

        self.path = Path(path)
        self._file: BinaryIO = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=_compression())
        self._writer.start(profile=PROFILE, library="semiactive")
        meta = {"format_version": FORMAT_VERSION, **(metadata or {})}
        self._writer.add_metadata("semiactive", {k: str(v) for k, v in meta.items()})
        self._channels: dict[str, int] = {}
        for topic, schema in (
            (TOPIC_CAN_RX, _FRAME_SCHEMA),
            (TOPIC_CAN_TX, _FRAME_SCHEMA),
            (TOPIC_CYCLE, CYCLE_SCHEMA),
            (TOPIC_EVENTS, _EVENT_SCHEMA),
        ):
            sid = self._writer.register_schema(
                name=str(schema["title"]), encoding="jsonschema", data=json.dumps(schema).encode()
            )
            self._channels[topic] = self._writer.register_channel(
                topic=topic, message_encoding="json", schema_id=sid
            )
        self._sequence = 0
        self.closed = False

    @property
    def bytes_written(self) -> int:
        """Bytes on disk so far (chunks not yet flushed are not counted)."""
        return self._file.tell()

    def _add(self, topic: str, payload: Mapping[str, Any], log_time_ns: int) -> None:
        self._sequence += 1
        self._writer.add_message(
            channel_id=self._channels[topic],
            log_time=log_time_ns,
            publish_time=log_time_ns,
            sequence=self._sequence,
            data=json.dumps(payload, separators=(",", ":")).encode(),
        )

    def frame(
        self,
        direction: Direction,
        timestamp: float,
        arbitration_id: int,
        data: bytes,
        *,
        is_extended: bool = False,
        is_fd: bool = False,
        log_time_ns: int | None = None,
    ) -> None:
        """Record one frame (``timestamp`` = bus timestamp [s])."""
        topic = TOPIC_CAN_RX if direction == "rx" else TOPIC_CAN_TX
        payload = {
            "timestamp": timestamp,
            "id": arbitration_id,
            "data": bytes(data).hex(),
            "dlc": len(data),
            "extended": is_extended,
            "fd": is_fd,
        }
        self._add(topic, payload, log_time_ns if log_time_ns is not None else int(timestamp * 1e9))

    def message(self, direction: Direction, msg: Any, log_time_ns: int | None = None) -> None:
        """Record a ``can.Message``."""
        self.frame(
            direction,
            float(msg.timestamp),
            int(msg.arbitration_id),
            bytes(msg.data),
            is_extended=bool(msg.is_extended_id),
            is_fd=bool(msg.is_fd),
            log_time_ns=log_time_ns,
        )

    def cycle(self, record: Mapping[str, Any], log_time_ns: int) -> None:
        """Record one control cycle (a JSON-serialisable mapping)."""
        self._add(TOPIC_CYCLE, record, log_time_ns)

    def event(self, kind: str, message: str, log_time_ns: int, **fields: Any) -> None:
        """Record an event (mode transition, fault, reload, ...)."""
        self._add(TOPIC_EVENTS, {"kind": kind, "message": message, **fields}, log_time_ns)

    def close(self) -> None:
        """Write the summary and footer and close the file (idempotent)."""
        if self.closed:
            return
        self.closed = True
        try:
            self._writer.finish()
        finally:
            self._file.close()


# ---------------------------------------------------------------------------------------------
# Readers


def _check_file(path: Path) -> None:
    if not path.exists():
        raise RecordingError(f"{path}: file not found")
    if path.is_dir():
        raise RecordingError(f"{path}: is a directory, expected a recording")
    if path.stat().st_size == 0:
        raise RecordingError(f"{path}: empty file")


def iter_mcap_json(
    path: str | Path, topics: Iterable[str], *, allow_truncated: bool = False
) -> Iterator[tuple[str, int, dict[str, Any]]]:
    """Yield ``(topic, log_time_ns, payload)`` of the JSON messages on ``topics``, in file order.

    A file cut short (a killed writer) raises :class:`RecordingError` unless ``allow_truncated``,
    in which case everything up to the last complete record is yielded.
    """
    from mcap.records import Channel, Message
    from mcap.stream_reader import StreamReader

    p = Path(path)
    _check_file(p)
    wanted = set(topics)
    channels: dict[int, str] = {}
    with open(p, "rb") as f:
        try:
            for record in StreamReader(f, validate_crcs=True).records:
                if isinstance(record, Channel):
                    channels[record.id] = record.topic
                elif isinstance(record, Message):
                    topic = channels.get(record.channel_id)
                    if topic is None:
                        raise RecordingError(
                            f"{p}: corrupted MCAP: message on unknown channel {record.channel_id}"
                        )
                    if topic in wanted:
                        try:
                            payload = json.loads(record.data)
                        except (ValueError, UnicodeDecodeError):
                            raise RecordingError(
                                f"{p}: corrupted MCAP: undecodable JSON on {topic}"
                            ) from None
                        yield topic, record.log_time, payload
        except RecordingError:
            raise
        except Exception as exc:  # the mcap/zstd stack raises many types on corrupted input
            name = type(exc).__name__
            # a record cut short by the end of the file surfaces as EndOfFile or, inside a
            # record header, as a struct.error with the file read to its end
            at_end = isinstance(exc, struct.error) and f.tell() >= p.stat().st_size
            if name == "EndOfFile" or "EndOfFile" in repr(exc) or at_end:
                if allow_truncated:
                    return
                raise RecordingError(
                    f"{p}: truncated MCAP (ends mid-record; the writer was killed?)"
                ) from None
            if name == "InvalidMagic":
                raise RecordingError(f"{p}: not an MCAP file (bad magic bytes)") from None
            raise RecordingError(f"{p}: corrupted MCAP: {exc}") from None


def _frame_from_payload(payload: Mapping[str, Any], direction: Direction, p: Path) -> RecordedFrame:
    try:
        return RecordedFrame(
            timestamp=float(payload["timestamp"]),
            arbitration_id=int(payload["id"]),
            data=bytes.fromhex(str(payload["data"])),
            is_extended=bool(payload.get("extended", False)),
            is_fd=bool(payload.get("fd", False)),
            direction=direction,
        )
    except (KeyError, TypeError, ValueError):
        raise RecordingError(f"{p}: corrupted MCAP: bad frame record {dict(payload)!r}") from None


def read_frames(
    path: str | Path,
    *,
    directions: Iterable[Direction] = ("rx", "tx"),
    allow_truncated: bool = False,
) -> Iterator[RecordedFrame]:
    """Frames of a recording: MCAP (``/can/rx``, ``/can/tx``) or any ``can.LogReader`` format."""
    p = Path(path)
    dirs = set(directions)
    if p.suffix.lower() == ".mcap":
        topics = [t for d, t in (("rx", TOPIC_CAN_RX), ("tx", TOPIC_CAN_TX)) if d in dirs]
        for topic, _, payload in iter_mcap_json(p, topics, allow_truncated=allow_truncated):
            yield _frame_from_payload(payload, "rx" if topic == TOPIC_CAN_RX else "tx", p)
        return
    yield from _read_can_log(p, dirs)


def _read_candump_log(p: Path, dirs: set[Direction]) -> Iterator[RecordedFrame]:
    """A candump ``.log``: lines that are no frame (``candump -d``'s DROPCOUNT) are skipped
    (counted by :class:`~semiactive.candump.CandumpReader`); a file with none is an error."""
    from semiactive.candump import CandumpReader

    try:
        with open(p, encoding="utf-8", errors="replace") as f:
            reader = CandumpReader(f)
            for msg in reader:
                if msg.is_error_frame or msg.is_remote_frame:
                    continue
                direction: Direction = "rx" if msg.is_rx else "tx"
                if direction in dirs:
                    yield RecordedFrame(
                        timestamp=float(msg.timestamp),
                        arbitration_id=int(msg.arbitration_id),
                        data=bytes(msg.data),
                        is_extended=bool(msg.is_extended_id),
                        is_fd=bool(msg.is_fd),
                        direction=direction,
                    )
    except OSError as exc:
        raise RecordingError(f"{p}: cannot read: {exc.strerror or exc}") from None
    if reader.frames == 0 and reader.skipped_lines:
        line, text = reader.first_skipped[0]
        raise RecordingError(f"{p}: not a candump log (line {line}: {text!r})")


def _read_can_log(p: Path, dirs: set[Direction]) -> Iterator[RecordedFrame]:
    import can

    _check_file(p)
    if p.suffix.lower() == ".log":
        yield from _read_candump_log(p, dirs)
        return
    try:
        reader = can.LogReader(str(p))
    except ValueError as exc:
        raise RecordingError(f"{p}: unsupported log format ({exc})") from None
    except Exception as exc:
        raise RecordingError(f"{p}: cannot open log: {exc}") from None
    try:
        for msg in reader:
            if msg.is_error_frame or msg.is_remote_frame:
                continue
            direction: Direction = "rx" if msg.is_rx else "tx"
            if direction not in dirs:
                continue
            yield RecordedFrame(
                timestamp=float(msg.timestamp),
                arbitration_id=int(msg.arbitration_id),
                data=bytes(msg.data),
                is_extended=bool(msg.is_extended_id),
                is_fd=bool(msg.is_fd),
                direction=direction,
            )
    except RecordingError:
        raise
    except Exception as exc:
        raise RecordingError(f"{p}: corrupted log: {exc}") from None
    finally:
        stop = getattr(reader, "stop", None)
        if stop is not None:
            stop()


def read_cycles(path: str | Path, *, allow_truncated: bool = False) -> Iterator[dict[str, Any]]:
    """Control-cycle records of an MCAP recording, with ``log_time_ns`` added."""
    for _, log_time, payload in iter_mcap_json(
        path, [TOPIC_CYCLE], allow_truncated=allow_truncated
    ):
        payload.setdefault("log_time_ns", log_time)
        yield payload


def read_events(path: str | Path, *, allow_truncated: bool = False) -> Iterator[dict[str, Any]]:
    """Event records of an MCAP recording, with ``log_time_ns`` added."""
    for _, log_time, payload in iter_mcap_json(
        path, [TOPIC_EVENTS], allow_truncated=allow_truncated
    ):
        payload.setdefault("log_time_ns", log_time)
        yield payload


def read_metadata(path: str | Path) -> dict[str, str]:
    """The ``semiactive`` metadata record of an MCAP recording (empty if absent)."""
    from mcap.exceptions import McapError
    from mcap.records import Metadata
    from mcap.stream_reader import StreamReader

    p = Path(path)
    _check_file(p)
    with open(p, "rb") as f:
        try:
            for record in StreamReader(f).records:
                if isinstance(record, Metadata) and record.name == "semiactive":
                    return dict(record.metadata)
        except (McapError, ValueError, EOFError) as exc:
            raise RecordingError(f"{p}: cannot read MCAP metadata: {exc}") from None
    return {}
