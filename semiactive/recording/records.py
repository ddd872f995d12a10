"""The records of a log: what one control cycle and one frame hold (the schema source of truth).

:class:`CycleRecord` is what ``/control/cycle`` holds; the Protobuf message
``semiactive.ControlCycle`` (``semiactive_log.proto``) has one field per field of it (a test
checks), and :data:`CYCLE_SCHEMA` is the JSON schema of the mapping the readers return for a
cycle (and of format 1's JSON records).
"""

from __future__ import annotations

import types
import typing
from dataclasses import dataclass, fields
from typing import Annotated, Any, Literal

from semiactive.errors import UserError

Direction = Literal["rx", "tx"]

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
    is_remote: bool = False
    """RTR: a remote frame (``data`` empty, :attr:`dlc` the length requested)."""
    is_error: bool = False
    """An error frame (the id carries the error class); readers skip them unless asked."""
    dlc: int | None = None
    """Data length [bytes] when it differs from ``len(data)`` (remote frames); else None."""
    bitrate_switch: bool = False
    """CAN FD bit-rate switch."""
    error_state_indicator: bool = False
    """CAN FD error state indicator."""

    @property
    def length(self) -> int:
        """The frame's data length [bytes]: :attr:`dlc` if set, else ``len(data)``."""
        return self.dlc if self.dlc is not None else len(self.data)

    def to_message(self, timestamp: float | None = None, channel: str | None = None) -> Any:
        """The frame as the ``can.Message`` it was on the bus (every flag kept): what replay
        and calibration feed a receiver, and what python-can's log writers take. ``timestamp``
        [s] overrides the recorded one (an export's time base)."""
        import can  # not at import: the recording format itself needs no CAN stack

        return can.Message(
            timestamp=self.timestamp if timestamp is None else timestamp,
            arbitration_id=self.arbitration_id,
            is_extended_id=self.is_extended,
            is_fd=self.is_fd,
            is_rx=self.direction == "rx",
            is_remote_frame=self.is_remote,
            is_error_frame=self.is_error,
            bitrate_switch=self.bitrate_switch,
            error_state_indicator=self.error_state_indicator,
            dlc=self.length,
            data=None if self.is_remote else self.data,
            channel=channel,
        )
