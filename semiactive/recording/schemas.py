"""The Protobuf channels of a format-2 log: message classes, MCAP schemas, encoders, decoders.

The messages are defined in ``semiactive_log.proto`` (shipped in the package, next to this
module); ``semiactive_log_pb2`` is generated from it (``make protos``; a test checks that the
committed module matches the .proto). Each channel's MCAP schema is the ``FileDescriptorSet``
of its message (built by ``mcap-protobuf-support``), so Foxglove and ``mcap cat`` decode every
field without this package.

:data:`MESSAGES` maps each topic to its message class (for the live view and the log tools).
The ``*_dict`` decoders give the mappings :mod:`semiactive.recording`'s readers return (the
same shapes as format 1's JSON records).
"""

from __future__ import annotations

import json
import math
import struct
from collections.abc import Mapping
from typing import Any

from google.protobuf.message import Message

from semiactive.recording import semiactive_log_pb2 as pb
from semiactive.recording.records import OUTPUT_FIELDS, CornerOutputs, CycleRecord

TOPIC_CAN_RX = "/can/rx"
TOPIC_CAN_TX = "/can/tx"
TOPIC_CYCLE = "/control/cycle"
TOPIC_EVENTS = "/events"
TOPIC_STATUS = "/status"

CanFrame = pb.CanFrame
ControlCycle = pb.ControlCycle
CornerOutputsMessage = pb.CornerOutputs
Event = pb.Event
Status = pb.Status

MESSAGES: dict[str, type[Message]] = {
    TOPIC_CAN_RX: CanFrame,
    TOPIC_CAN_TX: CanFrame,
    TOPIC_CYCLE: ControlCycle,
    TOPIC_EVENTS: Event,
    TOPIC_STATUS: Status,
}
"""The message class of each channel of a format-2 log."""

BY_SCHEMA_NAME: dict[str, type[Message]] = {
    cls.DESCRIPTOR.full_name: cls for cls in (CanFrame, ControlCycle, Event, Status)
}
"""Message classes by their full Protobuf name (the MCAP schema name)."""

_NAN = math.nan
_SCALAR_CYCLE_FIELDS = (
    "cycle",
    "t",
    "mode",
    "heave_accel",
    "roll_rate",
    "pitch_rate",
    "sent",
    "lateness_us",
    "missed",
    "sync_cycle",
    "exec_us",
)
_CORNER_CYCLE_FIELDS = ("failsafe", "travel_in", "current", "duty")
_CYCLE_KEYS = frozenset(_SCALAR_CYCLE_FIELDS + _CORNER_CYCLE_FIELDS + OUTPUT_FIELDS)


def schema_data(cls: type[Message]) -> bytes:
    """The MCAP schema of a message class: its serialized ``FileDescriptorSet``."""
    from mcap_protobuf.schema import build_file_descriptor_set

    return bytes(build_file_descriptor_set(cls).SerializeToString())


def _nan_for_none(values: Any) -> list[float]:
    return [_NAN if v is None else v for v in values]


def _none_for_nan(values: Any) -> list[float | None]:
    # x != x: NaN (an estimate that was not finite), read back as None like format 1's null
    return [None if x != x else x for x in values]


def cycle_message(record: CycleRecord | Mapping[str, Any]) -> Any:
    """A :class:`CycleRecord` (or its :meth:`~CycleRecord.as_json` mapping, any subset of its
    keys) as a ``ControlCycle`` message. Raises ValueError for a key that is not a field."""
    if isinstance(record, CycleRecord):
        out = record.outputs
        outputs = (
            None
            if out is None
            else pb.CornerOutputs(
                sprung_accel=_nan_for_none(out.sprung_accel),
                travel=_nan_for_none(out.travel),
                sprung_velocity=_nan_for_none(out.sprung_velocity),
                rattle_velocity=_nan_for_none(out.rattle_velocity),
                rattle_accel=_nan_for_none(out.rattle_accel),
                unsprung_velocity=_nan_for_none(out.unsprung_velocity),
                unsprung_accel=_nan_for_none(out.unsprung_accel),
                tire_force=_nan_for_none(out.tire_force),
                alpha_f=_nan_for_none(out.alpha_f),
                alpha_s=_nan_for_none(out.alpha_s),
                alpha=_nan_for_none(out.alpha),
                force_demand=_nan_for_none(out.force_demand),
            )
        )
        return pb.ControlCycle(
            cycle=record.cycle,
            t=record.t,
            mode=record.mode,
            failsafe=record.failsafe,
            heave_accel=record.heave_accel,
            roll_rate=record.roll_rate,
            pitch_rate=record.pitch_rate,
            travel_in=record.travel_in,
            current=record.current,
            duty=record.duty,
            sent=record.sent,
            lateness_us=record.lateness_us,
            missed=record.missed,
            sync_cycle=record.sync_cycle,
            exec_us=record.exec_us,
            outputs=outputs,
        )
    unknown = set(record) - _CYCLE_KEYS
    if unknown:
        raise ValueError(f"not fields of a cycle record: {', '.join(sorted(unknown))}")
    top = {k: v for k, v in record.items() if k not in OUTPUT_FIELDS}
    outs = {k: _nan_for_none(v) for k, v in record.items() if k in OUTPUT_FIELDS}
    msg = pb.ControlCycle(**top)
    if outs:
        msg.outputs.CopyFrom(pb.CornerOutputs(**outs))
    return msg


def encode_cycle(record: CycleRecord | Mapping[str, Any]) -> bytes:
    """The serialized ``ControlCycle`` of a record (see :func:`cycle_message`).

    A :class:`CycleRecord` (what the daemon logs every cycle) is written by
    :func:`_encode_cycle_record`, which packs the Protobuf wire format with ``struct`` in one
    pass: building the message through the library costs ~2x more CPU (one Python-to-C call
    per field and per element). Anything it does not cover (a per-corner tuple that is not 4
    long, a value out of float32 range, ...) goes through the library; a test checks that both
    give the same message."""
    if isinstance(record, CycleRecord):
        try:
            return _encode_cycle_record(record)
        except (OverflowError, struct.error, TypeError, ValueError):
            pass  # the library's encoding (or its error) below
    return bytes(cycle_message(record).SerializeToString())


# Protobuf wire format (protobuf.dev/programming-guides/encoding): tag = field << 3 | type,
# type 0 varint, 1 fixed64, 2 length-delimited (packed repeated, strings, messages), 5 fixed32.
_F32 = struct.Struct("<f")
_F64 = struct.Struct("<d")
_F4 = struct.Struct("<4f")
_D4 = struct.Struct("<4d")
_B4 = struct.Struct("<4?")
_OUTPUTS = struct.Struct("<" + "BB4f" * len(OUTPUT_FIELDS))
_OUTPUT_TAGS = tuple(((i + 1) << 3 | 2, 16) for i in range(len(OUTPUT_FIELDS)))
_OUTPUT_TAG_BYTES = tuple(tag for tag, _ in _OUTPUT_TAGS)
_LEN16 = (16,) * len(OUTPUT_FIELDS)
_OUTPUTS_HEAD = bytes((16 << 3 | 2) | 0x80) + b"\x01" + bytes((_OUTPUTS.size,))
if _OUTPUTS.size >= 0x80:  # the length varint is two bytes
    _OUTPUTS_HEAD = bytes((0x82, 0x01, _OUTPUTS.size & 0x7F | 0x80, _OUTPUTS.size >> 7))


def _varint(n: int) -> bytes:
    if n < 0:
        raise ValueError("negative value for an unsigned field")
    if n < 0x80:
        return bytes((n,))
    out = bytearray()
    while n >= 0x80:
        out.append(n & 0x7F | 0x80)
        n >>= 7
    out.append(n)
    return bytes(out)


def _four(values: Any) -> Any:
    return tuple(_NAN if v is None else v for v in values) if None in values else values


def _encode_cycle_record(r: CycleRecord) -> bytes:
    """``ControlCycle`` wire bytes of a record (fields in number order, per-corner arrays
    packed, defaults omitted as the library does except ``t`` and ``exec_us``, written always:
    one test less per record, and -0.0 is not a default)."""
    parts: list[bytes] = []
    add = parts.append
    if r.cycle:
        add(b"\x08" + _varint(r.cycle))
    add(b"\x11" + _F64.pack(r.t))  # always (a -0.0 is not a default): zero is rare
    if r.mode:
        mode = r.mode.encode()
        add(b"\x1a" + _varint(len(mode)) + mode)
    add(b"\x22\x04" + _B4.pack(*r.failsafe))
    if r.heave_accel is not None:
        add(b"\x2d" + _F32.pack(r.heave_accel))
    if r.roll_rate is not None:
        add(b"\x35" + _F32.pack(r.roll_rate))
    if r.pitch_rate is not None:
        add(b"\x3d" + _F32.pack(r.pitch_rate))
    add(b"\x42\x10" + _F4.pack(*r.travel_in))
    add(b"\x4a\x20" + _D4.pack(*r.current))
    add(b"\x52\x20" + _D4.pack(*r.duty))
    if r.sent:
        add(b"\x58\x01")
    if r.lateness_us is not None:
        add(b"\x65" + _F32.pack(r.lateness_us))
    if r.missed:
        add(b"\x68" + _varint(r.missed))
    if r.sync_cycle is not None:
        add(b"\x70" + _varint(r.sync_cycle))
    add(b"\x7d" + _F32.pack(r.exec_us))
    out = r.outputs
    if out is not None:
        (t1, t2, t3, t4, t5, t6, t7, t8, t9, t10, t11, t12) = _OUTPUT_TAGS
        add(_OUTPUTS_HEAD)
        add(
            _OUTPUTS.pack(
                *t1, *_four(out.sprung_accel),
                *t2, *_four(out.travel),
                *t3, *_four(out.sprung_velocity),
                *t4, *_four(out.rattle_velocity),
                *t5, *_four(out.rattle_accel),
                *t6, *_four(out.unsprung_velocity),
                *t7, *_four(out.unsprung_accel),
                *t8, *_four(out.tire_force),
                *t9, *_four(out.alpha_f),
                *t10, *_four(out.alpha_s),
                *t11, *_four(out.alpha),
                *t12, *_four(out.force_demand),
            )
        )  # fmt: skip
    return b"".join(parts)


def cycle_dict(msg: Any) -> dict[str, Any]:
    """A ``ControlCycle`` as the mapping :meth:`CycleRecord.as_json` gives (lists for the
    per-corner tuples, None for absent values, output keys only when the step ran)."""
    has = msg.HasField
    rec: dict[str, Any] = {
        "cycle": msg.cycle,
        "t": msg.t,
        "mode": msg.mode,
        "failsafe": list(msg.failsafe),
        "heave_accel": msg.heave_accel if has("heave_accel") else None,
        "roll_rate": msg.roll_rate if has("roll_rate") else None,
        "pitch_rate": msg.pitch_rate if has("pitch_rate") else None,
        "travel_in": list(msg.travel_in),
        "current": list(msg.current),
        "duty": list(msg.duty),
        "sent": msg.sent,
        "lateness_us": msg.lateness_us if has("lateness_us") else None,
        "missed": msg.missed,
        "sync_cycle": msg.sync_cycle if has("sync_cycle") else None,
        "exec_us": msg.exec_us,
    }
    if has("outputs"):
        out = msg.outputs
        # the usual layout (every output four floats): one struct.unpack of the submessage's
        # bytes instead of twelve repeated-field containers (~1 us each)
        raw = out.SerializeToString()
        packed = _OUTPUTS.unpack(raw) if len(raw) == _OUTPUTS.size else None
        if packed is not None and packed[0::6] == _OUTPUT_TAG_BYTES and packed[1::6] == _LEN16:
            at = 2
            for name in OUTPUT_FIELDS:
                values: list[Any] = list(packed[at : at + 4])
                at += 6
                total = sum(values)
                if total != total:  # a NaN among them (or inf - inf): None where not finite
                    values = _none_for_nan(values)
                rec[name] = values
        else:
            for name in OUTPUT_FIELDS:
                rec[name] = _none_for_nan(getattr(out, name))
    return rec


def cycle_record(msg: Any) -> CycleRecord:
    """A ``ControlCycle`` back as a :class:`CycleRecord`."""
    d = cycle_dict(msg)
    outputs = (
        CornerOutputs(*(tuple(d[name]) for name in OUTPUT_FIELDS))
        if msg.HasField("outputs")
        else None
    )
    return CycleRecord(
        cycle=d["cycle"],
        t=d["t"],
        mode=d["mode"],
        failsafe=tuple(d["failsafe"]),
        heave_accel=d["heave_accel"],
        roll_rate=d["roll_rate"],
        pitch_rate=d["pitch_rate"],
        travel_in=tuple(d["travel_in"]),
        current=tuple(d["current"]),
        duty=tuple(d["duty"]),
        sent=d["sent"],
        lateness_us=d["lateness_us"],
        missed=d["missed"],
        sync_cycle=d["sync_cycle"],
        exec_us=d["exec_us"],
        outputs=outputs,
    )


def encode_event(kind: str, message: str, fields: Mapping[str, Any]) -> bytes:
    """An ``Event``: the other fields as a JSON object (non-JSON values as their str); ``{}``
    when there are none, as the .proto says (every ``fields_json`` parses as an object)."""
    extra = json.dumps(dict(fields), separators=(",", ":"), default=str)
    return bytes(pb.Event(kind=kind, message=message, fields_json=extra).SerializeToString())


def event_dict(msg: Any) -> dict[str, Any]:
    """An ``Event`` as format 1's record: ``{kind, message, **fields}``. Raises ValueError if
    its ``fields_json`` is not a JSON object."""
    rec: dict[str, Any] = {"kind": msg.kind, "message": msg.message}
    if msg.fields_json:
        extra = json.loads(msg.fields_json)
        if not isinstance(extra, dict):
            raise ValueError("event fields_json is not a JSON object")
        for k, v in extra.items():
            rec.setdefault(k, v)
    return rec


_STATUS_COUNTERS = tuple(
    f.name for f in pb.Status.DESCRIPTOR.fields if f.name not in ("mode", "rejections")
)


def encode_status(status: Mapping[str, Any]) -> bytes:
    """A ``Status`` from a mapping of its fields (``rejections``: ``{"MESSAGE:reason": n}``).
    Raises ValueError for a key that is not a field."""
    unknown = set(status) - {"mode", "rejections", *_STATUS_COUNTERS}
    if unknown:
        raise ValueError(f"not fields of a status record: {', '.join(sorted(unknown))}")
    return bytes(pb.Status(**status).SerializeToString())


def status_dict(msg: Any) -> dict[str, Any]:
    """A ``Status`` as a mapping of its fields."""
    rec: dict[str, Any] = {"mode": msg.mode}
    for name in _STATUS_COUNTERS:
        rec[name] = getattr(msg, name)
    rec["rejections"] = dict(msg.rejections)
    return rec


_NS_PER_S = 1_000_000_000
_MAX_TIMESTAMP_S = 1.8e10  # 2^64 ns is 1.8447e10 s


def timestamp_ns(timestamp: float) -> int | None:
    """A bus timestamp [s] as the integer nanoseconds MCAP's ``publish_time`` holds, chosen so
    that :func:`timestamp_from_ns` gives the same float64 back; None when none does (<= 0,
    NaN, inf, past 2^64 ns, or a value finer than 1 ns): the frame then carries it in its
    ``timestamp`` field. Python's int / int is correctly rounded, so the ns nearest the float's
    exact value reads back as that float whenever a float64 step there is over 2 ns."""
    if not 0.0 < timestamp < _MAX_TIMESTAMP_S:
        return None
    num, den = timestamp.as_integer_ratio()
    ns = (num * _NS_PER_S + den // 2) // den
    return ns if ns / _NS_PER_S == timestamp else None


def timestamp_from_ns(publish_time_ns: int) -> float:
    """The bus timestamp [s] a ``publish_time`` [ns] holds (see :func:`timestamp_ns`)."""
    return publish_time_ns / _NS_PER_S


def frame_timestamp(msg: Any, publish_time_ns: int) -> float:
    """A ``CanFrame``'s bus timestamp [s]: its ``timestamp`` field if present, else the MCAP
    message's ``publish_time``."""
    if msg.HasField("timestamp"):
        return float(msg.timestamp)
    return publish_time_ns / _NS_PER_S


def frame_dict(msg: Any, publish_time_ns: int) -> dict[str, Any]:
    """A ``CanFrame`` as format 1's JSON record (``data`` in hex) plus the flags it adds; the
    bus timestamp from the field or the message's ``publish_time`` [ns]."""
    return {
        "timestamp": msg.timestamp if msg.HasField("timestamp") else publish_time_ns / _NS_PER_S,
        "id": msg.id,
        "data": msg.data.hex(),
        "dlc": msg.dlc,
        "extended": msg.extended,
        "fd": msg.fd,
        "remote": msg.remote,
        "error": msg.error,
        "bitrate_switch": msg.bitrate_switch,
        "error_state_indicator": msg.error_state_indicator,
    }


# ---- decoding without the library (the readers' fast paths) ---------------------------------
#
# The readers build one dict per cycle and one RecordedFrame per frame; going through the
# library's message (FromString, then one attribute or repeated-container access per field,
# ~1 us per container) costs more than the dict. The fast decoders below read the wire bytes
# with ``struct`` when they are laid out as the writers here (and the library) lay them out:
# fields in number order, each at most once, per-corner arrays packed and four long. They
# check every tag and length byte they pass; anything else (another order, unknown fields,
# other lengths, a bool that is not 0 or 1, invalid UTF-8, cut short) returns None and the
# caller decodes with the library, so what they return is what the library path returns
# (tests/unit/test_recording_protobuf.py checks it over generated records and bytes).

_CORNERS = struct.Struct("<BB4fBB4dBB4d")  # travel_in (8), current (9), duty (10)
_CORNERS_TAGS = (0x42, 0x10, 0x4A, 0x20, 0x52, 0x20)
_OUTPUTS_FAST = struct.Struct("<" + "H4f" * len(OUTPUT_FIELDS))
_OUTPUTS_FAST_TAGS = tuple(tag | 16 << 8 for tag in _OUTPUT_TAG_BYTES)
_FAST_OUTPUTS_HEAD = _OUTPUTS_HEAD  # field 16, length 12 * 18
if (
    tuple(f.name for f in pb.CornerOutputs.DESCRIPTOR.fields) != OUTPUT_FIELDS
    or len(OUTPUT_FIELDS) != 12
):  # pragma: no cover - the unrolled decoder below names them in this order
    raise ImportError("CornerOutputs fields changed: update _fast_cycle_dict")
_unpack_f = _F32.unpack_from
_unpack_d = _F64.unpack_from
_unpack_corners = _CORNERS.unpack_from
_unpack_outputs = _OUTPUTS_FAST.unpack_from


def _uvarint(data: bytes, pos: int) -> tuple[int, int]:
    """(value, position after) of the varint at ``pos`` (IndexError if cut short; a varint
    longer than 10 bytes or over 64 bits: ValueError, the caller falls back)."""
    b = data[pos]
    if b < 0x80:
        return b, pos + 1
    value, shift = b & 0x7F, 7
    while True:
        pos += 1
        b = data[pos]
        value |= (b & 0x7F) << shift
        if b < 0x80:
            if value >> 64:
                raise ValueError("varint over 64 bits")
            return value, pos + 1
        shift += 7
        if shift > 63:
            raise ValueError("varint too long")


def _fast_cycle_dict(data: bytes) -> dict[str, Any] | None:
    """:func:`cycle_dict` of the ``ControlCycle`` in ``data`` read with ``struct`` (None when
    the bytes are not in the layout above: decode with the library then). The values are
    unpacked into locals and the lists built from them: a slice and a list() per array cost
    twice as much."""
    n = len(data)
    if n < 6:
        return None
    pos = 0
    cycle = 0
    tag = data[0]
    if tag == 0x08:
        b = data[1]
        if b < 0x80:
            cycle, pos = b, 2
        else:
            cycle, pos = _uvarint(data, 1)
        tag = data[pos]
    t = 0.0
    if tag == 0x11:
        (t,) = _unpack_d(data, pos + 1)
        pos += 9
        tag = data[pos]
    mode = ""
    if tag == 0x1A:
        length = data[pos + 1]
        if length >= 0x80:
            return None
        end = pos + 2 + length
        if end > n:
            return None
        mode = data[pos + 2 : end].decode()
        pos = end
        tag = data[pos]
    # failsafe: packed bools, one byte each only if every byte is a one-byte varint
    if tag != 0x22 or data[pos + 1] != 4 or pos + 6 > n:
        return None
    f0, f1, f2, f3 = data[pos + 2 : pos + 6]
    if (f0 | f1 | f2 | f3) & 0x80:
        return None
    pos += 6
    heave = roll = pitch = None
    tag = data[pos]
    if tag == 0x2D:
        (heave,) = _unpack_f(data, pos + 1)
        pos += 5
        tag = data[pos]
    if tag == 0x35:
        (roll,) = _unpack_f(data, pos + 1)
        pos += 5
        tag = data[pos]
    if tag == 0x3D:
        (pitch,) = _unpack_f(data, pos + 1)
        pos += 5
    (g8, l8, x0, x1, x2, x3, g9, l9, c0, c1, c2, c3, g10, l10, d0, d1, d2, d3) = _unpack_corners(
        data, pos
    )
    if (g8, l8, g9, l9, g10, l10) != _CORNERS_TAGS:
        return None
    pos += _CORNERS.size
    sent = False
    lateness = sync = None
    missed = 0
    exec_us = 0.0
    tag = data[pos] if pos < n else 0
    if tag == 0x58:
        if data[pos + 1] != 1:
            return None
        sent = True
        pos += 2
        tag = data[pos] if pos < n else 0
    if tag == 0x65:
        (lateness,) = _unpack_f(data, pos + 1)
        pos += 5
        tag = data[pos] if pos < n else 0
    if tag == 0x68:
        missed, pos = _uvarint(data, pos + 1)
        if missed >> 32:
            return None
        tag = data[pos] if pos < n else 0
    if tag == 0x70:
        sync, pos = _uvarint(data, pos + 1)
        tag = data[pos] if pos < n else 0
    if tag == 0x7D:
        (exec_us,) = _unpack_f(data, pos + 1)
        pos += 5
    if pos == n:  # no control step ran: no outputs
        return {
            "cycle": cycle,
            "t": t,
            "mode": mode,
            "failsafe": [f0 != 0, f1 != 0, f2 != 0, f3 != 0],
            "heave_accel": heave,
            "roll_rate": roll,
            "pitch_rate": pitch,
            "travel_in": [x0, x1, x2, x3],
            "current": [c0, c1, c2, c3],
            "duty": [d0, d1, d2, d3],
            "sent": sent,
            "lateness_us": lateness,
            "missed": missed,
            "sync_cycle": sync,
            "exec_us": exec_us,
        }
    if data[pos : pos + len(_FAST_OUTPUTS_HEAD)] != _FAST_OUTPUTS_HEAD:
        return None
    pos += len(_FAST_OUTPUTS_HEAD)
    if pos + _OUTPUTS_FAST.size != n:
        return None
    v = _unpack_outputs(data, pos)
    if v[0::5] != _OUTPUTS_FAST_TAGS:
        return None
    total = sum(v)
    if total != total:  # a NaN somewhere (or inf - inf): None where not finite
        v = tuple(None if x != x else x for x in v)
    (
        _, a0, a1, a2, a3, _, b0, b1, b2, b3, _, e0, e1, e2, e3,
        _, g0, g1, g2, g3, _, h0, h1, h2, h3, _, i0, i1, i2, i3,
        _, j0, j1, j2, j3, _, k0, k1, k2, k3, _, m0, m1, m2, m3,
        _, o0, o1, o2, o3, _, q0, q1, q2, q3, _, r0, r1, r2, r3,
    ) = v  # fmt: skip
    # one dict display (sized once): the keys in cycle_dict's order, the outputs in the
    # order of OUTPUT_FIELDS (checked at import against the .proto's CornerOutputs)
    return {
        "cycle": cycle,
        "t": t,
        "mode": mode,
        "failsafe": [f0 != 0, f1 != 0, f2 != 0, f3 != 0],
        "heave_accel": heave,
        "roll_rate": roll,
        "pitch_rate": pitch,
        "travel_in": [x0, x1, x2, x3],
        "current": [c0, c1, c2, c3],
        "duty": [d0, d1, d2, d3],
        "sent": sent,
        "lateness_us": lateness,
        "missed": missed,
        "sync_cycle": sync,
        "exec_us": exec_us,
        "sprung_accel": [a0, a1, a2, a3],
        "travel": [b0, b1, b2, b3],
        "sprung_velocity": [e0, e1, e2, e3],
        "rattle_velocity": [g0, g1, g2, g3],
        "rattle_accel": [h0, h1, h2, h3],
        "unsprung_velocity": [i0, i1, i2, i3],
        "unsprung_accel": [j0, j1, j2, j3],
        "tire_force": [k0, k1, k2, k3],
        "alpha_f": [m0, m1, m2, m3],
        "alpha_s": [o0, o1, o2, o3],
        "alpha": [q0, q1, q2, q3],
        "force_demand": [r0, r1, r2, r3],
    }


def decode_cycle_dict(data: bytes) -> dict[str, Any]:
    """:func:`cycle_dict` of serialized ``ControlCycle`` bytes: read with ``struct`` when laid
    out as the writer lays it out, else through the library (whose errors it raises)."""
    try:
        rec = _fast_cycle_dict(data)
    except (IndexError, ValueError, struct.error):  # UnicodeDecodeError is a ValueError
        rec = None
    if rec is not None:
        return rec
    return cycle_dict(pb.ControlCycle.FromString(data))


FrameFields = tuple[float | None, int, bool, bool, bool, bool, bool, bool, int, bytes]
"""``(timestamp or None, id, extended, remote, error, fd, bitrate_switch,
error_state_indicator, dlc, data)`` of a ``CanFrame`` (timestamp None: absent)."""

_FRAME_FLAG_TAGS = (0x18, 0x20, 0x28, 0x30, 0x38, 0x40)  # fields 3..8, varint bools


def _fast_frame_fields(data: bytes) -> FrameFields | None:
    """:func:`frame_fields` read byte by byte in the writer's layout (fields in number order,
    bools as ``01``, dlc and data length one byte), None otherwise."""
    n = len(data)
    pos = 0
    tag = data[0] if n else 0
    ts = None
    if tag == 0x09:
        (ts,) = _unpack_d(data, 1)
        pos = 9
        tag = data[pos] if pos < n else 0
    ident = 0
    if tag == 0x10:
        b = data[pos + 1]
        if b < 0x80:
            ident = b
            pos += 2
        else:
            ident, pos = _uvarint(data, pos + 1)
            if ident >> 32:
                return None
        tag = data[pos] if pos < n else 0
    ext = rtr = err = fd = brs = esi = False
    if 0x18 <= tag <= 0x40:  # a flag set (most frames have none)
        flags = [False] * 6
        for i, flag_tag in enumerate(_FRAME_FLAG_TAGS):
            if tag == flag_tag:
                if data[pos + 1] != 1:
                    return None
                flags[i] = True
                pos += 2
                tag = data[pos] if pos < n else 0
        ext, rtr, err, fd, brs, esi = flags
    dlc = 0
    if tag == 0x48:
        dlc = data[pos + 1]
        if dlc >= 0x80:
            return None
        pos += 2
        tag = data[pos] if pos < n else 0
    payload = b""
    if tag == 0x52:
        length = data[pos + 1]
        if length >= 0x80:
            return None
        pos += 2
        payload = data[pos : pos + length]
        pos += length
    if pos != n:
        return None
    return ts, ident, ext, rtr, err, fd, brs, esi, dlc, payload


def frame_fields(data: bytes) -> FrameFields:
    """The fields of serialized ``CanFrame`` bytes: read directly when laid out as the writer
    (and the library) lays them out, else through the library (whose errors it raises)."""
    try:
        got = _fast_frame_fields(data)
    except (IndexError, ValueError, struct.error):  # cut short, a varint over 64 bits
        got = None  # the library decides
    if got is not None:
        return got
    m = pb.CanFrame.FromString(data)
    return (
        m.timestamp if m.HasField("timestamp") else None,
        m.id,
        m.extended,
        m.remote,
        m.error,
        m.fd,
        m.bitrate_switch,
        m.error_state_indicator,
        m.dlc,
        m.data,
    )
