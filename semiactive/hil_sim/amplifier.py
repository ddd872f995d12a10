"""Simulated coil amplifier (thesis Fig 5.1: duty in, coil current out).

The behaviour is the firmware interface's :class:`AmplifierContract` -- duty -> current with
the per-corner gain and offset, the fallback duty after ``command_timeout`` without commands
(and at power-up), output stages off on faults -- driven here without a bus. The coil's own
first-order lag is the plant's (:class:`semiactive.hil_sim.plant.CoilLag`).

A quarter car simulates one corner: its duty goes to that corner's channel of the four-channel
contract and :meth:`SimAmplifier.output` returns only that channel.
"""

from __future__ import annotations

from collections.abc import Sequence

from semiactive.config import CORNERS, AmplifierConfig
from semiactive.firmware_interface.amplifier import (
    AmplifierContract,
    current_for_duty,
    duty_for_current,
)
from semiactive.firmware_interface.frames import AmplifierFault, DamperCommand


class SimAmplifier:
    """An :class:`AmplifierContract` for the simulated ``corners`` (a subset of fl fr rl rr)."""

    __slots__ = ("_amps", "_cached", "_duty", "_index", "_sent", "config", "contract", "corners")

    def __init__(
        self, config: AmplifierConfig, corners: Sequence[str] = CORNERS, start_time: float = 0.0
    ) -> None:
        unknown = [c for c in corners if c not in CORNERS]
        if unknown or not corners:
            raise ValueError(f"corners must be a subset of {', '.join(CORNERS)} (got {corners})")
        self.config = config
        self.corners = tuple(corners)
        self.contract = AmplifierContract(config, start_time=start_time)
        self._index = [CORNERS.index(c) for c in self.corners]
        self._amps = [config.corners[c] for c in self.corners]  # type: ignore[index]
        self._duty = [0.0, 0.0, 0.0, 0.0]
        self._sent: object = None
        self._cached: tuple[tuple[bool, object], bool] | None = None

    def command(self, t: float, command: DamperCommand) -> None:
        """An accepted DAMPER_COMMAND at ``t`` [s] (the HIL node passes decoded frames here).

        Feed the contract through this object (or call :meth:`invalidate` after using
        :attr:`contract` directly) so that :meth:`output` does not serve a stale cache.
        """
        self.contract.command(command, t)
        self._sent = command

    def invalidate(self) -> None:
        """Forget the cached output (after changing :attr:`contract` directly)."""
        self._cached = None
        self._sent = object()

    def command_duties(self, t: float, duties: Sequence[float]) -> None:
        """Duties (0..1) for the simulated corners, in the order of :attr:`corners`."""
        d = self._duty
        index = self._index
        if len(duties) != len(index):
            raise ValueError(f"expected {len(index)} duties, got {len(duties)}")
        for j, k in enumerate(index):
            d[k] = duties[j]
        sent = self._sent
        if isinstance(sent, DamperCommand) and sent.enable and sent.duty == tuple(d):
            self.contract.command(sent, t)  # same duties: no new frame object needed
            return
        self.command(t, DamperCommand(duty=(d[0], d[1], d[2], d[3])))

    def command_currents(self, t: float, currents: Sequence[float]) -> None:
        """What the daemon does with the controller's current demands [A]: duty per corner."""
        m = self.config.max_current
        amps = self._amps
        if len(currents) != len(amps):
            raise ValueError(f"expected {len(amps)} currents, got {len(currents)}")
        self.command_duties(t, [duty_for_current(currents[k], a, m) for k, a in enumerate(amps)])

    def output(self, t: float) -> list[float]:
        """Currents [A] the amplifier drives into the simulated corners' coils at ``t``."""
        # The contract decides which duty applies (command, fallback, off). While it applies
        # an accepted command with no fault, its currents are current_for_duty(duty) of that
        # command (the contract's own mapping), so the full contract.output() -- ~15 us, more
        # than the rest of a control cycle -- runs only when that state changes.
        contract = self.contract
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
            self._cached = (key, normal)
            return [out.current[k] for k in self._index]
        duty = sent.duty  # type: ignore[attr-defined]
        m = self.config.max_current
        amps = self._amps
        return [current_for_duty(duty[k], amps[j], m) for j, k in enumerate(self._index)]

    def set_power_stage(self, **faults: object) -> None:
        """Forward power-stage conditions to the contract (see its ``set_power_stage``)."""
        self.contract.set_power_stage(**faults)  # type: ignore[arg-type]
        self.invalidate()
