"""The recording format: MCAP files with Protobuf channels, and readers for them and CAN logs.

One run of the daemon (or of the offline simulation, which writes the same format) is one MCAP
file (profile ``semiactive``) with these channels. Format 2 (``format_version`` in the
``semiactive`` metadata record, written first) encodes them in Protobuf, with the message's
``FileDescriptorSet`` as each channel's schema, so Foxglove and the ``mcap`` CLI decode and plot
every field without this package (the .proto ships in the package:
``semiactive/recording/semiactive_log.proto``; the classes are :mod:`.schemas`):

==================  ===========================  ===============================================
``/can/rx``         ``semiactive.CanFrame``      every frame received: bus timestamp, id,
                                                 extended, remote (RTR), error, fd, brs, esi,
                                                 dlc, data
``/can/tx``         ``semiactive.CanFrame``      every frame sent
``/control/cycle``  ``semiactive.ControlCycle``  one per control cycle: :class:`CycleRecord`
                                                 (inputs, estimator outputs, alphas, force,
                                                 current, duty, mode, lateness)
``/events``         ``semiactive.Event``         mode transitions, faults, reloads: kind,
                                                 message, the other fields as a JSON object
``/status``         ``semiactive.Status``        the daemon's counters (status frame period)
==================  ===========================  ===============================================

Format 1 (the logs before issue 15) had the same topics (no ``/status``) as JSON records with
JSON schemas; the readers read both and return the same shapes. ``McapRecorder(...,
encoding="json")`` still writes format 1 (for the benchmark and the tests; the daemon writes
format 2). Float widths per field are chosen in the .proto (decoded CAN signals and estimator
states float32, time and commands float64): what is read back equals what was written to within
float32 rounding on those fields, far below one LSB of the CAN signals they come from.

A frame's bus timestamp [s] (``RecordedFrame.timestamp``) is, in format 2, the MCAP message's
``publish_time`` [ns] (what it is for: the time the message was on the bus; MCAP tools show it
as the message's publish time), and ``CanFrame.timestamp`` is absent; the field is written
only for a timestamp the nanoseconds would not give back bit for bit (<= 0, NaN, inf, finer
than 1 ns below ~1e7 s). The MCAP ``log_time`` is nanoseconds on the writer's clock. The
recorder is not thread-safe and not rate-limited: the daemon wraps it in its own queue and
writer thread (:mod:`semiactive.daemon.logwriter`), which also does the encoding.

Damaged files (issue 14 item 10): a SIGKILLed writer leaves a file without summary and footer,
cut anywhere. The readers (:mod:`.scan`, not ``mcap``'s own readers) read it record by record
and check every chunk's length, size and CRC. Without ``allow_truncated`` a file that is cut
short or damaged raises :class:`RecordingError` naming the file, what is wrong and at which
byte, after yielding what came before; with ``allow_truncated=True`` they yield the readable
prefix (every record before the first damaged chunk or record) and stop without an error.
:func:`inspect` never raises on a damaged file and says how much of it is readable. Nothing
else is raised (a fuzz test over truncated and bit-flipped files checks it).

Readers accept MCAP and every format ``can.LogReader`` knows (candump ``.log``, ``.asc``,
``.blf``, ``.csv``, ...). A file that cannot be read raises :class:`RecordingError` naming it.
"""

from __future__ import annotations

import dataclasses
import json
import os
import struct
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO, Literal

from semiactive.fileio import stat_regular
from semiactive.recording.records import (
    CYCLE_SCHEMA,
    OUTPUT_FIELDS,
    CornerOutputs,
    Corners4,
    CycleRecord,
    Direction,
    Estimates4,
    RecordedFrame,
    RecordingError,
)
from semiactive.recording.scan import METADATA_CRC_KEY, ChannelInfo, McapScan, metadata_crc
from semiactive.recording.schemas import (
    TOPIC_CAN_RX,
    TOPIC_CAN_TX,
    TOPIC_CYCLE,
    TOPIC_EVENTS,
    TOPIC_STATUS,
)

__all__ = [
    "CYCLE_SCHEMA",
    "FORMAT_VERSION",
    "OUTPUT_FIELDS",
    "PROFILE",
    "TOPIC_CAN_RX",
    "TOPIC_CAN_TX",
    "TOPIC_CYCLE",
    "TOPIC_EVENTS",
    "TOPIC_STATUS",
    "CornerOutputs",
    "Corners4",
    "CycleRecord",
    "Direction",
    "Estimates4",
    "LogInspection",
    "McapRecorder",
    "RecordedFrame",
    "RecordingError",
    "inspect",
    "iter_mcap_json",
    "read_cycles",
    "read_events",
    "read_frames",
    "read_frames_with_log_time",
    "read_metadata",
    "read_status",
]

PROFILE = "semiactive"
FORMAT_VERSION = "2"
KNOWN_FORMAT_VERSIONS = ("1", "2")
"""The ``format_version`` values this package reads; anything else is refused (issue 25 item
10: replay ran a log claiming format 99 or ``abc``)."""
"""The format written by default: ``2`` Protobuf channels; ``1`` JSON (read, and written on
request)."""

Encoding = Literal["protobuf", "json"]

CHUNK_BYTES = 256 * 1024
"""Default chunk size [bytes, uncompressed]: zstd compresses a chunk as one block, and
smaller chunks compress worse (format 2 at 64 KiB: ~5 % larger files)."""
CHUNK_SECONDS = 0.5
"""Default longest span of log time in one chunk [s]: a chunk is finished and the file flushed
when a message comes this long after the chunk's first, so a SIGKILLed writer loses at most
about this much of the run (the chunk being filled) whatever the data rate."""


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
_STATUS_SCHEMA = {"title": "semiactive.Status", "type": "object"}


def _compression() -> Any:
    from mcap.writer import CompressionType

    try:
        import zstandard  # noqa: F401

        return CompressionType.ZSTD
    except ImportError:  # pragma: no cover - zstandard is a dependency; stay usable without
        return CompressionType.NONE


class McapRecorder:
    """Writes one MCAP file in the format above. Not thread-safe; ``close()`` finishes the file.

    Chunks are written as they fill (``chunk_size`` bytes) or span ``chunk_seconds`` of log
    time, so a process killed mid-run leaves a file that :func:`read_frames` etc. read up to
    the last complete chunk with ``allow_truncated=True``. ``encoding="json"`` writes format 1
    (JSON). ``message_index=False`` leaves out the message indexes, statistics and summary
    offsets (smaller; Foxglove's indexed reader then refuses the file: docs/recording.md).
    """

    def __init__(
        self,
        path: str | Path,
        metadata: Mapping[str, str] | None = None,
        chunk_size: int = CHUNK_BYTES,
        *,
        encoding: Encoding = "protobuf",
        chunk_seconds: float = CHUNK_SECONDS,
        message_index: bool = True,
    ) -> None:
        from mcap.writer import IndexType, Writer

        from semiactive.recording import schemas

        if encoding not in ("protobuf", "json"):
            raise ValueError(f"unknown log encoding {encoding!r} (protobuf or json)")
        self.path = Path(path)
        self.encoding: Encoding = encoding
        self._file: BinaryIO = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        # every index mcap writes (docs/recording.md "Indexes"): Foxglove's indexed reader
        # (@mcap/core McapIndexedReader) refuses a chunk index without message indexes, and
        # the statistics record carries the per-channel counts tools show.
        # message_index=False: the chunk and metadata indexes only (what format 2 wrote before
        # issue 22; the benchmark's "before")
        index = (
            IndexType.ALL
            if encoding == "json" or message_index
            else IndexType.CHUNK | IndexType.METADATA
        )
        self._writer = Writer(
            self._file, chunk_size=chunk_size, compression=_compression(), index_types=index
        )
        self._writer.start(profile=PROFILE, library="semiactive")
        version = FORMAT_VERSION if encoding == "protobuf" else "1"
        meta = {k: str(v) for k, v in {**(metadata or {}), "format_version": version}.items()}
        meta[METADATA_CRC_KEY] = metadata_crc(meta)
        self._writer.add_metadata("semiactive", meta)
        self._channels: dict[str, int] = {}
        if encoding == "protobuf":
            for topic, cls in schemas.MESSAGES.items():
                name = cls.DESCRIPTOR.full_name
                sid = self._writer.register_schema(
                    name=name, encoding="protobuf", data=schemas.schema_data(cls)
                )
                self._channels[topic] = self._writer.register_channel(
                    topic=topic, message_encoding="protobuf", schema_id=sid
                )
        else:
            for topic, schema in (
                (TOPIC_CAN_RX, _FRAME_SCHEMA),
                (TOPIC_CAN_TX, _FRAME_SCHEMA),
                (TOPIC_CYCLE, CYCLE_SCHEMA),
                (TOPIC_EVENTS, _EVENT_SCHEMA),
                (TOPIC_STATUS, _STATUS_SCHEMA),
            ):
                sid = self._writer.register_schema(
                    name=str(schema["title"]),
                    encoding="jsonschema",
                    data=json.dumps(schema).encode(),
                )
                self._channels[topic] = self._writer.register_channel(
                    topic=topic, message_encoding="json", schema_id=sid
                )
        self._sequence = 0
        self._count_sequence = encoding == "json"
        self._chunk_ns = int(chunk_seconds * 1e9)
        self._chunk_start_ns: int | None = None
        self.closed = False

    @property
    def bytes_written(self) -> int:
        """Bytes on disk so far (chunks not yet flushed are not counted)."""
        return self._file.tell()

    def _add(
        self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None
    ) -> None:
        t0 = self._chunk_start_ns
        if t0 is None:
            self._chunk_start_ns = log_time_ns
        elif abs(log_time_ns - t0) >= self._chunk_ns:
            self._writer.flush()  # finish the chunk and hand it to the kernel (SIGKILL-safe)
            self._chunk_start_ns = log_time_ns
        # sequence 0 ("not used" in the MCAP spec): an increasing counter in every message
        # header defeats zstd's matching of the headers (~10 % of a format-2 file); loss is
        # counted by the writer (RunLog.dropped) and the frames' own counters
        if self._count_sequence:
            self._sequence += 1
        self._writer.add_message(
            channel_id=self._channels[topic],
            log_time=log_time_ns,
            publish_time=log_time_ns if publish_time_ns is None else publish_time_ns,
            sequence=self._sequence,
            data=data,
        )

    @staticmethod
    def _json(payload: Mapping[str, Any]) -> bytes:
        return json.dumps(payload, separators=(",", ":")).encode()

    def frame(
        self,
        direction: Direction,
        timestamp: float,
        arbitration_id: int,
        data: bytes,
        *,
        is_extended: bool = False,
        is_fd: bool = False,
        is_remote: bool = False,
        is_error: bool = False,
        bitrate_switch: bool = False,
        error_state_indicator: bool = False,
        dlc: int | None = None,
        log_time_ns: int | None = None,
    ) -> None:
        """Record one frame (``timestamp`` = bus timestamp [s]; ``dlc`` [bytes] defaults to
        ``len(data)``; a remote frame has no data and the requested length as ``dlc``)."""
        topic = TOPIC_CAN_RX if direction == "rx" else TOPIC_CAN_TX
        payload = bytes(data)
        length = len(payload) if dlc is None else int(dlc)
        t_ns = log_time_ns if log_time_ns is not None else int(timestamp * 1e9)
        if self.encoding == "protobuf":
            from semiactive.recording.schemas import CanFrame, timestamp_ns

            # the bus timestamp goes in the MCAP publish_time (the time the message was on
            # the bus), not in the message, when it reads back as the same float: ~8 % of a
            # log (a float64 of wall time per frame does not compress)
            bus_ns = timestamp_ns(timestamp)
            msg = CanFrame(
                timestamp=timestamp if bus_ns is None else None,
                id=arbitration_id,
                extended=is_extended,
                remote=is_remote,
                error=is_error,
                fd=is_fd,
                bitrate_switch=bitrate_switch,
                error_state_indicator=error_state_indicator,
                dlc=length,
                data=payload,
            )
            self._add(topic, msg.SerializeToString(), t_ns, bus_ns)
            return
        record = {
            "timestamp": timestamp,
            "id": arbitration_id,
            "data": payload.hex(),
            "dlc": length,
            "extended": is_extended,
            "fd": is_fd,
        }
        self._add(topic, self._json(record), t_ns)

    def message(self, direction: Direction, msg: Any, log_time_ns: int | None = None) -> None:
        """Record a ``can.Message`` (remote and error frames keep their flags)."""
        remote = bool(msg.is_remote_frame)
        self.frame(
            direction,
            float(msg.timestamp),
            int(msg.arbitration_id),
            b"" if remote else bytes(msg.data),
            is_extended=bool(msg.is_extended_id),
            is_fd=bool(msg.is_fd),
            is_remote=remote,
            is_error=bool(msg.is_error_frame),
            bitrate_switch=bool(msg.bitrate_switch),
            error_state_indicator=bool(msg.error_state_indicator),
            dlc=int(msg.dlc),
            log_time_ns=log_time_ns,
        )

    def cycle(self, record: CycleRecord | Mapping[str, Any], log_time_ns: int) -> None:
        """Record one control cycle: a :class:`CycleRecord`, or a mapping of (some of) its
        :meth:`~CycleRecord.as_json` keys. A key that is not a field raises ValueError."""
        if self.encoding == "protobuf":
            from semiactive.recording.schemas import encode_cycle

            self._add(TOPIC_CYCLE, encode_cycle(record), log_time_ns)
            return
        payload = record.as_json() if isinstance(record, CycleRecord) else record
        self._add(TOPIC_CYCLE, self._json(payload), log_time_ns)

    def event(self, kind: str, message: str, log_time_ns: int, **fields: Any) -> None:
        """Record an event (mode transition, fault, reload, ...)."""
        if self.encoding == "protobuf":
            from semiactive.recording.schemas import encode_event

            self._add(TOPIC_EVENTS, encode_event(kind, message, fields), log_time_ns)
            return
        self._add(
            TOPIC_EVENTS, self._json({"kind": kind, "message": message, **fields}), log_time_ns
        )

    def add_protobuf_channel(self, topic: str, schema_name: str, schema_data: bytes) -> None:
        """Register one more Protobuf channel (``schema_data``: its ``FileDescriptorSet``),
        written with :meth:`raw`; format 2 only. The readers here skip channels of schemas they
        do not know; other MCAP readers decode them from the schema."""
        if self.encoding != "protobuf":
            raise ValueError("extra Protobuf channels need format 2 (encoding='protobuf')")
        if topic in self._channels:
            raise ValueError(f"channel {topic} exists")
        sid = self._writer.register_schema(name=schema_name, encoding="protobuf", data=schema_data)
        self._channels[topic] = self._writer.register_channel(
            topic=topic, message_encoding="protobuf", schema_id=sid
        )

    def raw(
        self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None
    ) -> None:
        """Record an already encoded message on a channel of :meth:`add_protobuf_channel`."""
        self._add(topic, data, log_time_ns, publish_time_ns)

    def status(self, status: Mapping[str, Any], log_time_ns: int) -> None:
        """Record the daemon's counters (the fields of ``semiactive.Status``)."""
        if self.encoding == "protobuf":
            from semiactive.recording.schemas import encode_status

            self._add(TOPIC_STATUS, encode_status(status), log_time_ns)
            return
        self._add(TOPIC_STATUS, self._json(status), log_time_ns)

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

Decoder = Callable[[bytes, int, int], Any]
"""``decode(data, log_time_ns, publish_time_ns) -> value`` for the messages of one channel
(None: skip the message)."""
DecoderFor = Callable[[ChannelInfo], "tuple[str, Decoder] | None"]
"""``(kind, decoder)`` for a channel (kind ``json`` or ``protobuf``), None to skip it."""


def schemas_module() -> Any:
    """:mod:`.schemas` (imported on first use: the protobuf runtime is not needed to write
    format 1)."""
    from semiactive.recording import schemas

    return schemas


def _message_class(info: ChannelInfo) -> Any:
    """The Protobuf class of a format-2 channel (None: not one this package knows)."""
    if info.message_encoding != "protobuf":
        return None
    from semiactive.recording.schemas import BY_SCHEMA_NAME

    return BY_SCHEMA_NAME.get(info.schema_name)


def _check_regular(path: Path) -> os.stat_result:
    """A recording is a regular file: a FIFO made ``log info`` wait for a writer for ever and a
    device (``/dev/zero``) read as an "empty file" (issue 25 items 4 and 9)."""
    return stat_regular(path, "a recording", RecordingError)


def _check_file(path: Path) -> None:
    if _check_regular(path).st_size == 0:
        raise RecordingError(f"{path}: empty file")


def _raise_damage(scan: McapScan) -> None:
    why = scan.damage or "damaged"
    if scan.truncated:
        raise RecordingError(
            f"{scan.path}: truncated MCAP ({why}; the writer was killed?); "
            "what is before it reads with allow_truncated"
        )
    raise RecordingError(f"{scan.path}: corrupted MCAP ({why})")


def _iter_decoded(
    path: str | Path,
    topics: Iterable[str],
    decoder_for: DecoderFor,
    *,
    allow_truncated: bool,
) -> Iterator[Any]:
    """The messages on ``topics``, each decoded by the decoder ``decoder_for`` gives for its
    channel (those it decodes to None skipped). A message that does not decode counts as
    damage where it is (like a chunk failing its CRC). One loop over the scanner's chunks
    (lists of messages): a generator level per message is a fifth of reading a frame.
    """
    p = Path(path)
    _check_file(p)
    wanted = frozenset(topics)
    scan = McapScan(p, topics=wanted)
    plans: dict[int, tuple[str, str, Decoder] | None] = {}
    for batch in scan.message_batches():
        for channel_id, log_time, publish_time, data in batch:
            if channel_id in plans:
                plan = plans[channel_id]
            else:
                info = scan.channels[channel_id]
                dec = decoder_for(info) if info.topic in wanted else None
                plan = (info.topic, dec[0], dec[1]) if dec is not None else None
                plans[channel_id] = plan
            if plan is None:
                continue
            try:
                value = plan[2](data, log_time, publish_time)
            except Exception as exc:  # json/protobuf/our converters on a damaged payload
                if allow_truncated:
                    return
                raise RecordingError(
                    f"{p}: corrupted MCAP: undecodable {plan[1]} message on {plan[0]} "
                    f"({type(exc).__name__}: {exc})"
                ) from None
            if value is not None:
                yield value
    if scan.damage is not None and not allow_truncated:
        _raise_damage(scan)
    if not scan.data_end and scan.damage is None and not allow_truncated:
        _raise_damage(scan)  # a footer without a data-end record before it


def _json_object(data: bytes, log_time_ns: int, publish_time_ns: int) -> dict[str, Any]:
    value = json.loads(data)
    if not isinstance(value, dict):
        raise ValueError("a JSON record that is not an object")
    return value


def _json_shape_decoder(info: ChannelInfo) -> tuple[str, Decoder] | None:
    """A channel's messages as format 1's JSON records (format 2's converted)."""
    if info.message_encoding == "json":
        return "json", _json_object
    cls = _message_class(info)
    if cls is None:
        return None
    from semiactive.recording import schemas

    parse = cls.FromString
    topic = info.topic
    if topic in (TOPIC_CAN_RX, TOPIC_CAN_TX):
        return "protobuf", lambda data, log, pub: schemas.frame_dict(parse(data), pub)
    if topic == TOPIC_CYCLE:
        if cls is schemas.ControlCycle:  # the struct fast path; no log_time_ns key here
            return "protobuf", lambda data, log, pub: schemas.decode_cycle_dict(data)
        return "protobuf", lambda data, log, pub: schemas.cycle_dict(parse(data))
    if topic == TOPIC_EVENTS:
        return "protobuf", lambda data, log, pub: schemas.event_dict(parse(data))
    return "protobuf", lambda data, log, pub: schemas.status_dict(parse(data))


def iter_mcap_json(
    path: str | Path, topics: Iterable[str], *, allow_truncated: bool = False
) -> Iterator[tuple[str, int, dict[str, Any]]]:
    """Yield ``(topic, log_time_ns, payload)`` of the messages on ``topics``, in file order,
    each payload in format 1's JSON shape (format 2's Protobuf messages converted; frames' data
    in hex). Damage: see the module docstring."""

    def with_topic(info: ChannelInfo) -> tuple[str, Decoder] | None:
        dec = _json_shape_decoder(info)
        if dec is None:
            return None
        kind, decode = dec
        topic = info.topic
        return kind, lambda data, log, pub: (topic, log, decode(data, log, pub))

    yield from _iter_decoded(path, topics, with_topic, allow_truncated=allow_truncated)


def _frame_from_payload(payload: Mapping[str, Any], direction: Direction) -> RecordedFrame:
    data = bytes.fromhex(str(payload["data"]))
    dlc = payload.get("dlc")
    return RecordedFrame(
        timestamp=float(payload["timestamp"]),
        arbitration_id=int(payload["id"]),
        data=data,
        is_extended=bool(payload.get("extended", False)),
        is_fd=bool(payload.get("fd", False)),
        direction=direction,
        dlc=int(dlc) if dlc is not None and int(dlc) != len(data) else None,
    )


_FRAME_FIELDS = (
    "timestamp",
    "arbitration_id",
    "data",
    "is_extended",
    "is_fd",
    "direction",
    "is_remote",
    "is_error",
    "dlc",
    "bitrate_switch",
    "error_state_indicator",
)
if tuple(f.name for f in dataclasses.fields(RecordedFrame)) != _FRAME_FIELDS:  # pragma: no cover
    raise ImportError("RecordedFrame's fields changed: update _FrameBuilder")


class _FrameBuilder:
    """Builds a :class:`RecordedFrame` at a third of the cost of its own ``__init__`` (a frozen
    dataclass sets every field through ``object.__setattr__``): a plain class with the same
    slots, filled positionally, whose instance then becomes a RecordedFrame by ``__class__``
    assignment (allowed between classes of the same slot layout). What comes out is an
    ordinary RecordedFrame: frozen, same equality and hash (a test checks)."""

    __slots__ = RecordedFrame.__slots__

    def __init__(
        self,
        timestamp: float,
        arbitration_id: int,
        data: bytes,
        is_extended: bool,
        is_fd: bool,
        direction: Direction,
        is_remote: bool,
        is_error: bool,
        dlc: int | None,
        bitrate_switch: bool,
        error_state_indicator: bool,
    ) -> None:
        self.timestamp = timestamp
        self.arbitration_id = arbitration_id
        self.data = data
        self.is_extended = is_extended
        self.is_fd = is_fd
        self.direction = direction
        self.is_remote = is_remote
        self.is_error = is_error
        self.dlc = dlc
        self.bitrate_switch = bitrate_switch
        self.error_state_indicator = error_state_indicator


def _frame_decoder(info: ChannelInfo) -> tuple[str, Decoder] | None:
    direction: Direction = "rx" if info.topic == TOPIC_CAN_RX else "tx"
    if info.message_encoding == "json":
        return "json", lambda data, log, pub: _frame_from_payload(json.loads(data), direction)
    cls = _message_class(info)
    if cls is None:
        return None
    if cls is not schemas_module().CanFrame:
        return None
    fast = schemas_module()._fast_frame_fields
    library = schemas_module().frame_fields
    errors = (IndexError, ValueError, struct.error)
    ns_per_s = 1_000_000_000

    def decode(data: bytes, log_time_ns: int, publish_time_ns: int) -> RecordedFrame:
        # schemas.frame_fields inlined (a call less per frame)
        try:
            got = fast(data)
        except errors:
            got = None
        ts, ident, ext, rtr, err, fd, brs, esi, dlc, payload = library(data) if got is None else got
        fr: Any = _FrameBuilder(
            publish_time_ns / ns_per_s if ts is None else ts,
            ident,
            payload,
            ext,
            fd,
            direction,
            rtr,
            err,
            dlc if dlc != len(payload) else None,
            brs,
            esi,
        )
        fr.__class__ = RecordedFrame
        frame: RecordedFrame = fr
        return frame

    return "protobuf", decode


def read_frames(
    path: str | Path,
    *,
    directions: Iterable[Direction] = ("rx", "tx"),
    allow_truncated: bool = False,
    include_error_frames: bool = False,
) -> Iterator[RecordedFrame]:
    """Frames of a recording: MCAP (``/can/rx``, ``/can/tx``) or any ``can.LogReader`` format.

    Data and remote (RTR) frames are yielded; error frames only with ``include_error_frames``
    (they report the bus state, not a message)."""
    p = Path(path)
    dirs = set(directions)
    if p.suffix.lower() == ".mcap":
        topics = [t for d, t in (("rx", TOPIC_CAN_RX), ("tx", TOPIC_CAN_TX)) if d in dirs]
        frames: Iterator[RecordedFrame] = _iter_decoded(
            p, topics, _frame_decoder, allow_truncated=allow_truncated
        )
        if include_error_frames:
            yield from frames
        else:
            yield from (fr for fr in frames if not fr.is_error)
        return
    yield from _read_can_log(p, dirs, include_error_frames)


def read_frames_with_log_time(
    path: str | Path,
    *,
    directions: Iterable[Direction] = ("rx", "tx"),
    allow_truncated: bool = False,
    include_error_frames: bool = False,
) -> Iterator[tuple[RecordedFrame, int | None]]:
    """:func:`read_frames` with each frame's MCAP ``log_time`` [ns] (None for a log of another
    format): the time of a sent frame, which has no bus timestamp of its own in the log (the
    daemon logs it as it hands it to the kernel, with ``timestamp`` 0)."""
    p = Path(path)
    dirs = set(directions)
    if p.suffix.lower() != ".mcap":
        for fr in _read_can_log(p, dirs, include_error_frames):
            yield fr, None
        return

    def timed(info: ChannelInfo) -> tuple[str, Decoder] | None:
        dec = _frame_decoder(info)
        if dec is None:
            return None
        kind, decode = dec
        return kind, lambda data, log, pub: (decode(data, log, pub), log)

    topics = [t for d, t in (("rx", TOPIC_CAN_RX), ("tx", TOPIC_CAN_TX)) if d in dirs]
    pairs: Iterator[tuple[RecordedFrame, int]] = _iter_decoded(
        p, topics, timed, allow_truncated=allow_truncated
    )
    for pair in pairs:
        if include_error_frames or not pair[0].is_error:
            yield pair


def _read_can_log(p: Path, dirs: set[Direction], include_error: bool) -> Iterator[RecordedFrame]:
    import can

    _check_file(p)
    if p.suffix.lower() == ".log":
        yield from _read_candump_log(p, dirs, include_error)
        return
    try:
        reader = can.LogReader(str(p))
    except ValueError as exc:
        raise RecordingError(f"{p}: unsupported log format ({exc})") from None
    except Exception as exc:
        raise RecordingError(f"{p}: cannot open log: {exc}") from None
    try:
        yield from _recorded_frames(reader, dirs, include_error)
    except RecordingError:
        raise
    except Exception as exc:
        raise RecordingError(f"{p}: corrupted log: {exc}") from None
    finally:
        stop = getattr(reader, "stop", None)
        if stop is not None:
            stop()


def _read_candump_log(
    p: Path, dirs: set[Direction], include_error: bool
) -> Iterator[RecordedFrame]:
    """A candump ``.log``: lines that are no frame (``candump -d``'s DROPCOUNT) are skipped
    (counted by :class:`~semiactive.candump.CandumpReader`); a file with none is an error."""
    from semiactive.candump import CandumpReader

    try:
        with open(p, encoding="utf-8", errors="replace") as f:
            reader = CandumpReader(f)
            yield from _recorded_frames(reader, dirs, include_error)
    except OSError as exc:
        raise RecordingError(f"{p}: cannot read: {exc.strerror or exc}") from None
    if reader.frames == 0 and reader.skipped_lines:
        line, text = reader.first_skipped[0]
        raise RecordingError(f"{p}: not a candump log (line {line}: {text!r})")


def _recorded_frames(
    messages: Iterable[Any], dirs: set[Direction], include_error: bool
) -> Iterator[RecordedFrame]:
    for msg in messages:
        if msg.is_error_frame and not include_error:
            continue
        direction: Direction = "rx" if msg.is_rx else "tx"
        if direction not in dirs:
            continue
        remote = bool(msg.is_remote_frame)
        data = b"" if remote else bytes(msg.data)
        yield RecordedFrame(
            timestamp=float(msg.timestamp),
            arbitration_id=int(msg.arbitration_id),
            data=data,
            is_extended=bool(msg.is_extended_id),
            is_fd=bool(msg.is_fd),
            direction=direction,
            is_remote=remote,
            is_error=bool(msg.is_error_frame),
            dlc=int(msg.dlc) if int(msg.dlc) != len(data) else None,
            bitrate_switch=bool(msg.bitrate_switch),
            error_state_indicator=bool(msg.error_state_indicator),
        )


def _cycle_decoder_for(cls: Any) -> Decoder:
    from semiactive.recording import schemas

    if cls is schemas.ControlCycle:  # the struct fast path (falls back to the library)
        fast = schemas._fast_cycle_dict
        library = schemas.decode_cycle_dict
        errors = (IndexError, ValueError, struct.error)

        def decode(data: bytes, log_time_ns: int, publish_time_ns: int) -> dict[str, Any]:
            # schemas.decode_cycle_dict inlined (a call less per cycle)
            try:
                rec = fast(data)
            except errors:
                rec = None
            if rec is None:
                rec = library(data)  # the library's decoding, or its error
            rec["log_time_ns"] = log_time_ns  # not a field of ControlCycle
            return rec

        return decode
    parse = cls.FromString
    return lambda data, log, pub: {**schemas.cycle_dict(parse(data)), "log_time_ns": log}


def _json_cycle(data: bytes, log_time_ns: int, publish_time_ns: int) -> dict[str, Any]:
    rec = _json_object(data, log_time_ns, publish_time_ns)
    rec.setdefault("log_time_ns", log_time_ns)
    return rec


def _cycle_decoder(info: ChannelInfo) -> tuple[str, Decoder] | None:
    if info.message_encoding == "json":
        return "json", _json_cycle
    cls = _message_class(info)
    return None if cls is None else ("protobuf", _cycle_decoder_for(cls))


def read_cycles(path: str | Path, *, allow_truncated: bool = False) -> Iterator[dict[str, Any]]:
    """Control-cycle records of an MCAP recording (the :meth:`CycleRecord.as_json` shape), with
    ``log_time_ns`` added."""
    return _iter_decoded(path, [TOPIC_CYCLE], _cycle_decoder, allow_truncated=allow_truncated)


def read_events(path: str | Path, *, allow_truncated: bool = False) -> Iterator[dict[str, Any]]:
    """Event records of an MCAP recording (``{kind, message, **fields}``), with
    ``log_time_ns`` added."""
    for _, log_time, payload in iter_mcap_json(
        path, [TOPIC_EVENTS], allow_truncated=allow_truncated
    ):
        payload.setdefault("log_time_ns", log_time)
        yield payload


def read_status(path: str | Path, *, allow_truncated: bool = False) -> Iterator[dict[str, Any]]:
    """``/status`` records of an MCAP recording (none in format 1), with ``log_time_ns``."""
    for _, log_time, payload in iter_mcap_json(
        path, [TOPIC_STATUS], allow_truncated=allow_truncated
    ):
        payload.setdefault("log_time_ns", log_time)
        yield payload


def read_metadata(path: str | Path) -> dict[str, str]:
    """The ``semiactive`` metadata record of an MCAP recording (empty if absent or if the file
    is damaged before it)."""
    p = Path(path)
    _check_file(p)
    scan = McapScan(p)
    for _ in scan.messages():
        if "semiactive" in scan.metadata or scan.metadata_damage:
            break
    if scan.metadata_damage:
        raise RecordingError(f"{p}: {scan.metadata_damage}: its config and inputs are not trusted")
    meta = dict(scan.metadata.get("semiactive", {}))
    version = meta.get("format_version")
    if version is not None and version not in KNOWN_FORMAT_VERSIONS:
        raise RecordingError(f"{p}: {_unknown_version(version)}")
    meta.pop(METADATA_CRC_KEY, None)
    return meta


def _unknown_version(version: str) -> str:
    return (
        f"format_version {version!r} is not one this semiactive reads "
        f"({', '.join(KNOWN_FORMAT_VERSIONS)}): a newer writer, or a damaged record"
    )


# ---------------------------------------------------------------------------------------------
# Inspection


@dataclass
class LogInspection:
    """What :func:`inspect` found in one MCAP file (damaged or not)."""

    path: Path
    format_version: str
    """``format_version`` of the metadata (``1`` JSON, ``2`` Protobuf; ``""`` if unreadable)."""
    summary_present: bool
    """The writer finished the file (data end, summary, footer): False after a SIGKILL."""
    truncated: bool
    """Not everything in the file is readable (cut short, or a damaged record)."""
    bytes_total: int
    bytes_readable: int
    """Bytes up to the end of the last record read whole."""
    channels: dict[str, int]
    """Topic -> messages readable (every channel seen, also those with none)."""
    start_ns: int | None
    """Earliest log time of a readable message [ns] (None: no message)."""
    end_ns: int | None
    metadata: dict[str, str]
    """The ``semiactive`` metadata record (empty if unreadable)."""
    damage: str | None = None
    """What is wrong and at which byte (None: nothing)."""
    undecodable: dict[str, int] = field(default_factory=dict)
    """Topic -> messages whose payload does not decode with the channel's schema."""

    @property
    def bytes_lost(self) -> int:
        """Bytes after the readable prefix (a killed writer's last, unfinished chunk)."""
        return self.bytes_total - self.bytes_readable

    @property
    def messages(self) -> int:
        return sum(self.channels.values())

    def describe(self) -> str:
        """One line for a person."""
        state = (
            "complete"
            if not self.truncated and self.summary_present
            else f"DAMAGED: {self.damage}"
            if self.damage
            else "no summary"
        )
        span = (
            f", {(self.end_ns - self.start_ns) / 1e9:.3f} s"
            if self.start_ns is not None and self.end_ns is not None
            else ""
        )
        return (
            f"{self.path}: format {self.format_version or '?'}, {self.messages} messages{span}, "
            f"{self.bytes_readable} of {self.bytes_total} bytes readable "
            f"({self.bytes_lost} lost); {state}"
        )


def inspect(path: str | Path) -> LogInspection:
    """Read an MCAP file as far as it goes and report what is there and what is lost.

    Never raises on a damaged file (cut short, bit-flipped, without summary): only
    :class:`RecordingError` for a file that is missing, a directory or not an MCAP file at all.
    Every message payload is decoded (counted in :attr:`LogInspection.undecodable` if it does
    not decode; a damaged payload inside a chunk whose CRC checks is rare but possible).
    """
    p = Path(path)
    _check_regular(p)
    scan = McapScan(p)
    counts: dict[str, int] = {}
    bad: dict[str, int] = {}
    decoders: dict[int, Decoder | None] = {}
    start: int | None = None
    end: int | None = None
    for channel_id, log_time, publish_time, data in scan.messages():
        info = scan.channels[channel_id]
        if channel_id not in decoders:
            dec = _json_shape_decoder(info)
            decoders[channel_id] = dec[1] if dec else None
        decode = decoders[channel_id]
        if decode is not None:
            try:
                decode(data, log_time, publish_time)
            except Exception:  # counted: the payload does not match its schema
                bad[info.topic] = bad.get(info.topic, 0) + 1
                continue
        counts[info.topic] = counts.get(info.topic, 0) + 1
        start = log_time if start is None or log_time < start else start
        end = log_time if end is None or log_time > end else end
    for info in scan.channels.values():
        counts.setdefault(info.topic, 0)
    meta = dict(scan.metadata.get("semiactive", {}))
    meta.pop(METADATA_CRC_KEY, None)
    version = meta.get("format_version")
    # the metadata is the config, map and DBC a replay runs: a damaged or unknown one is damage
    meta_damage = scan.metadata_damage or (
        _unknown_version(version)
        if version is not None and version not in KNOWN_FORMAT_VERSIONS
        else None
    )
    damage = scan.damage or meta_damage
    if damage is None and not scan.summary_present:
        damage = f"no summary (ends after byte {scan.readable_end})"
    return LogInspection(
        path=p,
        format_version=meta.get("format_version", ""),
        summary_present=scan.summary_present,
        truncated=scan.damage is not None or bool(bad) or meta_damage is not None,
        bytes_total=scan.bytes_total,
        bytes_readable=scan.readable_end,
        channels=counts,
        start_ns=start,
        end_ns=end,
        metadata=meta,
        damage=damage,
        undecodable=bad,
    )
