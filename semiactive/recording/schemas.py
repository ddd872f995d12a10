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
    """The serialized ``ControlCycle`` of a record (see :func:`cycle_message`)."""
    return bytes(cycle_message(record).SerializeToString())


def cycle_dict(msg: Any) -> dict[str, Any]:
    """A ``ControlCycle`` as the mapping :meth:`CycleRecord.as_json` gives (lists for the
    per-corner tuples, None for absent values, output keys only when the step ran)."""
    rec: dict[str, Any] = {
        "cycle": msg.cycle,
        "t": msg.t,
        "mode": msg.mode,
        "failsafe": list(msg.failsafe),
        "heave_accel": msg.heave_accel if msg.HasField("heave_accel") else None,
        "roll_rate": msg.roll_rate if msg.HasField("roll_rate") else None,
        "pitch_rate": msg.pitch_rate if msg.HasField("pitch_rate") else None,
        "travel_in": list(msg.travel_in),
        "current": list(msg.current),
        "duty": list(msg.duty),
        "sent": msg.sent,
        "lateness_us": msg.lateness_us if msg.HasField("lateness_us") else None,
        "missed": msg.missed,
        "sync_cycle": msg.sync_cycle if msg.HasField("sync_cycle") else None,
        "exec_us": msg.exec_us,
    }
    if msg.HasField("outputs"):
        out = msg.outputs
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
    """An ``Event``: the other fields as a JSON object (non-JSON values as their str)."""
    extra = json.dumps(dict(fields), separators=(",", ":"), default=str) if fields else ""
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


def frame_dict(msg: Any) -> dict[str, Any]:
    """A ``CanFrame`` as format 1's JSON record (``data`` in hex) plus the flags it adds."""
    return {
        "timestamp": msg.timestamp,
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
