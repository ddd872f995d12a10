"""``semiactive dbc decode``: candump text in, decoded signals and the E2E verdict out.

Like ``cantools decode`` (each frame line, then its message with signal values and units), plus
what our receive path says of the frame: ``ok`` (counter and CRC good), or why it would be
rejected (``crc``, ``counter_repeat``, ``counter_jump``, ``dlc``, ``out_of_range``,
``unknown_id``, ...; :class:`~semiactive.firmware_interface.codec.RejectReason`), judged by a
:class:`~semiactive.firmware_interface.codec.FrameReceiver` that sees the frames in order (so
counters are checked from one frame of a message to the next). Lines that are no frame
(``candump -d``'s DROPCOUNT lines, anything else) are skipped and counted. Reads line by line,
so ``candump vcan0 | semiactive dbc decode`` shows live frames as they come.
"""

from __future__ import annotations

import contextlib
import json
import math
from collections import Counter
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any, TextIO

import can

from semiactive.candump import CandumpReader
from semiactive.firmware_interface.codec import Database, FrameReceiver

VERDICT_OK = "ok"
VERDICT_NOT_CHECKED = "not checked"
"""A matrix message the codec does not track (no E2E verdict)."""


@dataclass
class Decoded:
    """One frame: its candump line, the message, its signals, the receive path's verdict."""

    line: str
    msg: can.Message
    name: str | None
    signals: dict[str, Any]
    units: dict[str, str]
    verdict: str

    def as_json(self) -> dict[str, Any]:
        return {
            "timestamp": self.msg.timestamp,
            "id": self.msg.arbitration_id,
            "data": bytes(self.msg.data).hex(),
            "name": self.name,
            "signals": {k: _jsonable(v) for k, v in self.signals.items()},
            "verdict": self.verdict,
        }


def _jsonable(v: Any) -> Any:
    if isinstance(v, int | float | str | bool) or v is None:
        return v if not (isinstance(v, float) and not math.isfinite(v)) else None
    return str(v)  # cantools NamedSignalValue (a choice) prints as its name


@dataclass
class Decoder:
    """Decodes frames in order; ``verdicts`` counts every verdict given."""

    db: Database
    receiver: FrameReceiver = field(init=False)
    verdicts: Counter[str] = field(default_factory=Counter)

    def __post_init__(self) -> None:
        self.receiver = FrameReceiver(self.db)

    def decode(self, msg: can.Message, line: str = "") -> Decoded:
        """The message and signals of ``msg`` and the receive path's verdict on it."""
        spec = None
        with contextlib.suppress(KeyError):
            spec = self.db.dbc.get_message_by_frame_id(msg.arbitration_id)
        signals: dict[str, Any] = {}
        units: dict[str, str] = {}
        if spec is not None and not msg.is_remote_frame and not msg.is_error_frame:
            try:
                signals = dict(spec.decode(bytes(msg.data), decode_choices=True, scaling=True))
            except Exception as exc:  # cantools raises several types for a short payload
                signals = {}
                units = {"error": str(exc)}
            else:
                units = {s.name: s.unit for s in spec.signals if s.unit}
        if spec is not None and self.db.spec_by_id(msg.arbitration_id) is None:
            verdict = VERDICT_NOT_CHECKED  # in the DBC, not one of the codec's messages
        else:
            self.receiver.receive(msg, float(msg.timestamp))
            rej = self.receiver.last_rejection
            verdict = str(rej.reason.value) if rej is not None else VERDICT_OK
        self.verdicts[verdict] += 1
        return Decoded(line, msg, spec.name if spec is not None else None, signals, units, verdict)


def _value_text(name: str, value: Any, units: dict[str, str]) -> str:
    unit = units.get(name)
    text = f"{value:g}" if isinstance(value, float) else str(value)
    return f"{name}: {text} {unit}" if unit else f"{name}: {text}"


def format_decoded(d: Decoded, *, single_line: bool = False) -> str:
    """cantools decode's layout, with the verdict after the message."""
    head = d.line.strip()
    ident = d.msg.arbitration_id
    # every line ends in the verdict, as --json has it (error, unknown and extended frames too)
    if d.msg.is_error_frame:
        return f"{head} :: error frame (error class 0x{ident:x}) [{d.verdict}]"
    if d.name is None:
        ext = ", extended" if d.msg.is_extended_id else ""
        return f"{head} :: Unknown frame id {ident} (0x{ident:x}{ext}) [{d.verdict}]"
    if d.msg.is_remote_frame:
        return f"{head} :: {d.name}: remote frame ({d.msg.dlc} bytes requested) [{d.verdict}]"
    if "error" in d.units and not d.signals:
        return f"{head} :: {d.name}: cannot decode: {d.units['error']} [{d.verdict}]"
    parts = [_value_text(k, v, d.units) for k, v in d.signals.items()]
    if single_line:
        return f"{head} :: {d.name}({', '.join(parts)}) [{d.verdict}]"
    body = "".join(f"    {p},\n" for p in parts)
    return f"{head} ::\n{d.name}(\n{body}) [{d.verdict}]"


class _LineKeeper:
    """Remembers the last line handed to the reader (the frame's text for the output)."""

    def __init__(self, lines: Iterable[str]) -> None:
        self._lines = iter(lines)
        self.last = ""

    def __iter__(self) -> Iterator[str]:
        for line in self._lines:
            self.last = line
            yield line


def run_decode(
    stream: TextIO,
    db: Database,
    out: TextIO,
    *,
    as_json: bool = False,
    single_line: bool = False,
) -> tuple[Counter[str], CandumpReader]:
    """Decode ``stream`` to ``out`` line by line (flushed: live input shows as it comes)."""
    dec = Decoder(db)
    keeper = _LineKeeper(stream)
    reader = CandumpReader(keeper)
    for msg in reader:
        d = dec.decode(msg, keeper.last)
        text = json.dumps(d.as_json()) if as_json else format_decoded(d, single_line=single_line)
        out.write(text + "\n")
        out.flush()
    return dec.verdicts, reader
