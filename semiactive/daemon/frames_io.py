"""The daemon's side of the CAN matrix: received samples in, cycle inputs out, frames back.

Thin glue over :mod:`semiactive.firmware_interface` (which owns decoding, counters, CRCs,
validity and duty<->current) so that :mod:`semiactive.daemon.daemon` reads as read -> update ->
write. Also turns the control step's outputs into the cycle record's
(:class:`semiactive.recording.CornerOutputs`).
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, TypeGuard

import can

from semiactive.config import CORNERS, Config
from semiactive.control.pipeline import CornerResult
from semiactive.daemon.health import HealthInputs, SignalHealth, TravelPlausibility
from semiactive.firmware_interface.amplifier import duties_for_currents
from semiactive.firmware_interface.codec import (
    Database,
    FrameEncoder,
    FrameReceiver,
    secure_link,
)
from semiactive.firmware_interface.frames import (
    AmplifierStatus,
    ControllerMode,
    ControllerStatus,
    DamperCommand,
    ImuSample,
    Sample,
    SpeedSample,
    SyncFrame,
    TravelSample,
)
from semiactive.firmware_interface.secoc import Authenticator, SecOCKey, Verifier
from semiactive.recording import OUTPUT_FIELDS, CornerOutputs, Estimates4

log = logging.getLogger("semiactive.daemon")

_TIME_EPS = 1e-9
"""[s] Ages are differences of clocks counted in periods (lockstep: ``k * dt``): 10 periods
must be 10 periods, not 10 periods + one rounding error."""

_TRACKED = frozenset({ImuSample, TravelSample, AmplifierStatus, SyncFrame, SpeedSample})

# CAN error-frame class bits (linux/can/error.h): the ones worth an event.
_CAN_ERR_BUSOFF = 0x40
_CAN_ERR_RESTARTED = 0x100
_CAN_ERR_CRTL = 0x04


@dataclass(frozen=True, slots=True)
class CycleInputs:
    """What the read phase hands the update phase."""

    health: HealthInputs
    imu: ImuSample | None
    """The newest IMU sample if the control step may run on it (see ``usable``), else None."""
    travel: tuple[float, float, float, float]
    usable: bool = True
    """IMU and TRAVEL samples young enough to control on (``safety.hold_periods``)."""
    speed: float | None = None
    """The newest VEHICLE_SPEED [m/s] while it is usable (``safety.hold_periods`` of its DBC
    cycle time), else None: the wheelbase preview falls back to none without it."""
    fresh: bool = True
    """A new IMU or TRAVEL frame was accepted since the last cycle (False: the samples are
    held ones, the estimator predicts instead of correcting)."""


class FrameIO:
    """Receiver, encoder and the last-known values of one daemon."""

    def __init__(self, db: Database, cfg: Config, secoc_key: SecOCKey | None = None) -> None:
        self.db = db
        self.cfg = cfg
        self.encoder = FrameEncoder(db)
        self.receiver = FrameReceiver(db, cfg.safety, accept=_TRACKED)
        sec = cfg.security
        self.authenticators: dict[str, Authenticator] = {}
        """SecOC: the authenticators of the messages this daemon sends (DAMPER_COMMAND)."""
        self.verifiers: dict[str, Verifier] = {}
        """SecOC: the verifiers of the messages it receives (IMU)."""
        if sec.authenticate:
            if secoc_key is None:
                raise ValueError("security.authenticate is set: FrameIO needs the SecOC key")
            sent = {ControllerStatus, DamperCommand}  # what the daemon sends
            sent_names = {db.spec_for(t).name for t in sent}
            authenticators, self.verifiers = secure_link(
                db,
                sec.authenticate,
                secoc_key,
                encoder=self.encoder,
                receiver=self.receiver,
                window=sec.acceptance_window,
                resync_window=sec.resync_window,
            )
            self.authenticators = {n: a for n, a in authenticators.items() if n in sent_names}
        self.plausibility = TravelPlausibility(cfg.safety)
        status_period = db.spec_for(ControllerStatus).cycle_time
        self.status_period_s: float = status_period if status_period else 0.05
        self._heartbeat = 0
        self._names: dict[type[Any], str] = {t: db.spec_for(t).name for t in _TRACKED}
        self._rejected_since_valid: dict[str, Counter[str]] = {}
        """Per message name: rejected frames by reason since its last good frame that left it
        valid (a frozen counter's occasional accepted frame does not clear them)."""
        self._last_valid: dict[str, float] = {}
        """Per message name: the last cycle time [s] it was valid at."""
        self._seen = (-1, -1)
        """Accepted IMU and TRAVEL frames at the last read (a change = a fresh sample)."""
        fs = cfg.safety.failsafe_current
        self.failsafe_duties = self.duties([fs] * len(CORNERS))
        """The duties of ``safety.failsafe_current`` on every corner (checked at start)."""

    # ---- receive --------------------------------------------------------------------------

    def receive(self, msg: can.Message, now: float) -> Sample | None:
        """The decoded sample of a good frame, None for a rejected or untracked one."""
        sample = self.receiver.receive(msg, now)
        if sample is None:
            rej = self.receiver.last_rejection
            if rej is not None:  # what happened since the message was last valid
                counts = self._rejected_since_valid.setdefault(rej.message, Counter())
                counts[rej.reason.value] += 1
            return None
        kind = type(sample)
        if kind in self._names and self.receiver.is_valid(kind, now):
            self._rejected_since_valid.pop(self._names[kind], None)
        if isinstance(sample, TravelSample):
            self.plausibility.update(sample.travel)
        return sample

    @staticmethod
    def is_sync(sample: Sample) -> TypeGuard[SyncFrame]:
        return isinstance(sample, SyncFrame)

    @staticmethod
    def is_imu(sample: Sample) -> TypeGuard[ImuSample]:
        return isinstance(sample, ImuSample)

    @staticmethod
    def sync_cycle(sample: SyncFrame) -> int:
        return int(sample.cycle)

    def rejected(self) -> int:
        return int(self.receiver.stats.rejected)

    def note_error_frame(self, msg: can.Message, event: Callable[[str, str, int], None]) -> None:
        """Bus-off and controller errors become events (the kernel restarts the controller)."""
        cls = msg.arbitration_id
        if cls & _CAN_ERR_BUSOFF:
            event("bus", "CAN controller bus-off (automatic restart via restart-ms)", logging.ERROR)
        elif cls & _CAN_ERR_RESTARTED:
            event("bus", "CAN controller restarted after bus-off", logging.WARNING)
        elif cls & _CAN_ERR_CRTL:
            log.debug("CAN controller error frame %s", bytes(msg.data).hex())

    def _signal(self, sample_type: type[Any], now: float) -> SignalHealth:
        """The degradation rules of :mod:`semiactive.daemon.health` for one message.

        *valid* is the receiver's strict rule (``valid_after`` good frames in a row, none more
        than ``stale_cycles`` periods apart); *usable* while the newest accepted sample is at
        most ``hold_periods`` DBC cycle times old; *lost* (``ok`` False) once the message has
        been invalid (since its last good frame, or since it was last valid if that is earlier)
        for more than ``timeout_periods``: a silent sender, a burst of bad
        frames and a frozen counter (whose frames the receiver takes one in ``stale_cycles``
        as a new reference, never ``valid_after`` in a row) all end there."""
        spec = self.db.spec_for(sample_type)
        name = spec.name
        last = self.receiver.last_good_time(sample_type)
        valid = self.receiver.is_valid(sample_type, now)
        period = spec.cycle_time or 0.0
        safety = self.cfg.safety
        usable = last is not None and (
            not period or now - last <= period * safety.hold_periods + _TIME_EPS
        )
        if valid:
            self._last_valid[name] = now
            return SignalHealth(True, "", valid=True, usable=usable)
        if last is None:
            return SignalHealth(False, "not received yet" + self._rejected_text(name, ""))
        since = self._last_valid.get(name)
        if since is None:
            return SignalHealth(False, "not valid yet" + self._rejected_text(name, ""))
        if not period:  # no DBC cycle time: only the receiver's judgement
            return SignalHealth(False, "invalid" + self._rejected_text(name, ""))
        # a silent sender or bad frames: the validity really ended with the last good frame;
        # a frozen counter: frames are accepted now and then, but the message is not valid
        invalid_for = now - min(since, last)
        if invalid_for > period * safety.timeout_periods + _TIME_EPS:
            if now - last > period * safety.timeout_periods + _TIME_EPS:
                none = " (stale: no frame arrived)"
            else:
                none = f" (fewer than {safety.valid_after} good frames in a row)"
            return SignalHealth(
                False,
                f"lost: not valid for {1e3 * invalid_for:.1f} ms" + self._rejected_text(name, none),
            )
        return SignalHealth(True, "", valid=False, usable=usable)

    def _rejected_text(self, name: str, none: str) -> str:
        """``", 12 frames rejected (crc 10, counter_jump 2)"`` since ``name`` was last valid,
        or ``none`` if none was rejected."""
        counts = self._rejected_since_valid.get(name)
        if not counts:
            return none
        total = sum(counts.values())
        by_reason = ", ".join(f"{reason} {n}" for reason, n in counts.most_common())
        return f", {total} frame{'s' if total != 1 else ''} rejected ({by_reason})"

    def read_inputs(self, now: float) -> CycleInputs:
        """The read phase: latest valid samples and the health of each."""
        r = self.receiver
        imu_h = self._signal(ImuSample, now)
        travel_h = self._signal(TravelSample, now)
        amp_h = self._signal(AmplifierStatus, now)
        travel_s = r.latest(TravelSample)
        travel = travel_s.travel if travel_s is not None else (0.0, 0.0, 0.0, 0.0)
        per_corner = []
        for i in range(len(CORNERS)):
            stuck = self.plausibility.health(i)
            per_corner.append(travel_h if stuck.ok or not travel_h.ok else stuck)
        amp = r.latest(AmplifierStatus)
        faults = int(amp.faults) if (amp is not None and amp_h.ok) else 0
        fault_text = _fault_text(amp) if faults and amp is not None else ""
        usable = bool(imu_h.usable) and bool(travel_h.usable)
        imu = r.latest(ImuSample) if usable else None
        seen = (r.accepted(ImuSample), r.accepted(TravelSample))
        fresh = seen != self._seen
        self._seen = seen
        return CycleInputs(
            HealthInputs(imu_h, per_corner, amp_h, faults, fault_text),
            imu,
            travel,
            usable,
            self._speed(now),
            fresh,
        )

    def _speed(self, now: float) -> float | None:
        """VEHICLE_SPEED [m/s] if a sample is young enough to use (never a health input: a
        missing speed only switches the preview off)."""
        sample = self.receiver.latest(SpeedSample)
        if sample is None or not self._signal(SpeedSample, now).usable:
            return None
        return float(sample.speed)

    # ---- write guard ----------------------------------------------------------------------

    def safe_duties(
        self, currents: Sequence[float]
    ) -> tuple[tuple[float, float, float, float], str | None]:
        """The duties for ``currents`` [A], or the failsafe duties and what was wrong.

        The write phase's last line of defence: a current that is not a finite number in
        ``[0, amplifier.max_current]``, or a conversion that fails or gives a duty outside
        ``[0, 1]``, is never sent; the failsafe current's duty goes out instead."""
        limit = self.cfg.amplifier.max_current
        problem: str | None = None
        if len(currents) != len(CORNERS):
            problem = f"{len(currents)} currents for {len(CORNERS)} corners"
        else:
            bad = [
                f"{c} {float(x)!r} A"
                for c, x in zip(CORNERS, currents, strict=True)
                if not (math.isfinite(x) and 0.0 <= x <= limit)
            ]
            if bad:
                problem = f"current outside [0, {limit:g}] A: " + ", ".join(bad)
        if problem is None:
            try:
                duties = self.duties(currents)
            except (ValueError, ArithmeticError) as exc:
                problem = f"duty conversion failed: {exc}"
            else:
                if all(math.isfinite(d) and 0.0 <= d <= 1.0 for d in duties):
                    return duties, None
                problem = f"duty outside [0, 1]: {duties}"
        return self.failsafe_duties, problem

    # ---- send -----------------------------------------------------------------------------

    def duties(self, currents: Sequence[float]) -> tuple[float, float, float, float]:
        """Coil currents [A] -> PWM duty 0..1 per corner (the amplifier's calibration)."""
        return duties_for_currents(
            (currents[0], currents[1], currents[2], currents[3]), self.cfg.amplifier
        )

    def command(
        self, duties: tuple[float, float, float, float], mode: ControllerMode, sync: int | None
    ) -> can.Message:
        """One DAMPER_COMMAND frame (counter and CRC filled in by the encoder)."""
        return self.encoder.encode(DamperCommand(duties, True, mode, sync))

    def status(
        self,
        mode: ControllerMode,
        alphas: Sequence[float],
        overruns: int,
        degraded: Sequence[bool],
        log_down: bool = False,
    ) -> can.Message:
        """One CONTROLLER_STATUS frame; the heartbeat advances by one per frame."""
        a = [min(max(float(x), 0.0), 1.0) if math.isfinite(x) else 0.0 for x in alphas]
        hb = self._heartbeat
        self._heartbeat = (hb + 1) % 256
        flags = (bool(degraded[0]), bool(degraded[1]), bool(degraded[2]), bool(degraded[3]))
        return self.encoder.encode(
            ControllerStatus(
                mode, (a[0], a[1], a[2], a[3]), min(overruns, 65535), hb, flags, log_down
            )
        )


def _fault_text(amp: AmplifierStatus) -> str:
    names = [f.name.lower() for f in type(amp.faults) if f and f in amp.faults and f.name]
    chans = [c for c, bad in zip(CORNERS, amp.channel_faults, strict=True) if bad]
    return ", ".join(names) + (f" on {', '.join(chans)}" if chans else "")


def _num(x: float) -> float | None:
    return x if math.isfinite(x) else None  # JSON has no nan


def _four(values: Sequence[float]) -> Estimates4:
    return (_num(values[0]), _num(values[1]), _num(values[2]), _num(values[3]))


_STATE_FIELDS = (
    "sprung_accel",
    "travel",
    "sprung_velocity",
    "rattle_velocity",
    "rattle_accel",
    "unsprung_velocity",
    "unsprung_accel",
    "tire_force",
)
"""CornerOutputs' fields taken from the estimator's CornerState, in CornerOutputs' order..."""
_RESULT_FIELDS = ("alpha_f", "alpha_s", "alpha", "force_demand")
"""... then those taken from the CornerResult itself."""
assert _STATE_FIELDS + _RESULT_FIELDS == OUTPUT_FIELDS, "CornerOutputs changed: update these"


def corner_outputs(results: Sequence[CornerResult]) -> CornerOutputs:
    """The control step's per-corner outputs as the cycle record holds them (nan -> None)."""
    states = [r.state for r in results]
    return CornerOutputs(
        *(_four([getattr(s, name) for s in states]) for name in _STATE_FIELDS),
        *(_four([getattr(r, name) for r in results]) for name in _RESULT_FIELDS),
    )
