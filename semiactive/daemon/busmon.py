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

Frames the SecOC verifier refused (``mac``, ``freshness``) are not counted by the two-sender
checks: an authenticated message has its own failure behaviour (docs/security.md), and the
forged frames never reach the controller. A SecOC variant's ID shares the checks of the
message it carries (the own-ID check included).

Policy (docs/daemon.md, "Bus alarm"): evidence raises the *bus alarm*, which holds for
:data:`ALARM_HOLD_S` after the last evidence; while it is raised the daemon is in FAILSAFE
(``HealthInputs.bus_alarm``: every corner at ``failsafe_current``) and BUS_HEALTH says why
(the kind of the evidence that raised it, kept until it clears). It
clears by itself once the evidence has stopped for the hold time (the ordinary recovery then
needs ``valid_after`` good frames). Every piece of evidence is counted
(:attr:`BusMonitor.evidence`, the exit summary, the BUS_HEALTH frame).

Pure logic like :mod:`semiactive.daemon.health`: every method takes ``now`` [s] from the caller.
"""

from __future__ import annotations

import math
from bisect import bisect_right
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


_AUTHENTICATION = frozenset({RejectReason.MAC, RejectReason.FRESHNESS})
"""Rejections of the SecOC verifier: authenticated messages have their own failure behaviour
(docs/security.md: invalid at once, valid again after ``valid_after`` verified frames); the
two-sender checks are for what is not authenticated."""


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


@dataclass(slots=True)
class _Watch:
    """One message the controller reads: its checks (``role`` 1 IMU, 2 TRAVEL, 0 other)."""

    name: str
    rate: _Rate | None
    pattern: _Pattern | None
    role: int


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
            # start counting afresh: a second sender that goes on trips again within 0.75 s (at
            # twice the rate), one that has stopped does not keep the alarm up for a window
            times.clear()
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
        if len(corners) != 4:
            raise ValueError(f"need 4 corners, got {len(corners)}")
        self._k = [c.spring_stiffness for c in corners]
        self._mass = sum(c.sprung_mass for c in corners)
        self._lo = [-(c.bump_stop_compression - self.STOP_MARGIN) for c in corners]
        self._hi = [c.bump_stop_extension - self.STOP_MARGIN for c in corners]
        self.span = span
        self._inv_dt_span = 1.0 / (span * travel_period_s)
        self._travel: deque[tuple[float, float, float, float]] = deque(maxlen=span + 1)
        self._speeds: deque[float] = deque(maxlen=span)  # largest |v_i| of each frame
        self.set_damper_map(damper_map)
        self._bound: float | None = None
        self._spring = 0.0
        self._over = 0
        self.residual_ratio_max = 0.0
        self.checked = 0

    def set_damper_map(self, damper_map: DamperMap) -> None:
        """The envelope of a (reloaded) damper map."""
        speeds = np.unique(np.abs(damper_map.velocity_grid))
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
        """``F_env(|v|)`` [N] (before ``FORCE_FACTOR``), linear between the map's velocities."""
        vv, ff = self._env_v, self._env_f
        if speed >= vv[-1]:
            return ff[-1] + self._env_slope * (speed - vv[-1])
        j = bisect_right(vv, speed)
        if j == 0:
            return ff[0]
        v0, v1 = vv[j - 1], vv[j]
        return ff[j - 1] + (ff[j] - ff[j - 1]) * (speed - v0) / (v1 - v0)

    def travel(self, travel: Sequence[float]) -> None:
        """Account one accepted TRAVEL frame [m]: the springs' acceleration and the bound."""
        t0, t1, t2, t3 = travel
        ring = self._travel
        ring.append((t0, t1, t2, t3))
        k = self._k
        self._spring = -(k[0] * t0 + k[1] * t1 + k[2] * t2 + k[3] * t3) / self._mass
        if len(ring) <= self.span:
            return
        o0, o1, o2, o3 = ring[0]
        step = max(abs(t0 - o0), abs(t1 - o1), abs(t2 - o2), abs(t3 - o3))
        self._speeds.append(step * self._inv_dt_span)
        lo, hi = self._lo, self._hi
        if (
            t0 < lo[0]
            or t1 < lo[1]
            or t2 < lo[2]
            or t3 < lo[3]
            or t0 > hi[0]
            or t1 > hi[1]
            or t2 > hi[2]
            or t3 > hi[3]
        ):
            self._bound = None  # near an end stop: Fes unknown
            return
        speed = self.VELOCITY_FACTOR * max(self._speeds) + self.VELOCITY_MARGIN
        force = self.FORCE_FACTOR * 4.0 * self.damper_force_bound(speed)
        self._bound = force / self._mass + self.ACCEL_MARGIN

    def bound(self) -> float | None:
        """The largest plausible ``|a_imu - a_springs|`` [m/s^2] now, None while unknown (too
        few TRAVEL frames) or off (a corner near an end stop)."""
        return self._bound

    def spring_accel(self) -> float:
        """``sum -kp_i travel_i / M`` [m/s^2] of the latest travel."""
        return self._spring

    def imu(self, heave_accel: float) -> str | None:
        """Check one accepted IMU frame's heave acceleration [m/s^2]; a text when it is the
        :data:`IMPLAUSIBLE_FRAMES`-th in a row beyond the bound (and every one after)."""
        b = self._bound
        if b is None:
            self._over = 0
            return None
        ratio = abs(heave_accel - self._spring) / b
        self.checked += 1
        if ratio > self.residual_ratio_max:
            self.residual_ratio_max = ratio
        if ratio <= 1.0:
            self._over = 0
            return None
        self._over += 1
        if self._over < self.IMPLAUSIBLE_FRAMES:
            return None
        return (
            f"IMU heave acceleration {heave_accel:.2f} m/s^2 does not fit the suspension "
            f"({self._spring:.2f} m/s^2 from the springs, dampers at most +-{b:.2f} m/s^2) for "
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
        self._watched: dict[int, _Watch] = {}
        imu_id = db.spec_for(ImuSample).frame_id
        travel_id = db.spec_for(TravelSample).frame_id
        for t in watched:
            spec = db.spec_for(t)
            role = 1 if spec.frame_id == imu_id else 2 if spec.frame_id == travel_id else 0
            self._watched[spec.frame_id] = _Watch(
                spec.name,
                _Rate(spec.cycle_time) if spec.cycle_time else None,
                _Pattern() if spec.compiled.e2e is not None else None,
                role,
            )
        for layout in db.secured.values():
            # SecOC's CAN FD variants (docs/security.md) carry the same message on another ID:
            # the controller's own ones are its own IDs too, a read one shares its checks
            if layout.authentic_id in self.own_ids:
                self.own_ids[layout.frame_id] = layout.name
            if layout.authentic_id in self._watched:
                self._watched[layout.frame_id] = self._watched[layout.authentic_id]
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
    ) -> Sequence[Evidence]:
        """Look at one received frame after the receiver judged it (``sample`` if accepted,
        else ``rejection``; ``gap``: its counter skipped frames). The evidence found now, if
        any (each piece counts and holds the alarm; :meth:`should_log` says which to journal)."""
        fid = msg.arbitration_id
        w = self._watched.get(fid)
        if w is None:
            own = self.own_ids.get(fid)
            if own is None or not msg.is_rx or msg.is_error_frame or msg.is_extended_id:
                return ()  # not ours, or our own frame looped back (receive_own_messages)
            self.foreign_frames += 1
            text = f"another node sends {own} (0x{fid:03X}), the controller's own message"
            return (self._raise(Evidence(BusAlarm.FOREIGN_SENDER, own, text), now),)
        if msg.is_error_frame or msg.is_extended_id:
            return ()
        if rejection is not None and rejection.reason in _AUTHENTICATION:
            return ()  # SecOC judged it: an attacker's frame, handled as docs/security.md says
        found: list[Evidence] | None = None
        r = w.rate
        if r is not None:
            n = r.add(float(msg.timestamp) if self.frame_timestamps and msg.timestamp else now)
            if n is not None:
                text = (
                    f"two senders of {w.name}: {n} frames within {r.window:g} s, its cycle "
                    f"time allows {RATE_WINDOW_CYCLES}"
                )
                found = [Evidence(BusAlarm.TWO_SENDERS, w.name, text)]
        pattern = w.pattern
        if pattern is not None:
            reason = rejection.reason if rejection is not None else None
            if sample is not None:
                outcome = "a"
            elif reason is RejectReason.COUNTER_REPEAT:
                outcome = "r"
            else:
                outcome = ""
            repeats = pattern.add(outcome, gap or reason is RejectReason.COUNTER_JUMP)
            if repeats >= PATTERN_REPEATS and len(pattern.gaps) < repeats and found is None:
                text = (
                    f"two senders of {w.name}: {repeats} counter repeats between good frames "
                    f"in its last {PATTERN_FRAMES} frames"
                )
                found = [Evidence(BusAlarm.TWO_SENDERS, w.name, text)]
        if sample is not None and w.role:
            if w.role == 2:
                self.heave.travel(sample.travel)  # type: ignore[union-attr]
            else:
                implausible = self.heave.imu(sample.heave_accel)  # type: ignore[union-attr]
                if implausible is not None:
                    found = found or []
                    found.append(Evidence(BusAlarm.IMPLAUSIBLE, "IMU", implausible))
        if found is None:
            return ()
        return [self._raise(ev, now) for ev in found]

    def _raise(self, ev: Evidence, now: float) -> Evidence:
        self.evidence[f"{ev.kind.name.lower()} {ev.message}"] += 1
        if not self.active(now):
            # the alarm keeps the name of the evidence that raised it until it clears (like the
            # mode transition's reason); what else came meanwhile is counted in ``evidence``
            self.alarms += 1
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
