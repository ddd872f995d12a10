"""Faults on a scenario timeline: what the simulated vehicle does wrong, and when.

A scenario's ``faults:`` list holds entries like::

    faults:
      - {kind: dropout, target: travel, at: 4.0, duration: 0.05}
      - {kind: stuck, target: travel, corner: fl, at: 6.0, duration: 0.2}
      - {kind: bad_crc, target: imu, at: 8.0, duration: 0.01}
      - {kind: frozen_counter, target: imu, at: 9.0, duration: 0.01}
      - {kind: amplifier_fault, fault: open_coil, corner: rr, at: 10.0, duration: 0.5}
      - {kind: bus_silence, at: 11.0, duration: 0.1}
      - {kind: flood, at: 12.0, duration: 1.0, rate_hz: 10000, can_id: 0x7E0}
      - {kind: spoof, target: imu, at: 13.0, duration: 0.2, heave_accel: 49.0}

``at`` and ``duration`` are scenario time [s]; a fault is active on ``at <= t < at + duration``.
``target`` names a frame the vehicle node sends (DBC ``IMU``, ``TRAVEL``, ``VEHICLE_SPEED``,
``WHEEL_LOAD``, ``AMPLIFIER_STATUS`` as ``imu``, ``travel``, ``speed``, ``wheel_load``,
``amplifier_status``). One frame carries all four corners, so frame faults hit all of them;
only ``stuck`` (a signal) and ``amplifier_fault`` (a channel) take a ``corner``.

What each kind does to the vehicle node's frames (the node applies them, see
:mod:`semiactive.hil_sim.node`):

================  =============================================================================
``dropout``       the target's frames are not sent (a sensor or its ECU gone quiet)
``stuck``         the target's values hold the value they had when the fault began; counter and
                  CRC stay correct (a sensor stuck, not a bus fault: only plausibility sees it)
``bad_crc``       the target's frames are sent with a wrong CRC
``frozen_counter``  the target's frames repeat the rolling counter of the fault's first frame
``amplifier_fault``  the amplifier reports ``fault`` (``overtemp``, ``undervoltage``: all
                  channels off; ``overcurrent``, ``open_coil``: the ``corner``'s channel off,
                  with its channel fault bit) and switches the affected coils off (0 A)
``bus_silence``   the vehicle node sends nothing at all (sensor, status and SYNC frames)
``flood``         a foreign node sends ``rate_hz`` frames per second with ``can_id`` (not in
                  the DBC), ``dlc`` bytes of payload
``spoof``         an attacker node (issue 14.14): every ``every``-th period, just before the
                  real IMU frame, a forged one with the counter the real frame will carry and
                  a correct CRC (the E2E data id is in the DBC), the real roll and pitch rates
                  and ``heave_accel`` [m/s^2]; the receiver then takes the forged frame and
                  rejects the real one as ``counter_repeat``
================  =============================================================================
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from semiactive.config import CornerName

FrameTarget = Literal["imu", "travel", "speed", "wheel_load", "amplifier_status"]
TARGET_FRAMES: dict[str, str] = {
    "imu": "IMU",
    "travel": "TRAVEL",
    "speed": "VEHICLE_SPEED",
    "wheel_load": "WHEEL_LOAD",
    "amplifier_status": "AMPLIFIER_STATUS",
}
"""Fault target -> the DBC message it acts on."""
PER_CORNER_TARGETS: frozenset[str] = frozenset({"travel", "wheel_load"})
"""Frames with one signal per corner; a ``stuck`` fault may narrow them to one corner."""
AmplifierFaultName = Literal["overtemp", "undervoltage", "overcurrent", "open_coil"]
CHANNEL_FAULTS: frozenset[str] = frozenset({"overcurrent", "open_coil"})
"""Amplifier faults of one channel (need a ``corner``); the others switch every channel off."""


class _FaultBase(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    at: Annotated[float, Field(ge=0)] = Field(description="start, scenario time [s]")
    duration: Annotated[float, Field(gt=0)] = Field(description="how long it lasts [s]")

    @property
    def end(self) -> float:
        """First instant after the fault [s]."""
        return self.at + self.duration

    def active(self, t: float) -> bool:
        """True while ``at <= t < at + duration``."""
        return self.at <= t < self.end


class _FrameFault(_FaultBase):
    target: FrameTarget


class DropoutFault(_FrameFault):
    kind: Literal["dropout"]


class BadCrcFault(_FrameFault):
    kind: Literal["bad_crc"]


class FrozenCounterFault(_FrameFault):
    kind: Literal["frozen_counter"]


class StuckFault(_FrameFault):
    kind: Literal["stuck"]
    corner: CornerName | None = Field(None, description="one corner's signal (omitted: all)")

    @model_validator(mode="after")
    def _corner_fits(self) -> StuckFault:
        if self.corner is not None and self.target not in PER_CORNER_TARGETS:
            raise ValueError(
                f"target {self.target} has no per-corner signals; drop 'corner' "
                f"(per-corner targets: {', '.join(sorted(PER_CORNER_TARGETS))})"
            )
        return self


class AmplifierFault(_FaultBase):
    kind: Literal["amplifier_fault"]
    fault: AmplifierFaultName = "overtemp"
    corner: CornerName | None = Field(None, description="faulted channel (channel faults only)")

    @model_validator(mode="after")
    def _corner_fits(self) -> AmplifierFault:
        if self.fault in CHANNEL_FAULTS and self.corner is None:
            raise ValueError(f"amplifier fault {self.fault} is per channel: give a 'corner'")
        if self.fault not in CHANNEL_FAULTS and self.corner is not None:
            raise ValueError(f"amplifier fault {self.fault} hits every channel; drop 'corner'")
        return self


class BusSilenceFault(_FaultBase):
    kind: Literal["bus_silence"]


class FloodFault(_FaultBase):
    kind: Literal["flood"]
    rate_hz: Annotated[float, Field(gt=0, le=100_000)] = Field(
        10_000.0, description="foreign frames per second"
    )
    can_id: Annotated[int, Field(ge=0, le=0x7FF)] = Field(
        0x7E0, description="standard id of the foreign frames (must not be in the DBC)"
    )
    dlc: Annotated[int, Field(ge=0, le=8)] = 8


class SpoofFault(_FaultBase):
    kind: Literal["spoof"]
    target: Literal["imu"] = "imu"
    heave_accel: Annotated[float, Field(ge=-50, le=50)] = Field(
        49.0, description="heave acceleration the forged frames carry [m/s^2]"
    )
    every: Annotated[int, Field(ge=1)] = Field(1, description="one forged frame per N periods")


Fault = Annotated[
    DropoutFault
    | StuckFault
    | BadCrcFault
    | FrozenCounterFault
    | AmplifierFault
    | BusSilenceFault
    | FloodFault
    | SpoofFault,
    Field(discriminator="kind"),
]
FAULT_KINDS: tuple[str, ...] = (
    "dropout",
    "stuck",
    "bad_crc",
    "frozen_counter",
    "amplifier_fault",
    "bus_silence",
    "flood",
    "spoof",
)


class FaultTimeline:
    """Queries over a scenario's faults at a given scenario time (pure, no clocks)."""

    def __init__(self, faults: Iterable[_FaultBase] = ()) -> None:
        self.faults: tuple[_FaultBase, ...] = tuple(sorted(faults, key=lambda f: f.at))

    def __bool__(self) -> bool:
        return bool(self.faults)

    def _frame_fault(self, cls: type[_FrameFault], target: str, t: float) -> _FrameFault | None:
        for f in self.faults:
            if isinstance(f, cls) and f.target == target and f.active(t):
                return f
        return None

    def dropped(self, target: str, t: float) -> bool:
        return self._frame_fault(DropoutFault, target, t) is not None

    def bad_crc(self, target: str, t: float) -> bool:
        return self._frame_fault(BadCrcFault, target, t) is not None

    def frozen_counter(self, target: str, t: float) -> bool:
        return self._frame_fault(FrozenCounterFault, target, t) is not None

    def stuck(self, target: str, t: float) -> list[StuckFault]:
        """Active stuck faults of ``target`` (each holds one corner, or all when corner None)."""
        return [
            f
            for f in self.faults
            if isinstance(f, StuckFault) and f.target == target and f.active(t)
        ]

    def amplifier_faults(self, t: float) -> list[AmplifierFault]:
        return [f for f in self.faults if isinstance(f, AmplifierFault) and f.active(t)]

    def silent(self, t: float) -> bool:
        return any(isinstance(f, BusSilenceFault) and f.active(t) for f in self.faults)

    def floods(self, t: float) -> list[FloodFault]:
        return [f for f in self.faults if isinstance(f, FloodFault) and f.active(t)]

    def spoofs(self, target: str, t: float) -> list[SpoofFault]:
        return [
            f
            for f in self.faults
            if isinstance(f, SpoofFault) and f.target == target and f.active(t)
        ]

    def kinds(self) -> list[str]:
        """Kinds on this timeline, in order of first occurrence."""
        seen: list[str] = []
        for f in self.faults:
            kind = str(getattr(f, "kind", ""))
            if kind not in seen:
                seen.append(kind)
        return seen

    def describe(self) -> list[str]:
        """One line per fault for logs and the CLI."""
        out = []
        for f in self.faults:
            parts = [str(getattr(f, "kind", "?"))]
            for name in ("target", "fault", "corner"):
                value = getattr(f, name, None)
                if value:
                    parts.append(str(value))
            if isinstance(f, FloodFault):
                parts.append(f"0x{f.can_id:03X} at {f.rate_hz:g} Hz")
            out.append(f"{f.at:g}-{f.end:g} s: " + " ".join(parts))
        return out


def check_flood_ids(faults: Sequence[_FaultBase], dbc_ids: Iterable[int]) -> None:
    """Raise ValueError if a flood uses an id the DBC defines (it would not be foreign)."""
    known = set(dbc_ids)
    for f in faults:
        if isinstance(f, FloodFault) and f.can_id in known:
            raise ValueError(
                f"flood at {f.at:g} s: can_id 0x{f.can_id:03X} is a DBC message; "
                "pick an id the DBC does not use"
            )
