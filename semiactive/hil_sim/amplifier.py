"""Simulated coil amplifier (thesis Fig 5.1: duty in, coil current out).

The behaviour is the firmware interface's :class:`AmplifierContract` -- duty -> current with
the per-corner gain and offset, the fallback duty after ``command_timeout`` without commands
(and at power-up), output stages off on faults -- driven here without a bus. The coil's own
first-order lag is the plant's (:class:`semiactive.hil_sim.plant.CoilLag`).

A quarter car simulates one corner: its duty goes to that corner's channel of the four-channel
contract and :meth:`SimAmplifier.output` returns only that channel.

Cost per control cycle (the offline loop runs :meth:`SimAmplifier.drive` every millisecond):
while the contract simply follows the commands (enabled, no fault, no timeout -- what a
command at ``t`` read at the same ``t`` always gives), its currents are ``current_for_duty``
of the commanded duties, so :meth:`~SimAmplifier.drive` computes those directly and hands the
contract the latest command only when it is looked at (:attr:`SimAmplifier.contract`,
:meth:`~SimAmplifier.output`, faults). A full ``contract.command`` plus ``contract.output``
costs more than the rest of a quarter-car cycle.
"""

from __future__ import annotations

from collections.abc import Sequence

from semiactive.config import CORNERS, AmplifierConfig, CornerAmplifier
from semiactive.firmware_interface.amplifier import AmplifierContract
from semiactive.firmware_interface.frames import AmplifierFault, DamperCommand


class _Channels:
    """``duty_for_current`` / ``current_for_duty`` of the firmware interface for some channels,
    on plain floats read once from the config (pydantic attribute reads and per-value clamp
    calls cost microseconds per cycle). tests/unit/test_sim_amplifier.py checks that both equal
    the firmware interface's functions for any input, NaN included. The callers check that
    there is one value per channel (``zip(strict=True)`` costs more than the loop here)."""

    __slots__ = ("_gain_offset", "max_current")

    def __init__(self, amps: Sequence[CornerAmplifier], max_current: float) -> None:
        self._gain_offset = [(float(a.gain), float(a.offset)) for a in amps]
        self.max_current = float(max_current)

    def duties(self, currents: Sequence[float]) -> list[float]:
        """Duty (0..1) per channel for ``currents`` [A] (demand clamped to 0..max_current)."""
        m = self.max_current
        out = []
        for (gain, offset), i in zip(self._gain_offset, currents):  # noqa: B905 (callers check)
            if i != i:
                raise ValueError("current is NaN")
            i = 0.0 if i < 0.0 else m if i > m else i
            d = (i - offset) / gain
            out.append(0.0 if d < 0.0 else 1.0 if d > 1.0 else d)
        return out

    def currents(self, duties: Sequence[float]) -> list[float]:
        """Current [A] per channel for ``duties`` (duty clamped to 0..1, result to 0..max)."""
        m = self.max_current
        out = []
        for (gain, offset), d in zip(self._gain_offset, duties):  # noqa: B905 (callers check)
            if d != d:
                raise ValueError("duty is NaN")
            d = 0.0 if d < 0.0 else 1.0 if d > 1.0 else d
            c = gain * d + offset
            out.append(0.0 if c < 0.0 else m if c > m else c)
        return out


class SimAmplifier:
    """An :class:`AmplifierContract` for the simulated ``corners`` (a subset of fl fr rl rr)."""

    __slots__ = (
        "_cached",
        "_channels",
        "_contract",
        "_duty",
        "_index",
        "_pending",
        "_pending_duties",
        "_sent",
        "config",
        "corners",
    )

    def __init__(
        self, config: AmplifierConfig, corners: Sequence[str] = CORNERS, start_time: float = 0.0
    ) -> None:
        unknown = [c for c in corners if c not in CORNERS]
        if unknown or not corners:
            raise ValueError(f"corners must be a subset of {', '.join(CORNERS)} (got {corners})")
        self.config = config
        self.corners = tuple(corners)
        self._contract = AmplifierContract(config, start_time=start_time)
        self._index = [CORNERS.index(c) for c in self.corners]
        self._channels = _Channels(
            [config.corners[c] for c in self.corners],  # type: ignore[index]
            config.max_current,
        )
        self._duty = [0.0, 0.0, 0.0, 0.0]
        self._sent: object = None
        self._cached: tuple[tuple[bool, object], bool] | None = None
        self._pending: float | None = None
        """Time [s] of the command :meth:`drive` held back from the contract (if any)..."""
        self._pending_duties: list[float] = []
        """... and its duties, in the order of :attr:`corners`."""

    @property
    def contract(self) -> AmplifierContract:
        """The amplifier's contract, up to date with every command sent so far."""
        self._flush()
        return self._contract

    def _flush(self) -> None:
        """Hand the contract the command :meth:`drive` held back (if any)."""
        t = self._pending
        if t is not None:
            self._pending = None
            d = self._duty
            for j, k in enumerate(self._index):
                d[k] = self._pending_duties[j]
            command = DamperCommand(duty=(d[0], d[1], d[2], d[3]))
            self._contract.command(command, t)
            self._sent = command

    def command(self, t: float, command: DamperCommand) -> None:
        """An accepted DAMPER_COMMAND at ``t`` [s] (the HIL node passes decoded frames here).

        Feed the contract through this object (or call :meth:`invalidate` after using
        :attr:`contract` directly) so that :meth:`output` does not serve a stale cache.
        """
        self._flush()
        self._contract.command(command, t)
        self._sent = command

    def invalidate(self) -> None:
        """Forget the cached output (after changing :attr:`contract` directly)."""
        self._flush()
        self._cached = None
        self._sent = object()

    def command_duties(self, t: float, duties: Sequence[float]) -> None:
        """Duties (0..1) for the simulated corners, in the order of :attr:`corners`."""
        self._flush()
        d = self._duty
        index = self._index
        if len(duties) != len(index):
            raise ValueError(f"expected {len(index)} duties, got {len(duties)}")
        for j, k in enumerate(index):
            d[k] = duties[j]
        sent = self._sent
        if isinstance(sent, DamperCommand) and sent.enable and sent.duty == tuple(d):
            self._contract.command(sent, t)  # same duties: no new frame object needed
            return
        self.command(t, DamperCommand(duty=(d[0], d[1], d[2], d[3])))

    def command_currents(self, t: float, currents: Sequence[float]) -> None:
        """What the daemon does with the controller's current demands [A]: duty per corner."""
        if len(currents) != len(self._index):
            raise ValueError(f"expected {len(self._index)} currents, got {len(currents)}")
        self.command_duties(t, self._channels.duties(currents))

    def drive(self, t: float, currents: Sequence[float]) -> list[float]:
        """:meth:`command_currents` at ``t`` [s], then :meth:`output` at the same ``t``: the
        coil drive currents [A] of one offline control cycle.

        While the contract follows the commands (``_FOLLOWING``) a command read at once is
        applied as sent, so the currents are those of its duties and the contract gets the
        command when next looked at.
        """
        if self._cached is not _FOLLOWING or len(currents) != len(self._index):
            self.command_currents(t, currents)
            return self.output(t)
        channels = self._channels
        duties = channels.duties(currents)
        self._pending_duties = duties
        self._pending = t
        return channels.currents(duties)

    def output(self, t: float) -> list[float]:
        """Currents [A] the amplifier drives into the simulated corners' coils at ``t``."""
        self._flush()
        # The contract decides which duty applies (command, fallback, off). While it applies
        # an accepted command with no fault, its currents are current_for_duty(duty) of that
        # command (the contract's own mapping), so the full contract.output() -- ~15 us, more
        # than the rest of a control cycle -- runs only when that state changes.
        contract = self._contract
        sent = self._sent
        key = (contract.timed_out(t), getattr(sent, "enable", None))
        cached = self._cached
        if cached is None or cached[0] != key or not cached[1]:
            out = contract.output(t)
            normal = (
                isinstance(sent, DamperCommand)
                and not out.fallback
                and out.output_enabled
                and out.faults == AmplifierFault.NONE
            )
            state = (key, normal)
            # the one shared object, so that drive() tests it by identity
            self._cached = _FOLLOWING if state == _FOLLOWING else state
            return [out.current[k] for k in self._index]
        duty = sent.duty  # type: ignore[attr-defined]
        return self._channels.currents([duty[k] for k in self._index])

    def set_power_stage(self, **faults: object) -> None:
        """Forward power-stage conditions to the contract (see its ``set_power_stage``)."""
        self._flush()
        self._contract.set_power_stage(**faults)  # type: ignore[arg-type]
        self.invalidate()


_FOLLOWING = ((False, True), True)
"""The ``_cached`` state of a contract that applies the commands as sent (not timed out,
enabled, no fault): a command and an output at the same time need not go through it."""
