"""Decoded signals as typed channels: ``/can/decoded/<MESSAGE>`` (``logging.decoded``).

``/can/rx`` and ``/can/tx`` carry bytes, which Foxglove cannot plot (it applies no DBC). For
each message named in ``logging.decoded`` the log and the live view get one more channel,
``/can/decoded/<MESSAGE>``: every frame of it, received or sent, as a Protobuf message
``semiactive.decoded.<MESSAGE>`` with one ``double`` field per DBC signal, named like the
signal, holding its physical value (``raw * scale + offset``: the shipped DBC's units are SI,
m/s^2, rad/s, m, A, N, m/s; enumerations as their number). The schema is generated from the
DBC the daemon loaded, at run time (so it always matches the matrix in use), as a proto2
file (every field has presence: a 0.0 is written, not left out, so a plot has no gaps);
the channel's MCAP schema is its ``FileDescriptorSet`` like the fixed channels'.

A frame that does not decode (short payload, an error or remote frame) gets no decoded
message: the raw frame on ``/can/rx``/``/can/tx`` is the record; the receive path's verdict
is the daemon's business, not the log's. The encoding runs in the log's writer thread and the
live view's sender thread, never on the control loop.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from semiactive.errors import UserError
from semiactive.firmware_interface.codec import Database

TOPIC_PREFIX = "/can/decoded/"
PACKAGE = "semiactive.decoded"


@dataclass(frozen=True)
class DecodedChannel:
    """One decoded message's channel."""

    topic: str
    schema_name: str
    schema_data: bytes
    """The ``FileDescriptorSet`` of the message (the MCAP / live schema)."""
    signals: tuple[str, ...]
    units: Mapping[str, str]


class DecodedSignals:
    """The decoded channels of the messages named (DBC names), and their encoder."""

    def __init__(self, database: Database, names: Iterable[str]) -> None:
        from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

        self.channels: dict[str, DecodedChannel] = {}
        self._by_id: dict[tuple[int, bool], tuple[Any, Any, str]] = {}
        dbc = database.dbc
        known = sorted(m.name for m in dbc.messages)
        for name in dict.fromkeys(names):  # in the order given, once each
            try:
                msg = dbc.get_message_by_name(name)
            except KeyError:
                raise UserError(
                    f"logging.decoded: {name!r} is not a message of {database.path.name} "
                    f"({', '.join(known)})"
                ) from None
            file = descriptor_pb2.FileDescriptorProto(
                name=f"semiactive/decoded/{name}.proto", package=PACKAGE, syntax="proto2"
            )
            proto = file.message_type.add(name=name)
            for number, sig in enumerate(msg.signals, start=1):
                proto.field.add(
                    name=sig.name,
                    number=number,
                    type=descriptor_pb2.FieldDescriptorProto.TYPE_DOUBLE,
                    label=descriptor_pb2.FieldDescriptorProto.LABEL_OPTIONAL,
                    json_name=sig.name,
                )
            pool = descriptor_pool.DescriptorPool()
            pool.Add(file)
            cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(f"{PACKAGE}.{name}"))
            topic = TOPIC_PREFIX + name
            self.channels[topic] = DecodedChannel(
                topic=topic,
                schema_name=f"{PACKAGE}.{name}",
                schema_data=descriptor_pb2.FileDescriptorSet(file=[file]).SerializeToString(),
                signals=tuple(s.name for s in msg.signals),
                units={s.name: s.unit for s in msg.signals if s.unit},
            )
            self._by_id[(msg.frame_id, bool(msg.is_extended_frame))] = (msg, cls, topic)

    def __bool__(self) -> bool:
        return bool(self.channels)

    def topic_for(self, arbitration_id: int, is_extended: bool) -> str | None:
        """The decoded channel of a frame id (None: not one of the messages)."""
        entry = self._by_id.get((arbitration_id, is_extended))
        return None if entry is None else entry[2]

    def encode(self, msg: Any) -> tuple[str, bytes] | None:
        """``(topic, payload)`` of a ``can.Message`` of one of the messages, or None (another
        message, or a frame that does not decode)."""
        if msg.is_error_frame or msg.is_remote_frame:
            return None
        entry = self._by_id.get((int(msg.arbitration_id), bool(msg.is_extended_id)))
        if entry is None:
            return None
        spec, cls, topic = entry
        try:
            values = spec.decode(bytes(msg.data), decode_choices=False, scaling=True)
        except Exception:  # cantools raises several types for a short or bad payload
            return None
        out = cls(**{k: float(v) for k, v in values.items() if math.isfinite(float(v))})
        return topic, out.SerializeToString()


def decoded_signals(database: Database, names: Iterable[str]) -> DecodedSignals | None:
    """The decoded channels for ``logging.decoded`` (None when it names none)."""
    names = list(names)
    return DecodedSignals(database, names) if names else None
