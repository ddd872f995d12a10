r"""Controller health: which mode the daemon is in, which corners get their failsafe current,
and how the currents change over between the two.

Pure logic (no bus, no clock): each cycle the daemon hands :meth:`HealthMonitor.update` what the
receive path knows of the signals the control law needs (:class:`SignalHealth`, built by
:mod:`semiactive.daemon.frames_io`) and gets back the transitions to log and publish; then
:meth:`HealthMonitor.currents` turns the controller's demand into the currents to command.

Modes (``ControllerMode``)::

    INIT --start()--> WAIT_SENSORS --sensors valid--> ACTIVE <---> DEGRADED
                                                          ^ \          / ^
                                                          |  v        v  |
                                                          +-- FAILSAFE --+

Degradation (``SafetyConfig``; docs/daemon.md, "Degradation"), per signal:

* *held*: a late, lost or rejected frame is bridged with the newest valid sample while it is at
  most ``hold_periods`` of the message's DBC cycle times old (``SignalHealth.usable``);
* between ``hold_periods`` and ``timeout_periods`` the sample is too old to control on: the
  control step pauses and the currents ramp towards the failsafe current, the mode stays;
* *lost* after ``timeout_periods`` without a valid frame (``SignalHealth.ok`` False): the mode
  changes at once, with a reason naming what happened (rejected frames by reason, or none);
* a lost signal (or an amplifier fault, a stuck travel) counts as recovered only after
  ``recover_cycles`` control cycles in a row in which it is *valid* by the receiver's strict
  rule (``valid_after`` good frames, none more than ``stale_cycles`` periods apart);
* a corner changing over between its failsafe and its controlled current moves at no more than
  ``current_ramp_rate`` [A/s] (:class:`CurrentRamp`): no mode change is a step.

Which mode:

* a corner whose travel is lost or stuck gets ``failsafe_current`` while the others keep
  control (DEGRADED);
* a lost IMU, a lost amplifier status or any amplifier fault bit puts all corners at
  ``failsafe_current`` (FAILSAFE);
* WAIT_SENSORS (until the IMU, the amplifier and every travel sensor are valid, or the IMU and
  the amplifier have been valid for ``wait_grace_cycles`` with some travel sensor still missing)
  is failsafe too; while in it, a note every ``wait_report_cycles`` names what is missing.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from semiactive.config import CORNERS, SafetyConfig
from semiactive.firmware_interface.frames import ControllerMode


@dataclass(frozen=True, slots=True)
class SignalHealth:
    """What one signal is worth this cycle, and why not (``"lost: ..."``, ``"stuck ..."``).

    ``ok``: not lost (the mode may stay controlled). ``valid``: valid by the receiver's strict
    rule (what recovery counts); ``usable``: its newest sample is young enough to control on.
    ``valid`` and ``usable`` default to ``ok``.
    """

    ok: bool
    reason: str = ""
    valid: bool | None = None
    usable: bool | None = None

    def __post_init__(self) -> None:
        if self.valid is None:
            object.__setattr__(self, "valid", self.ok)
        if self.usable is None:
            object.__setattr__(self, "usable", self.ok)


OK = SignalHealth(True)


@dataclass(frozen=True, slots=True)
class HealthInputs:
    """What one cycle knows about its inputs."""

    imu: SignalHealth
    travel: Sequence[SignalHealth]
    """One per corner, order of :data:`~semiactive.config.CORNERS`."""
    amplifier: SignalHealth
    """The amplifier status frame itself (lost/invalid)."""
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


class CurrentRamp:
    """Per-corner rate limit of the commanded current across a change of source (pure).

    Each cycle a corner's current comes from the controller (``controlled``) or is the failsafe
    current. When the source changes, the output moves from where it is towards the new
    source's value by at most ``max_step`` [A] per cycle (``current_ramp_rate * dt``) until it
    has caught up; from then on it follows the source exactly (the control law's own fast
    changes are the law's business, the coil lag smooths them physically). A non-finite demand
    counts as the failsafe current, so the output is always finite.
    """

    __slots__ = ("_controlled", "_ramping", "failsafe_current", "max_step", "output")

    def __init__(self, failsafe_current: float, max_step: float, n: int = len(CORNERS)) -> None:
        if not (math.isfinite(max_step) and max_step > 0.0):
            raise ValueError(f"max_step must be a finite number > 0 A (got {max_step})")
        self.failsafe_current = float(failsafe_current)
        self.max_step = float(max_step)
        self.output = [self.failsafe_current] * n
        """The currents [A] of the last :meth:`step` (failsafe before the first)."""
        self._controlled = [False] * n
        self._ramping = [False] * n

    @property
    def ramping(self) -> list[bool]:
        """Per corner: still on its way between the two sources."""
        return list(self._ramping)

    def start_from(self, currents: Sequence[float]) -> None:
        """Ramp on from ``currents`` [A] (what the coils are driven with now, e.g. the
        amplifier's timeout fallback when no command was accepted for a while) instead of
        from the last output: the next :meth:`step` moves every corner from there."""
        if len(currents) != len(self.output):
            raise ValueError(f"need {len(self.output)} currents, got {len(currents)}")
        self.output = [float(x) if math.isfinite(x) else self.failsafe_current for x in currents]
        self._ramping = [True] * len(self.output)

    def step(
        self,
        demanded: Sequence[float],
        controlled: Sequence[bool],
        max_step: float | None = None,
    ) -> list[float]:
        """The currents [A] of this cycle: ``demanded`` where ``controlled``, else failsafe.

        ``max_step`` [A] overrides the per-cycle limit (a cycle that comes late may move
        further: the limit is a rate)."""
        out = self.output
        fs = self.failsafe_current
        step = self.max_step if max_step is None or not max_step > 0.0 else max_step
        for i, d in enumerate(demanded):
            src = bool(controlled[i])
            target = float(d) if src and math.isfinite(d) else fs
            if src != self._controlled[i]:
                self._controlled[i] = src
                self._ramping[i] = True
            if self._ramping[i]:
                delta = target - out[i]
                if abs(delta) <= step:
                    out[i] = target
                    self._ramping[i] = False
                else:
                    out[i] += step if delta > 0.0 else -step
            else:
                out[i] = target
        return list(out)


class HealthMonitor:
    """Mode state machine, per-corner failsafe selection, current ramp (module docstring)."""

    def __init__(
        self,
        safety: SafetyConfig,
        wait_grace_cycles: int = 1000,
        *,
        dt: float = 1e-3,
        wait_report_cycles: int | None = None,
        coil_time_constant: float = 0.010,
    ) -> None:
        """``wait_grace_cycles``: how long WAIT_SENSORS waits, once the IMU and the amplifier
        are valid, for the last travel sensors before controlling the others (DEGRADED).
        ``dt`` [s]: the control period (the ramp's step is ``current_ramp_rate * dt``).
        ``wait_report_cycles``: how often WAIT_SENSORS notes what is missing (default 1 s).
        ``coil_time_constant`` [s] (``amplifier.coil_time_constant``) caps the time one
        change-over step may cover: a command step of ``current_ramp_rate * tau`` makes the
        coil current slew at ``current_ramp_rate`` at most, whatever the gap before it."""
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be a finite number > 0 s (got {dt})")
        self.safety = safety
        self.wait_grace_cycles = wait_grace_cycles
        self.wait_report_cycles = (
            wait_report_cycles if wait_report_cycles is not None else max(1, round(1.0 / dt))
        )
        self.dt = float(dt)
        self.max_step_time = max(self.dt, float(coil_time_constant))
        self.recover_cycles = safety.recover_cycles
        self._waited = 0
        self._wait_cycles = 0
        self.mode = ControllerMode.INIT
        self.corner_failsafe: list[bool] = [True] * len(CORNERS)
        self.reason = "starting"
        self.transitions = 0
        self.notes: list[str] = []
        """What WAIT_SENSORS is still waiting for, once per ``wait_report_cycles`` (the daemon
        publishes and clears them)."""
        # debounced fault states: set at once, cleared after recover_cycles valid cycles
        self._global_bad = True
        self._global_reason = "starting"
        self._global_run = 0
        self._corner_bad = [True] * len(CORNERS)
        self._corner_reason = ["starting"] * len(CORNERS)
        self._corner_run = [0] * len(CORNERS)
        self.ramp = CurrentRamp(safety.failsafe_current, safety.current_ramp_rate * self.dt)

    def start(
        self, reason: str = "configuration, calibration and DBC loaded, bus open"
    ) -> list[Transition]:
        """INIT -> WAIT_SENSORS once the daemon is set up."""
        if self.mode != ControllerMode.INIT:
            return []
        self._wait_cycles = 0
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

    def _debounce(self, inputs: HealthInputs) -> None:
        """Fault states: set by a lost signal or a fault at once, cleared by
        ``recover_cycles`` cycles in a row of strictly valid signals and no fault."""
        m = self.recover_cycles
        problems = self._global_problems(inputs)
        if problems:
            self._global_bad = True
            self._global_run = 0
            self._global_reason = "; ".join(problems)
        elif self._global_bad:
            strict = bool(inputs.imu.valid) and bool(inputs.amplifier.valid)
            self._global_run = self._global_run + 1 if strict else 0
            if self._global_run >= m:
                self._global_bad = False
        for i, s in enumerate(inputs.travel):
            if not s.ok:
                self._corner_bad[i] = True
                self._corner_run[i] = 0
                self._corner_reason[i] = s.reason or "invalid"
            elif self._corner_bad[i]:
                self._corner_run[i] = self._corner_run[i] + 1 if s.valid else 0
                if self._corner_run[i] >= m:
                    self._corner_bad[i] = False

    def _waiting_note(self, inputs: HealthInputs) -> str:
        """What WAIT_SENSORS still waits for (the signals not yet valid, with their reasons)."""
        missing = []
        for name, s in (("IMU", inputs.imu), ("amplifier status", inputs.amplifier)):
            if not s.valid:
                missing.append(f"{name} {s.reason or 'not valid yet'}")
        if inputs.amplifier.ok and inputs.amplifier_faults:
            missing.append(f"amplifier fault bits 0x{inputs.amplifier_faults:x}")
        bad = [(c, s) for c, s in zip(CORNERS, inputs.travel, strict=True) if not s.valid]
        if bad and len({s.reason for _, s in bad}) == 1 and len(bad) == len(CORNERS):
            missing.append(f"travel (all corners) {bad[0][1].reason or 'not valid yet'}")
        else:
            missing.extend(f"travel {c} {s.reason or 'not valid yet'}" for c, s in bad)
        if not missing:
            runs = [
                self._global_run,
                *(r for r, b in zip(self._corner_run, self._corner_bad, strict=True) if b),
            ]
            missing.append(
                f"signals valid, {min(runs)} of {self.recover_cycles} valid cycles in a row"
            )
        secs = self._wait_cycles * self.dt
        return f"still in WAIT_SENSORS after {secs:.0f} s, waiting for: " + "; ".join(missing)

    def update(self, inputs: HealthInputs) -> list[Transition]:
        """Advance one cycle; returns the transitions (mode first, then corners) to log."""
        if len(inputs.travel) != len(CORNERS):
            raise ValueError(f"need {len(CORNERS)} travel signals, got {len(inputs.travel)}")
        if self.mode == ControllerMode.INIT:
            return []
        out: list[Transition] = []
        self._debounce(inputs)
        bad_corners = [c for c, bad in zip(CORNERS, self._corner_bad, strict=True) if bad]

        if self.mode == ControllerMode.WAIT_SENSORS:
            self._wait_cycles += 1
            if self._wait_cycles % self.wait_report_cycles == 0:
                self.notes.append(self._waiting_note(inputs))
            # Sensors come up one after the other: do not flap through FAILSAFE/DEGRADED on the
            # way. Every corner stays at its failsafe current while waiting.
            if self._global_bad:
                self._waited = 0
                return out
            if bad_corners and self._waited < self.wait_grace_cycles:
                self._waited += 1
                return out
        if self._global_bad:
            target, reason = ControllerMode.FAILSAFE, self._global_reason
        elif len(bad_corners) == len(CORNERS):
            reasons = sorted({self._corner_reason[i] for i in range(len(CORNERS))})
            target = ControllerMode.FAILSAFE
            reason = "no valid travel signal at any corner: travel " + "; ".join(reasons)
        elif bad_corners:
            target = ControllerMode.DEGRADED
            reason = "travel " + ", ".join(
                f"{c} {self._corner_reason[CORNERS.index(c)]}" for c in bad_corners
            )
        else:
            target = ControllerMode.ACTIVE
            reason = "all signals valid"
            if self.mode == ControllerMode.WAIT_SENSORS:
                reason = "sensors valid"
            elif self.mode in (ControllerMode.FAILSAFE, ControllerMode.DEGRADED):
                reason = f"recovered: all signals valid for {_cycles(self.recover_cycles)}"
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
                why = (
                    f"travel {self._corner_reason[i]}: failsafe current "
                    f"{self.safety.failsafe_current:g} A"
                    if new
                    else f"travel valid again for {_cycles(self.recover_cycles)}: controlled"
                )
                out.append(Transition(old_mode, target, why, corner=c))
        return out

    def currents(
        self,
        demanded: Sequence[float],
        controlled: bool | Sequence[bool] = True,
        elapsed: float | None = None,
    ) -> list[float]:
        """Per-corner coil currents [A] to command this cycle (:class:`CurrentRamp`).

        A corner is under control when ``controlled`` (the control step ran and its estimator
        has warmed up; one flag, or one per corner) and it is not failsafe; it gets its
        demand, the others ``failsafe_current``, and a corner changing over ramps at
        ``current_ramp_rate``.
        ``elapsed`` [s]: time since the previous cycle (default ``dt``; the IMU trigger's
        backup cycles and late timer cycles come further apart), capped at the coil time
        constant (a larger step would make the coil slew faster than the rate)."""
        per_corner = (
            [controlled] * len(self.corner_failsafe) if isinstance(controlled, bool) else controlled
        )
        sources = [c and not f for c, f in zip(per_corner, self.corner_failsafe, strict=True)]
        step = None
        if elapsed is not None and math.isfinite(elapsed) and elapsed > 0.0:
            step = self.safety.current_ramp_rate * min(elapsed, self.max_step_time)
        return self.ramp.step(demanded, sources, step)

    @property
    def controlling(self) -> bool:
        """True when the control law runs (ACTIVE or DEGRADED)."""
        return self.mode in (ControllerMode.ACTIVE, ControllerMode.DEGRADED)


def _cycles(n: int) -> str:
    return f"{n} cycle" if n == 1 else f"{n} cycles"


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
