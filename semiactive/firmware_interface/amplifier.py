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
from semiactive.firmware_interface.matrix import slot_builder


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


_OFF: Corners = (0.0, 0.0, 0.0, 0.0)


class AmplifierContract:
    """The amplifier's reaction to commands, their absence, and power-stage faults."""

    def __init__(self, config: AmplifierConfig, *, start_time: float = 0.0) -> None:
        self.config = config
        self._amps = _corner_amps(config)
        self._timeout = config.command_timeout
        self._fallback_duty = config.fallback_duty
        self.start_time = start_time
        """Power-up time [s]; the power-up fallback lasts until the first accepted command."""
        self._last_command: DamperCommand | None = None
        self._last_command_time: float | None = None
        self._last_reject_time: float | None = None
        # the command's duties and currents, computed once per accepted command
        self._cmd_duty: Corners = _OFF
        self._cmd_current: Corners = _OFF
        self.set_power_stage()

    # -- inputs -------------------------------------------------------------------------------

    def command(self, command: DamperCommand, now: float) -> None:
        """An accepted DAMPER_COMMAND frame arrived at ``now``."""
        if command is not self._last_command:
            d = command.duty
            duty = (
                _clamp(d[0], 0.0, 1.0, "duty"),
                _clamp(d[1], 0.0, 1.0, "duty"),
                _clamp(d[2], 0.0, 1.0, "duty"),
                _clamp(d[3], 0.0, 1.0, "duty"),
            )
            self._cmd_duty = duty
            self._cmd_current = self._currents(duty)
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
        oc = tuple(bool(x) for x in overcurrent)
        op = tuple(bool(x) for x in open_coil)
        if len(oc) != 4 or len(op) != 4:
            raise ValueError("overcurrent and open_coil need one flag per corner (fl fr rl rr)")
        bits = AmplifierFault.NONE
        if any(oc):
            bits |= AmplifierFault.OVERCURRENT
        if any(op):
            bits |= AmplifierFault.OPEN_COIL
        if overtemperature:
            bits |= AmplifierFault.OVERTEMPERATURE
        if undervoltage:
            bits |= AmplifierFault.UNDERVOLTAGE
        self._hw_faults = int(bits)
        self._stage_off = overtemperature or undervoltage
        self._channel_faults: CornerFlags = (
            oc[0] or op[0],
            oc[1] or op[1],
            oc[2] or op[2],
            oc[3] or op[3],
        )
        self._channel_ok = not any(self._channel_faults)
        fb = self._fallback_duty
        self._fallback: tuple[Corners, Corners] = self._mask((fb, fb, fb, fb))

    def _currents(self, duty: Corners) -> Corners:
        a, m = self._amps, self.config.max_current
        return (
            current_for_duty(duty[0], a[0], m),
            current_for_duty(duty[1], a[1], m),
            current_for_duty(duty[2], a[2], m),
            current_for_duty(duty[3], a[3], m),
        )

    def _mask(self, duty: Corners) -> tuple[Corners, Corners]:
        """(duty, current) with faulted channels switched off."""
        cf = self._channel_faults
        d: Corners = (
            0.0 if cf[0] else duty[0],
            0.0 if cf[1] else duty[1],
            0.0 if cf[2] else duty[2],
            0.0 if cf[3] else duty[3],
        )
        c = self._currents(d)
        return d, (
            0.0 if cf[0] else c[0],
            0.0 if cf[1] else c[1],
            0.0 if cf[2] else c[2],
            0.0 if cf[3] else c[3],
        )

    # -- outputs ------------------------------------------------------------------------------

    def timed_out(self, now: float) -> bool:
        """No accepted command for longer than command_timeout (or none yet)."""
        t = self._last_command_time
        return t is None or now - t > self._timeout

    def output(self, now: float) -> AmplifierOutput:
        """Duty and current per channel, fault bits and flags at time ``now``."""
        t = self._last_command_time
        fallback = t is None or now - t > self._timeout
        bits = self._hw_faults
        if fallback:
            bits |= AmplifierFault.COMMAND_TIMEOUT
        r = self._last_reject_time
        if r is not None and now - r <= self._timeout:
            bits |= AmplifierFault.COMMAND_INVALID
        cmd = self._last_command
        enabled = fallback or cmd is None or cmd.enable
        if self._stage_off or not enabled:
            duty, current = _OFF, _OFF
        elif fallback:
            duty, current = self._fallback
        elif self._channel_ok:
            duty, current = self._cmd_duty, self._cmd_current
        else:
            duty, current = self._mask(self._cmd_duty)
        return _new_output(
            duty, current, AmplifierFault(bits), self._channel_faults, enabled, fallback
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


_new_output = slot_builder(AmplifierOutput)
