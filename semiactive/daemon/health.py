r"""Controller health: which mode the daemon is in and which corners get their failsafe current.

Pure logic (no bus, no clock): each cycle the daemon hands :meth:`HealthMonitor.update` the
validity of the signals the control law needs, as the frame receiver judges them (CRC, counter,
plausibility, staleness after ``SafetyConfig.stale_cycles`` message periods, recovery after
``valid_after`` consecutive good frames), and gets back the transitions to log and publish.

Modes (``ControllerMode``)::

    INIT --start()--> WAIT_SENSORS --sensors valid--> ACTIVE <---> DEGRADED
                                                          ^ \          / ^
                                                          |  v        v  |
                                                          +-- FAILSAFE --+

* a corner whose travel signal is stale or invalid gets ``failsafe_current`` while the others
  keep control (DEGRADED);
* an invalid or stale IMU, a stale amplifier status or any amplifier fault bit puts all corners
  at ``failsafe_current`` (FAILSAFE);
* WAIT_SENSORS (until the IMU, the amplifier and every travel sensor are valid, or the IMU and
  the amplifier have been valid for ``wait_grace_cycles`` with some travel sensor still missing)
  is failsafe too.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from semiactive.config import CORNERS, SafetyConfig
from semiactive.firmware_interface.frames import ControllerMode


@dataclass(frozen=True, slots=True)
class SignalHealth:
    """Whether a signal may be used now, and why not (``"stale"``, ``"invalid: crc"``, ...)."""

    ok: bool
    reason: str = ""


OK = SignalHealth(True)


@dataclass(frozen=True, slots=True)
class HealthInputs:
    """What one cycle knows about its inputs."""

    imu: SignalHealth
    travel: Sequence[SignalHealth]
    """One per corner, order of :data:`~semiactive.config.CORNERS`."""
    amplifier: SignalHealth
    """The amplifier status frame itself (stale/invalid)."""
    amplifier_faults: int = 0
    """Fault bits reported by a valid amplifier status (0 = no fault)."""
    fault_text: str = ""
    """Human-readable decoding of ``amplifier_faults`` for the log."""
    bus_alarm: str = ""
    """Why the bus cannot be trusted (a second sender, a spoofer, implausible signals; see
    :mod:`semiactive.daemon.busmon`); non-empty puts every corner in FAILSAFE."""


@dataclass(frozen=True, slots=True)
class Transition:
    """A mode change (``corner`` None) or a corner entering/leaving its failsafe current."""

    old: ControllerMode
    new: ControllerMode
    reason: str
    corner: str | None = None

    def describe(self) -> str:
        if self.corner is not None:
            return f"corner {self.corner}: {self.reason}"
        return f"mode {self.old.name} -> {self.new.name}: {self.reason}"


class HealthMonitor:
    """Mode state machine and per-corner failsafe selection (see the module docstring)."""

    def __init__(self, safety: SafetyConfig, wait_grace_cycles: int = 1000) -> None:
        """``wait_grace_cycles``: how long WAIT_SENSORS waits, once the IMU and the amplifier
        are valid, for the last travel sensors before controlling the others (DEGRADED)."""
        self.safety = safety
        self.wait_grace_cycles = wait_grace_cycles
        self._waited = 0
        self.mode = ControllerMode.INIT
        self.corner_failsafe: list[bool] = [True] * len(CORNERS)
        self.reason = "starting"
        self.transitions = 0

    def start(
        self, reason: str = "configuration, calibration and DBC loaded, bus open"
    ) -> list[Transition]:
        """INIT -> WAIT_SENSORS once the daemon is set up."""
        if self.mode != ControllerMode.INIT:
            return []
        return [self._set_mode(ControllerMode.WAIT_SENSORS, reason)]

    def _set_mode(self, new: ControllerMode, reason: str) -> Transition:
        t = Transition(self.mode, new, reason)
        self.mode = new
        self.reason = reason
        self.transitions += 1
        return t

    @staticmethod
    def _global_problems(inputs: HealthInputs) -> list[str]:
        problems = []
        if not inputs.imu.ok:
            problems.append(f"IMU {inputs.imu.reason or 'invalid'}")
        if not inputs.amplifier.ok:
            problems.append(f"amplifier status {inputs.amplifier.reason or 'invalid'}")
        elif inputs.amplifier_faults:
            text = f" ({inputs.fault_text})" if inputs.fault_text else ""
            problems.append(f"amplifier fault bits 0x{inputs.amplifier_faults:x}{text}")
        if inputs.bus_alarm:
            problems.append(f"bus alarm: {inputs.bus_alarm}")
        return problems

    def update(self, inputs: HealthInputs) -> list[Transition]:
        """Advance one cycle; returns the transitions (mode first, then corners) to log."""
        if len(inputs.travel) != len(CORNERS):
            raise ValueError(f"need {len(CORNERS)} travel signals, got {len(inputs.travel)}")
        if self.mode == ControllerMode.INIT:
            return []
        out: list[Transition] = []
        problems = self._global_problems(inputs)
        bad_corners = [c for c, s in zip(CORNERS, inputs.travel, strict=True) if not s.ok]

        if self.mode == ControllerMode.WAIT_SENSORS:
            # Sensors come up one after the other: do not flap through FAILSAFE/DEGRADED on the
            # way. Every corner stays at its failsafe current while waiting.
            if problems:
                self._waited = 0
                return out
            if bad_corners and self._waited < self.wait_grace_cycles:
                self._waited += 1
                return out
        if problems:
            target, reason = ControllerMode.FAILSAFE, "; ".join(problems)
        elif len(bad_corners) == len(CORNERS):
            target, reason = ControllerMode.FAILSAFE, "no valid travel signal at any corner"
        elif bad_corners:
            target = ControllerMode.DEGRADED
            reason = "travel " + ", ".join(
                f"{c} {inputs.travel[CORNERS.index(c)].reason or 'invalid'}" for c in bad_corners
            )
        else:
            target = ControllerMode.ACTIVE
            reason = "all signals valid"
            if self.mode == ControllerMode.WAIT_SENSORS:
                reason = "sensors valid"
            elif self.mode in (ControllerMode.FAILSAFE, ControllerMode.DEGRADED):
                reason = f"recovered: {reason}"
        old_mode = self.mode
        if target != self.mode:
            out.append(self._set_mode(target, reason))
        else:
            self.reason = reason  # DEGRADED with another set of corners: corner events say it

        controlling = (ControllerMode.ACTIVE, ControllerMode.DEGRADED)
        for i, c in enumerate(CORNERS):
            new = target == ControllerMode.FAILSAFE or c in bad_corners
            if new == self.corner_failsafe[i]:
                continue
            self.corner_failsafe[i] = new
            # Corner events only when one corner changes while control runs; otherwise the
            # mode transition above already names every affected corner.
            if old_mode in controlling and target in controlling:
                s = inputs.travel[i]
                why = (
                    f"travel {s.reason or 'invalid'}: failsafe current "
                    f"{self.safety.failsafe_current:g} A"
                    if new
                    else "travel valid again: controlled"
                )
                out.append(Transition(old_mode, target, why, corner=c))
        return out

    def currents(self, demanded: Sequence[float]) -> list[float]:
        """Per-corner coil currents [A]: the demand, or ``failsafe_current`` where failsafe."""
        fs = self.safety.failsafe_current
        return [fs if f else float(d) for d, f in zip(demanded, self.corner_failsafe, strict=True)]

    @property
    def controlling(self) -> bool:
        """True when the control law runs (ACTIVE or DEGRADED)."""
        return self.mode in (ControllerMode.ACTIVE, ControllerMode.DEGRADED)


STUCK_FRAMES = 50
"""A corner's travel is *stuck* after this many TRAVEL frames with a bit-identical value while
another corner's value changed (50 ms at 1 kHz). One TRAVEL frame carries all four corners, so
frame-level staleness hits all of them; a single dead sensor shows up only like this. Travel is
quantised to 0.1 mm, so a moving corner can repeat its value for a few frames: the window is
much longer than ``stale_cycles``. A parked car (every corner constant) is never flagged."""


class TravelPlausibility:
    """Per-corner stuck-signal check on the TRAVEL frame's four values (pure, frame-driven).

    A stuck corner is *stale*; it is good again after ``SafetyConfig.valid_after`` consecutive
    frames in which it is not stuck (its value changed and then did not sit still for
    :data:`STUCK_FRAMES`).
    """

    def __init__(self, safety: SafetyConfig, stuck_frames: int = STUCK_FRAMES) -> None:
        self.stuck_frames = stuck_frames
        self.valid_after = safety.valid_after
        n = len(CORNERS)
        self._last: list[float | None] = [None] * n
        self._same = [0] * n  # frames the value sat still
        self._others_moved = [False] * n  # another corner changed since this one last did
        self._good_run = [0] * n
        self._stuck = [False] * n

    def update(self, travel: Sequence[float]) -> None:
        """Account one accepted TRAVEL frame's values [m]."""
        changed = [
            last is not None and v != last for v, last in zip(travel, self._last, strict=True)
        ]
        for i, v in enumerate(travel):
            if changed[i]:
                self._same[i] = 0
                self._others_moved[i] = False
            else:
                self._same[i] += 1
                if any(changed[j] for j in range(len(changed)) if j != i):
                    self._others_moved[i] = True
            self._last[i] = v
            stuck_now = self._same[i] >= self.stuck_frames and self._others_moved[i]
            if stuck_now:
                self._stuck[i] = True
                self._good_run[i] = 0
            elif self._stuck[i]:
                self._good_run[i] += 1
                if self._good_run[i] >= self.valid_after:
                    self._stuck[i] = False

    def health(self, corner: int) -> SignalHealth:
        if self._stuck[corner]:
            return SignalHealth(False, f"stuck (same value for >= {self.stuck_frames} frames)")
        return OK
