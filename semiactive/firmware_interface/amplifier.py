"""Duty <-> current of the coil amplifier and its behaviour contract (a pure state machine).

The thesis rig (section 5.1) drove a current-mode servo amplifier with a PWM signal whose duty
cycle set the MR coil current (0-4.2 A). Here the amplifier is a CAN node: per channel
``current = gain * duty + offset`` (:class:`semiactive.config.CornerAmplifier`), limited to
[0, max_current]. :class:`AmplifierContract` is what the amplifier does with the command frames
it receives (or does not receive); the simulated amplifier in ``hil_sim`` drives it, so the
simulation implements exactly the documented contract (``docs/firmware_interface.md``):

* Accepted DAMPER_COMMAND, enable = 1: each channel applies its duty (clamped to [0, 1]) at once.
* Accepted DAMPER_COMMAND, enable = 0: all output stages off (0 A); ``output_enabled`` False.
  This is not the fallback: the controller asked for zero current.
* No accepted command for longer than ``command_timeout`` (and at power-up, until the first
  one): every channel applies ``fallback_duty`` (2 A by default, a medium passive damper) and
  COMMAND_TIMEOUT is set. The first accepted command ends the fallback and clears the bit.
* A rejected command frame (CRC, counter, DLC, range) is ignored: the last accepted command
  stays applied until the timeout, and COMMAND_INVALID is set for ``command_timeout`` after
  the last rejected frame (long enough for a 100 Hz status frame to report it).
* OVERCURRENT or OPEN_COIL on a channel: that channel is off (0 A), its channel_faults bit set.
* OVERTEMPERATURE or UNDERVOLTAGE: all channels off (0 A).
* ``mode`` in the command is informational; the amplifier does not act on it.
* It reports measured current per channel, the fault bits and ``output_enabled``.

Time is always passed in by the caller (seconds); nothing here reads a clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import can

from semiactive.config import CORNERS, AmplifierConfig, CornerAmplifier
from semiactive.firmware_interface.codec import FrameReceiver
from semiactive.firmware_interface.frames import (
    NO_FAULTS,
    AmplifierFault,
    AmplifierStatus,
    CornerFlags,
    Corners,
    DamperCommand,
)


def _clamp(x: float, lo: float, hi: float, what: str) -> float:
    if math.isnan(x):
        raise ValueError(f"{what} is NaN")
    return lo if x < lo else hi if x > hi else x


def current_for_duty(duty: float, corner: CornerAmplifier, max_current: float) -> float:
    """Coil current [A] the amplifier drives for ``duty``: gain*duty + offset, duty clamped to
    [0, 1] and the result to [0, max_current]. NaN raises ValueError."""
    d = _clamp(duty, 0.0, 1.0, "duty")
    return _clamp(corner.gain * d + corner.offset, 0.0, max_current, "current")


def duty_for_current(current: float, corner: CornerAmplifier, max_current: float) -> float:
    """Duty (0..1) that gives ``current`` [A]: the inverse of :func:`current_for_duty`, with the
    demand clamped to [0, max_current] and the duty to [0, 1]. NaN raises ValueError."""
    i = _clamp(current, 0.0, max_current, "current")
    return _clamp((i - corner.offset) / corner.gain, 0.0, 1.0, "duty")


def _corner_amps(config: AmplifierConfig) -> tuple[CornerAmplifier, ...]:
    return tuple(config.corners[c] for c in CORNERS)


def duties_for_currents(currents: Corners, config: AmplifierConfig) -> Corners:
    """:func:`duty_for_current` for the four corners (fl, fr, rl, rr)."""
    a = _corner_amps(config)
    m = config.max_current
    return (
        duty_for_current(currents[0], a[0], m),
        duty_for_current(currents[1], a[1], m),
        duty_for_current(currents[2], a[2], m),
        duty_for_current(currents[3], a[3], m),
    )


def currents_for_duties(duties: Corners, config: AmplifierConfig) -> Corners:
    """:func:`current_for_duty` for the four corners (fl, fr, rl, rr)."""
    a = _corner_amps(config)
    m = config.max_current
    return (
        current_for_duty(duties[0], a[0], m),
        current_for_duty(duties[1], a[1], m),
        current_for_duty(duties[2], a[2], m),
        current_for_duty(duties[3], a[3], m),
    )


@dataclass(frozen=True, slots=True)
class AmplifierOutput:
    """What the amplifier applies at one instant.

    ``duty``: duty per channel (0 for a channel that is off); ``current``: the coil current it
    drives towards [A] (0 when off; the coil's lag is the simulation's business);
    ``fallback``: the timeout fallback is active.
    """

    duty: Corners
    current: Corners
    faults: AmplifierFault
    channel_faults: CornerFlags
    output_enabled: bool
    fallback: bool


class AmplifierContract:
    """The amplifier's reaction to commands, their absence, and power-stage faults."""

    def __init__(self, config: AmplifierConfig, *, start_time: float = 0.0) -> None:
        self.config = config
        self._amps = _corner_amps(config)
        self._start = start_time
        self._last_command: DamperCommand | None = None
        self._last_command_time: float | None = None
        self._last_reject_time: float | None = None
        self._overtemperature = False
        self._undervoltage = False
        self._overcurrent: CornerFlags = NO_FAULTS
        self._open_coil: CornerFlags = NO_FAULTS

    # -- inputs -------------------------------------------------------------------------------

    def command(self, command: DamperCommand, now: float) -> None:
        """An accepted DAMPER_COMMAND frame arrived at ``now``."""
        self._last_command = command
        self._last_command_time = now

    def command_rejected(self, now: float) -> None:
        """A DAMPER_COMMAND frame arrived at ``now`` but failed the receive checks."""
        self._last_reject_time = now

    def on_frame(self, receiver: FrameReceiver, msg: can.Message, now: float) -> None:
        """Pass one received frame through ``receiver`` (tracking DamperCommand) and feed the
        result to :meth:`command` / :meth:`command_rejected`; other frames are ignored."""
        sample = receiver.receive(msg, now)
        if isinstance(sample, DamperCommand):
            self.command(sample, now)
            return
        rej = receiver.last_rejection
        if rej is not None and rej.message == receiver.db.spec_for(DamperCommand).name:
            self.command_rejected(now)

    def set_power_stage(
        self,
        *,
        overtemperature: bool = False,
        undervoltage: bool = False,
        overcurrent: CornerFlags = NO_FAULTS,
        open_coil: CornerFlags = NO_FAULTS,
    ) -> None:
        """Hardware conditions seen by the power stage (held until set again)."""
        self._overtemperature = overtemperature
        self._undervoltage = undervoltage
        self._overcurrent = tuple(bool(x) for x in overcurrent)  # type: ignore[assignment]
        self._open_coil = tuple(bool(x) for x in open_coil)  # type: ignore[assignment]

    # -- outputs ------------------------------------------------------------------------------

    def timed_out(self, now: float) -> bool:
        """No accepted command for longer than command_timeout (or none yet)."""
        t = self._last_command_time
        return t is None or now - t > self.config.command_timeout

    def output(self, now: float) -> AmplifierOutput:
        """Duty and current per channel, fault bits and flags at time ``now``."""
        faults = AmplifierFault.NONE
        fallback = self.timed_out(now)
        cmd = self._last_command
        if fallback:
            faults |= AmplifierFault.COMMAND_TIMEOUT
        r = self._last_reject_time
        if r is not None and now - r <= self.config.command_timeout:
            faults |= AmplifierFault.COMMAND_INVALID
        if any(self._overcurrent):
            faults |= AmplifierFault.OVERCURRENT
        if any(self._open_coil):
            faults |= AmplifierFault.OPEN_COIL
        if self._overtemperature:
            faults |= AmplifierFault.OVERTEMPERATURE
        if self._undervoltage:
            faults |= AmplifierFault.UNDERVOLTAGE
        channel_faults: CornerFlags = tuple(  # type: ignore[assignment]
            o or c for o, c in zip(self._overcurrent, self._open_coil, strict=True)
        )
        enabled = fallback or cmd is None or cmd.enable
        stage_off = self._overtemperature or self._undervoltage or not enabled
        duty: list[float] = []
        current: list[float] = []
        for k in range(4):
            if stage_off or channel_faults[k]:
                duty.append(0.0)
                current.append(0.0)
                continue
            if fallback or cmd is None:
                d = self.config.fallback_duty
            else:
                d = _clamp(cmd.duty[k], 0.0, 1.0, "duty")
            duty.append(d)
            current.append(current_for_duty(d, self._amps[k], self.config.max_current))
        return AmplifierOutput(
            duty=(duty[0], duty[1], duty[2], duty[3]),
            current=(current[0], current[1], current[2], current[3]),
            faults=faults,
            channel_faults=channel_faults,
            output_enabled=enabled,
            fallback=fallback,
        )

    def status(self, now: float, measured_current: Corners) -> AmplifierStatus:
        """The AMPLIFIER_STATUS content at ``now`` given the measured coil currents [A]."""
        out = self.output(now)
        return AmplifierStatus(
            current=measured_current,
            faults=out.faults,
            channel_faults=out.channel_faults,
            output_enabled=out.output_enabled,
        )
