"""The CAN matrix (``dbc/semiactive.dbc``) and the firmware interface of the nodes on it.

Frames (:mod:`.frames`) are plain frozen dataclasses in SI units; :mod:`.codec` turns them into
``can.Message`` objects and back through a fast path generated from the DBC
(:mod:`.fastcodec`), fills in and checks the rolling counters and CRC-8H2F (:mod:`.crc`, over a
per-message data id and the payload), counts every rejected frame by message and
reason, and keeps a per-message validity state (valid after ``valid_after`` good frames,
invalid after ``invalid_after`` bad ones or after ``stale_cycles`` cycle times without a good
frame; :class:`semiactive.config.SafetyConfig`). :mod:`.busload` computes the worst-case bus
load of the matrix (``semiactive dbc busload``).

Amplifier contract (:mod:`.amplifier`, ``docs/firmware_interface.md``): the amplifier applies
the duty of each accepted DAMPER_COMMAND (current = gain*duty + offset, clamped to
[0, max_current]); enable = 0 switches all channels off (0 A); after ``command_timeout``
without an accepted command (and at power-up) it applies ``fallback_duty`` on every channel
and sets COMMAND_TIMEOUT until the next accepted command; rejected command frames are ignored
and set COMMAND_INVALID for ``command_timeout``; OVERCURRENT/OPEN_COIL switch their channel
off, OVERTEMPERATURE/UNDERVOLTAGE all channels. It reports measured current per channel, the
fault bits, the faulted channels and whether the outputs are enabled.

No function here reads a clock: callers pass ``now`` in seconds.
"""

from semiactive.firmware_interface.amplifier import (
    AmplifierContract,
    AmplifierOutput,
    current_for_duty,
    currents_for_duties,
    duties_for_currents,
    duty_for_current,
)
from semiactive.firmware_interface.codec import (
    Database,
    FrameEncoder,
    FrameReceiver,
    RejectReason,
    load_database,
)
from semiactive.firmware_interface.frames import (
    SYNC_CYCLE_MODULUS,
    SYNC_ECHO_MODULUS,
    AmplifierFault,
    AmplifierStatus,
    BusAlarm,
    BusHealth,
    ControllerMode,
    ControllerStatus,
    DamperCommand,
    ImuSample,
    Sample,
    SpeedSample,
    SyncFrame,
    TravelSample,
    WheelLoadSample,
    sync_echo_matches,
)

__all__ = [
    "SYNC_CYCLE_MODULUS",
    "SYNC_ECHO_MODULUS",
    "AmplifierContract",
    "AmplifierFault",
    "AmplifierOutput",
    "AmplifierStatus",
    "BusAlarm",
    "BusHealth",
    "ControllerMode",
    "ControllerStatus",
    "DamperCommand",
    "Database",
    "FrameEncoder",
    "FrameReceiver",
    "ImuSample",
    "RejectReason",
    "Sample",
    "SpeedSample",
    "SyncFrame",
    "TravelSample",
    "WheelLoadSample",
    "current_for_duty",
    "currents_for_duties",
    "duties_for_currents",
    "duty_for_current",
    "load_database",
    "sync_echo_matches",
]
