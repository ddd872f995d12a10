"""Typed frame contents of the CAN matrix (``dbc/semiactive.dbc``): plain values, SI units.

One frozen dataclass per message; :mod:`semiactive.firmware_interface.codec` turns them into
CAN frames and back. Corner tuples are always in :data:`semiactive.config.CORNERS` order
(fl, fr, rl, rr). Signs follow ``docs/architecture.md``: travel = zs - zu (+ = extension),
heave acceleration + up with gravity removed, roll rate p about +x, pitch rate q about +y.

Rolling counters and CRCs are not fields here: the encoder fills them in and the receiver
checks them, so a sample is always the payload a good frame carried.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum, IntFlag

Corners = tuple[float, float, float, float]
CornerFlags = tuple[bool, bool, bool, bool]

SYNC_CYCLE_MODULUS = 256
"""SYNC carries the HIL cycle number modulo this (one byte keeps the 1 kHz SYNC frame short)."""

SYNC_ECHO_MODULUS = 128
"""DAMPER_COMMAND echoes the SYNC cycle modulo this (7 bits plus a valid bit)."""

NO_FAULTS: CornerFlags = (False, False, False, False)


class ControllerMode(IntEnum):
    """Operating mode of the controller daemon, sent in DAMPER_COMMAND and CONTROLLER_STATUS."""

    INIT = 0
    WAIT_SENSORS = 1
    ACTIVE = 2
    DEGRADED = 3
    FAILSAFE = 4


class AmplifierFault(IntFlag):
    """Fault bits of AMPLIFIER_STATUS; the amplifier contract (``amplifier.py``) sets them.

    COMMAND_TIMEOUT: no accepted DAMPER_COMMAND for ``command_timeout``; fallback duty applied.
    COMMAND_INVALID: a DAMPER_COMMAND was rejected (CRC, counter, DLC, range) within the last
    ``command_timeout``; the last good command (or the fallback) stays applied.
    OVERCURRENT / OPEN_COIL: a coil channel fault; ``AmplifierStatus.channel_faults`` says which
    channel, that channel is switched off (0 A).
    OVERTEMPERATURE / UNDERVOLTAGE: the power stage cannot drive the coils; all channels off.
    """

    NONE = 0
    COMMAND_TIMEOUT = 1
    COMMAND_INVALID = 2
    OVERCURRENT = 4
    OPEN_COIL = 8
    OVERTEMPERATURE = 16
    UNDERVOLTAGE = 32


@dataclass(frozen=True, slots=True)
class ImuSample:
    """IMU at the sprung-mass centre of gravity.

    heave_accel [m/s^2] (+ up, gravity removed), roll_rate p and pitch_rate q [rad/s].
    ``long_accel``/``lat_accel`` [m/s^2] are not carried by the classic-CAN matrix (they do not
    fit the 1 kHz IMU frame and the controller does not use them): they encode to nothing and
    decode as 0.0. A CAN FD variant of the matrix would carry them in the same frame.
    """

    heave_accel: float
    roll_rate: float
    pitch_rate: float
    long_accel: float = 0.0
    lat_accel: float = 0.0


@dataclass(frozen=True, slots=True)
class TravelSample:
    """Suspension travel zs - zu per corner [m], + = extension."""

    travel: Corners


@dataclass(frozen=True, slots=True)
class SpeedSample:
    """Longitudinal vehicle speed [m/s], + forward."""

    speed: float


@dataclass(frozen=True, slots=True)
class WheelLoadSample:
    """Total vertical tire load per corner [N] (static + dynamic, >= 0; thesis section 5.2)."""

    load: Corners


@dataclass(frozen=True, slots=True)
class DamperCommand:
    """PWM duty per corner (0..1) for the amplifier.

    ``enable`` False switches all output stages off (0 A). ``sync_cycle`` is the SYNC cycle
    this command answers in lockstep runs (None otherwise); it travels modulo
    :data:`SYNC_ECHO_MODULUS`, so a decoded command holds ``cycle % 128`` - compare with
    :func:`sync_echo_matches`.
    """

    duty: Corners
    enable: bool = True
    mode: ControllerMode = ControllerMode.ACTIVE
    sync_cycle: int | None = None


@dataclass(frozen=True, slots=True)
class AmplifierStatus:
    """What the amplifier reports: measured coil current per corner [A] and its fault bits.

    ``channel_faults`` marks the channels an OVERCURRENT or OPEN_COIL fault refers to;
    ``output_enabled`` is False while the last accepted command had ``enable`` False.
    """

    current: Corners
    faults: AmplifierFault = AmplifierFault.NONE
    channel_faults: CornerFlags = NO_FAULTS
    output_enabled: bool = True


@dataclass(frozen=True, slots=True)
class ControllerStatus:
    """Controller status: mode, per-corner degraded flags, alpha per corner (0..1, section
    4.4.1), count of overrun cycles (saturates at 65535 on the bus), a heartbeat (mod 256) and
    whether the run log is down (control goes on without it)."""

    mode: ControllerMode
    alpha: Corners
    overruns: int
    heartbeat: int
    degraded: CornerFlags = NO_FAULTS
    log_down: bool = False


class BusAlarm(IntEnum):
    """Why the controller's bus alarm is raised (BUS_HEALTH ``BH_Alarm``): the kind of the
    evidence that raised it, kept until it clears (:mod:`semiactive.daemon.busmon`)."""

    NONE = 0
    FOREIGN_SENDER = 1
    """Another node sends one of the controller's own messages."""
    TWO_SENDERS = 2
    """Two nodes send one message the controller reads (counter pattern or rate)."""
    IMPLAUSIBLE = 3
    """The IMU's heave acceleration does not fit the suspension forces."""


@dataclass(frozen=True, slots=True)
class BusHealth:
    """What the controller saw on its bus since start (counts saturate on the bus).

    ``alarm``: the bus alarm now (NONE when clear); ``foreign_frames``: frames of the
    controller's own messages sent by another node; ``socket_drops``: frames the kernel dropped
    because the receive socket queue was full (SocketCAN ``SO_RXQ_OVFL``); ``counter_gaps``:
    frames missed according to the rolling counters; ``rejected``: frames the receiver rejected.
    """

    alarm: BusAlarm
    foreign_frames: int
    socket_drops: int
    counter_gaps: int
    rejected: int


@dataclass(frozen=True, slots=True)
class SyncFrame:
    """Lockstep trigger from the HIL node; ``cycle`` travels modulo :data:`SYNC_CYCLE_MODULUS`."""

    cycle: int


Sample = (
    ImuSample
    | TravelSample
    | SpeedSample
    | WheelLoadSample
    | DamperCommand
    | AmplifierStatus
    | ControllerStatus
    | BusHealth
    | SyncFrame
)

SAMPLE_TYPES: tuple[type[Sample], ...] = (
    SyncFrame,
    DamperCommand,
    ImuSample,
    TravelSample,
    AmplifierStatus,
    WheelLoadSample,
    SpeedSample,
    ControllerStatus,
    BusHealth,
)


def sync_echo_matches(command: DamperCommand, cycle: int) -> bool:
    """True when ``command`` answers the SYNC of HIL cycle ``cycle`` (any size, not reduced)."""
    return command.sync_cycle is not None and command.sync_cycle == cycle % SYNC_ECHO_MODULUS
