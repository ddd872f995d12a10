"""Bus monitoring: other senders on the controller's bus, and signals that do not fit the car.

The frame receiver (:class:`~semiactive.firmware_interface.codec.FrameReceiver`) judges each
frame on its own (DLC, CRC, counter, range). A second sender with the right CRC and the next
counter passes those checks: issue 14.14 had a spoofer win 200 of 200 IMU frames while the real
ones were rejected as ``counter_repeat``. :class:`BusMonitor` looks across frames, with three
detectors, each giving *evidence* with a text for the journal:

``foreign_sender``
    a frame on one of the controller's own transmit IDs (DAMPER_COMMAND, CONTROLLER_STATUS,
    BUS_HEALTH) that is not the controller's own echo. On SocketCAN a socket never receives its
    own frames (python-can's ``receive_own_messages`` is False; with it on, the echo carries
    ``MSG_CONFIRM`` and :class:`~semiactive.daemon.bus.DropCountingSocketcanBus` marks it
    ``is_rx = False``), and python-can's ``virtual`` bus delivers none to its sender (``is_rx``
    False when it does), so any such frame with ``is_rx`` is another node: evidence at once.
``two_senders``
    two nodes sending one message, seen two ways:

    * *counter pattern*: a forged frame with the next counter sent before the real one makes
      the real one a ``counter_repeat``; accepted and repeated frames then alternate. A repeat
      between two accepted frames is an *isolated repeat*; :data:`PATTERN_REPEATS` of them
      among the last :data:`PATTERN_FRAMES` frames of the message, with fewer counter gaps
      than isolated repeats, is evidence. One sender never repeats a counter between good
      frames except when ``counter_max_step`` frames are lost in a row modulo 16 (the counter
      wraps): heavy loss shows as gaps, which is why gaps veto the pattern; a frozen counter
      (one sender stuck) gives runs of repeats, not isolated ones.
    * *rate*: more than :data:`RATE_FACTOR` times the frames its DBC cycle time allows within
      :data:`RATE_WINDOW_CYCLES` cycle times. Loss only lowers the rate; a late sender catching
      up, or a receiver draining a backlog, raises it only by its lateness, so the window
      tolerates (RATE_FACTOR - 1) x window = 0.5 s of it for a 1 ms message. Time is the
      daemon's clock in lockstep (``trigger: sync``, where the node runs faster than real
      time) and the frame's receive timestamp otherwise (the kernel's on SocketCAN: a stalled
      daemon draining its socket does not look like a fast sender).
``implausible``
    the IMU's heave acceleration against the suspension (:class:`HeavePlausibility`).

Policy (docs/daemon.md, "Bus alarm"): evidence raises the *bus alarm*, which holds for
:data:`ALARM_HOLD_S` after the last evidence; while it is raised the daemon is in FAILSAFE
(``HealthInputs.bus_alarm``: every corner at ``failsafe_current``) and BUS_HEALTH says why. It
clears by itself once the evidence has stopped for the hold time (the ordinary recovery then
needs ``valid_after`` good frames). Every piece of evidence is counted
(:attr:`BusMonitor.evidence`, the exit summary, the BUS_HEALTH frame).

Pure logic like :mod:`semiactive.daemon.health`: every method takes ``now`` [s] from the caller.
"""

from __future__ import annotations

import math
from collections import Counter, deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import can
import numpy as np

from semiactive.config import Config, VehicleConfig
from semiactive.control.damper_map import DamperMap
from semiactive.firmware_interface.codec import Database, Rejection, RejectReason
from semiactive.firmware_interface.frames import (
    AmplifierStatus,
    BusAlarm,
    BusHealth,
    ControllerStatus,
    DamperCommand,
    ImuSample,
    Sample,
    SyncFrame,
    TravelSample,
)

ALARM_HOLD_S = 1.0
"""The bus alarm stays raised this long after the last evidence [s]."""
EVENT_INTERVAL_S = 1.0
"""Continuing evidence of one kind goes to the journal at most this often [s] (all counted)."""

PATTERN_FRAMES = 100
"""Counter pattern: the window, in frames of the message."""
PATTERN_REPEATS = 5
"""Counter pattern: isolated repeats within the window that are evidence of two senders."""

RATE_WINDOW_CYCLES = 1000
"""Rate check: the window, in cycle times of the message (1 s for IMU and TRAVEL)."""
RATE_FACTOR = 1.5
"""Rate check: evidence above this many times the frames the cycle time allows."""

OWN_MESSAGES: tuple[type[Sample], ...] = (DamperCommand, ControllerStatus, BusHealth)
"""What the controller itself sends: a frame of these from the bus is a second sender."""
WATCHED_MESSAGES: tuple[type[Sample], ...] = (ImuSample, TravelSample, AmplifierStatus, SyncFrame)
"""Messages the controller reads: checked for a second sender (rate; counter if protected)."""


@dataclass(frozen=True, slots=True)
class Evidence:
    """One finding of a detector: its kind, the message it concerns and a line for the log."""

    kind: BusAlarm
    message: str
    text: str


class _Pattern:
    """Counter-pattern state of one protected message (see the module docstring)."""

    __slots__ = ("frames", "gaps", "prev", "prev2", "repeats")

    def __init__(self) -> None:
        self.frames = 0
        self.prev = ""  # outcome of the last frame: "a" accepted, "r" repeat, "" other
        self.prev2 = ""
        self.repeats: deque[int] = deque()  # frame numbers of isolated repeats
        self.gaps: deque[int] = deque()  # frame numbers of counter gaps (missed frames, jumps)

    def add(self, outcome: str, gap: bool) -> int:
        """Account one frame; the number of isolated repeats in the window after it."""
        self.frames += 1
        n = self.frames
        if gap:
            self.gaps.append(n)
        if outcome == "a" and self.prev == "r" and self.prev2 == "a":
            self.repeats.append(n - 1)
        self.prev2, self.prev = self.prev, outcome
        oldest = n - PATTERN_FRAMES
        while self.repeats and self.repeats[0] <= oldest:
            self.repeats.popleft()
        while self.gaps and self.gaps[0] <= oldest:
            self.gaps.popleft()
        return len(self.repeats)


class _Rate:
    """Rate state of one message: the receive times of its last ``limit`` frames."""

    __slots__ = ("limit", "times", "window")

    def __init__(self, cycle_time_s: float) -> None:
        self.window = RATE_WINDOW_CYCLES * cycle_time_s
        self.limit = math.ceil(RATE_FACTOR * RATE_WINDOW_CYCLES)
        self.times: deque[float] = deque(maxlen=self.limit)

    def add(self, t: float) -> int | None:
        """Account one frame at ``t`` [s]; the frame count if ``limit`` came within the window."""
        times = self.times
        times.append(t)
        if len(times) == self.limit and t - times[0] < self.window:
            return self.limit
        return None


class HeavePlausibility:
    r"""Is the IMU's heave acceleration one the suspension can produce?

    The body's heave equation (the full car of :class:`semiactive.hil_sim.plant.FullCar`, Eq
    4.1 summed over the corners; anti-roll moments cancel in the sum)::

        M z'' = sum_i ( -kp_i travel_i + Fd_i + Fes_i ),   M = sum_i ms_i

    Springs are known from the travel. The damper force is bounded by the damper map:
    ``|Fd_i| <= F_env(|v_i|)``, the largest ``|F(+-v, i)|`` over every current, made
    non-decreasing in ``v`` and extended past the map's last velocity with its last slope. The
    rattle velocity ``v_i`` is the travel difference over :attr:`span` frames at the DBC's
    TRAVEL period (lost frames only make it larger: a looser bound). Generous on purpose:

    * velocity: ``VELOCITY_FACTOR`` x the largest ``|v_i|`` of the last :attr:`span` frames
      plus ``VELOCITY_MARGIN`` [m/s] (the difference lags and is noisy: 0.1 mm steps);
    * force: ``FORCE_FACTOR`` x the map's envelope (a map is a calibration of the real damper);
    * plus ``ACCEL_MARGIN`` [m/s^2] for IMU noise and bias and what the model leaves out;
    * the end stops (``Fes``) are not modelled: while a corner is within ``STOP_MARGIN`` of
      its free travel the check is off;
    * only :data:`IMPLAUSIBLE_FRAMES` IMU frames in a row beyond the bound are evidence.

    ``residual_ratio_max`` keeps the largest ``|a_imu - a_springs| / bound`` seen: how close
    the real car (or the HIL) came; the exit summary reports it.
    """

    VELOCITY_FACTOR = 2.0
    VELOCITY_MARGIN = 0.1
    FORCE_FACTOR = 1.3
    ACCEL_MARGIN = 2.0
    STOP_MARGIN = 0.005
    IMPLAUSIBLE_FRAMES = 10

    def __init__(
        self, vehicle: VehicleConfig, damper_map: DamperMap, travel_period_s: float, span: int = 10
    ) -> None:
        corners = vehicle.corner_list()
        self._k = [c.spring_stiffness for c in corners]
        self._mass = sum(c.sprung_mass for c in corners)
        self._lo = [-(c.bump_stop_compression - self.STOP_MARGIN) for c in corners]
        self._hi = [c.bump_stop_extension - self.STOP_MARGIN for c in corners]
        self.span = span
        self._dt_span = span * travel_period_s
        self._travel: deque[Sequence[float]] = deque(maxlen=span + 1)
        self._speeds: deque[float] = deque(maxlen=span)  # largest |v_i| of each frame
        self.set_damper_map(damper_map)
        self._over = 0
        self.residual_ratio_max = 0.0
        self.checked = 0

    def set_damper_map(self, damper_map: DamperMap) -> None:
        """The envelope of a (reloaded) damper map."""
        v = damper_map.velocity_grid
        speeds = np.unique(np.abs(v))
        currents = damper_map.current_grid
        env = np.array(
            [
                float(np.max(np.abs(damper_map.forces(np.array([s, -s])[:, None], currents))))
                for s in speeds
            ]
        )
        self._env_v: list[float] = speeds.tolist()
        self._env_f: list[float] = np.maximum.accumulate(env).tolist()
        if len(speeds) >= 2 and speeds[-1] > speeds[-2]:
            slope = (env[-1] - env[-2]) / (speeds[-1] - speeds[-2])
        else:
            slope = 0.0
        self._env_slope = max(0.0, float(slope))

    def damper_force_bound(self, speed: float) -> float:
        """``F_env(|v|)`` [N] (before ``FORCE_FACTOR``)."""
        vv, ff = self._env_v, self._env_f
        if speed >= vv[-1]:
            return ff[-1] + self._env_slope * (speed - vv[-1])
        return float(np.interp(speed, vv, ff))

    def travel(self, travel: Sequence[float]) -> None:
        """Account one accepted TRAVEL frame [m]."""
        self._travel.append(tuple(travel))
        if len(self._travel) > self.span:
            old = self._travel[0]
            self._speeds.append(
                max(abs(a - b) for a, b in zip(travel, old, strict=True)) / self._dt_span
            )

    def bound(self) -> float | None:
        """The largest plausible ``|a_imu - a_springs|`` [m/s^2] now, None while unknown (too
        few TRAVEL frames) or off (a corner near an end stop)."""
        if not self._speeds:
            return None
        tr = self._travel[-1]
        if any(x < lo or x > hi for x, lo, hi in zip(tr, self._lo, self._hi, strict=True)):
            return None
        speed = self.VELOCITY_FACTOR * max(self._speeds) + self.VELOCITY_MARGIN
        force = self.FORCE_FACTOR * len(tr) * self.damper_force_bound(speed)
        return force / self._mass + self.ACCEL_MARGIN

    def spring_accel(self) -> float:
        """``sum -kp_i travel_i / M`` [m/s^2] of the latest travel."""
        tr = self._travel[-1]
        return -sum(k * x for k, x in zip(self._k, tr, strict=True)) / self._mass

    def imu(self, heave_accel: float) -> str | None:
        """Check one accepted IMU frame's heave acceleration [m/s^2]; a text when it is the
        :data:`IMPLAUSIBLE_FRAMES`-th in a row beyond the bound (and every one after)."""
        b = self.bound()
        if b is None:
            self._over = 0
            return None
        a_springs = self.spring_accel()
        residual = heave_accel - a_springs
        ratio = abs(residual) / b
        self.checked += 1
        self.residual_ratio_max = max(self.residual_ratio_max, ratio)
        if ratio <= 1.0:
            self._over = 0
            return None
        self._over += 1
        if self._over < self.IMPLAUSIBLE_FRAMES:
            return None
        return (
            f"IMU heave acceleration {heave_accel:.2f} m/s^2 does not fit the suspension "
            f"({a_springs:.2f} m/s^2 from the springs, dampers at most +-{b:.2f} m/s^2) for "
            f"{self._over} frames"
        )


class BusMonitor:
    """The three detectors and the bus alarm (see the module docstring).

    ``frame_timestamps``: use the frames' receive timestamps for the rate check (False in
    lockstep, where the daemon's clock is the simulated time).
    """

    def __init__(
        self,
        db: Database,
        cfg: Config,
        damper_map: DamperMap,
        *,
        frame_timestamps: bool = True,
        own: Iterable[type[Sample]] = OWN_MESSAGES,
        watched: Iterable[type[Sample]] = WATCHED_MESSAGES,
    ) -> None:
        self.own_ids: dict[int, str] = {}
        for t in own:
            spec = db.spec_for(t)
            self.own_ids[spec.frame_id] = spec.name
        self._patterns: dict[str, _Pattern] = {}
        self._rates: dict[int, tuple[str, _Rate]] = {}
        for t in watched:
            spec = db.spec_for(t)
            if spec.compiled.e2e is not None:
                self._patterns[spec.name] = _Pattern()
            if spec.cycle_time:
                self._rates[spec.frame_id] = (spec.name, _Rate(spec.cycle_time))
        self._imu_id = db.spec_for(ImuSample).frame_id
        self._travel_id = db.spec_for(TravelSample).frame_id
        travel_period = db.spec_for(TravelSample).cycle_time or 1.0 / cfg.controller.rate_hz
        self.heave = HeavePlausibility(cfg.vehicle, damper_map, travel_period)
        self.frame_timestamps = frame_timestamps
        self.evidence: Counter[str] = Counter()
        """Evidence by ``"<kind> <MESSAGE>"`` (foreign frames, two-sender findings, runs of
        implausible IMU frames)."""
        self.foreign_frames = 0
        self.alarms = 0
        """Times the alarm was raised (from clear)."""
        self.kind = BusAlarm.NONE
        self.reason = ""
        self._until = -math.inf
        self._logged: dict[str, float] = {}

    # ---- per frame ------------------------------------------------------------------------

    def frame(
        self,
        msg: can.Message,
        now: float,
        sample: Sample | None,
        rejection: Rejection | None,
        gap: bool = False,
    ) -> list[Evidence]:
        """Look at one received frame after the receiver judged it (``sample`` if accepted,
        else ``rejection``; ``gap``: its counter skipped frames). The evidence found now, if
        any (each piece counts and holds the alarm; :meth:`should_log` says which to journal)."""
        fid = msg.arbitration_id
        if msg.is_error_frame or msg.is_extended_id:
            return []
        own = self.own_ids.get(fid)
        if own is not None:
            if not msg.is_rx:
                return []  # our own frame looped back (receive_own_messages), not a sender
            self.foreign_frames += 1
            text = f"another node sends {own} (0x{fid:03X}), the controller's own message"
            return [self._raise(Evidence(BusAlarm.FOREIGN_SENDER, own, text), now)]
        found: list[Evidence] = []
        rate = self._rates.get(fid)
        if rate is not None:
            name, r = rate
            t = float(msg.timestamp) if self.frame_timestamps and msg.timestamp else now
            n = r.add(t)
            if n is not None:
                text = (
                    f"two senders of {name}: {n} frames within {r.window:g} s, its cycle time "
                    f"allows {RATE_WINDOW_CYCLES}"
                )
                found.append(Evidence(BusAlarm.TWO_SENDERS, name, text))
            pattern = self._patterns.get(name)
            if pattern is not None:
                if sample is not None:
                    outcome = "a"
                elif rejection is not None and rejection.reason is RejectReason.COUNTER_REPEAT:
                    outcome = "r"
                else:
                    outcome = ""
                jump = rejection is not None and rejection.reason is RejectReason.COUNTER_JUMP
                repeats = pattern.add(outcome, gap or jump)
                if repeats >= PATTERN_REPEATS and len(pattern.gaps) < repeats and not found:
                    text = (
                        f"two senders of {name}: {repeats} counter repeats between good frames "
                        f"in its last {PATTERN_FRAMES} frames"
                    )
                    found.append(Evidence(BusAlarm.TWO_SENDERS, name, text))
        if sample is not None:
            if fid == self._travel_id and isinstance(sample, TravelSample):
                self.heave.travel(sample.travel)
            elif fid == self._imu_id and isinstance(sample, ImuSample):
                implausible = self.heave.imu(sample.heave_accel)
                if implausible is not None:
                    found.append(Evidence(BusAlarm.IMPLAUSIBLE, "IMU", implausible))
        return [self._raise(ev, now) for ev in found]

    def _raise(self, ev: Evidence, now: float) -> Evidence:
        self.evidence[f"{ev.kind.name.lower()} {ev.message}"] += 1
        if not self.active(now):
            self.alarms += 1
        if not self.active(now) or ev.kind >= self.kind:
            # the alarm names the most serious kind seen while it lasts
            self.kind, self.reason = ev.kind, ev.text
        self._until = now + ALARM_HOLD_S
        return ev

    def should_log(self, ev: Evidence, now: float) -> bool:
        """Whether this evidence goes to the journal: the first of its kind and message, then
        at most every :data:`EVENT_INTERVAL_S` (all of it is counted regardless)."""
        key = f"{ev.kind.name} {ev.message}"
        last = self._logged.get(key)
        if last is not None and now - last < EVENT_INTERVAL_S:
            return False
        self._logged[key] = now
        return True

    # ---- alarm ----------------------------------------------------------------------------

    def active(self, now: float) -> bool:
        return now < self._until

    def alarm(self, now: float) -> str:
        """The alarm's reason while raised, "" when clear (``HealthInputs.bus_alarm``)."""
        if now < self._until:
            return self.reason
        if self.kind is not BusAlarm.NONE:
            self.kind, self.reason = BusAlarm.NONE, ""
        return ""

    def alarm_kind(self, now: float) -> BusAlarm:
        self.alarm(now)
        return self.kind
