"""The daemon's side of the CAN matrix: received samples in, cycle inputs out, frames back.

Thin glue over :mod:`semiactive.firmware_interface` (which owns decoding, counters, CRCs,
validity and duty<->current) so that :mod:`semiactive.daemon.daemon` reads as read -> update ->
write. Also turns the control step's outputs into the cycle record's
(:class:`semiactive.recording.CornerOutputs`).
"""

from __future__ import annotations

import logging
import math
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
    SyncFrame,
    TravelSample,
)
from semiactive.firmware_interface.secoc import Authenticator, SecOCKey, Verifier
from semiactive.recording import OUTPUT_FIELDS, CornerOutputs, Estimates4

log = logging.getLogger("semiactive.daemon")

_TRACKED = frozenset({ImuSample, TravelSample, AmplifierStatus, SyncFrame})

# CAN error-frame class bits (linux/can/error.h): the ones worth an event.
_CAN_ERR_BUSOFF = 0x40
_CAN_ERR_RESTARTED = 0x100
_CAN_ERR_CRTL = 0x04


@dataclass(frozen=True, slots=True)
class CycleInputs:
    """What the read phase hands the update phase."""

    health: HealthInputs
    imu: ImuSample | None
    travel: tuple[float, float, float, float]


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
            )
            self.authenticators = {n: a for n, a in authenticators.items() if n in sent_names}
        self.plausibility = TravelPlausibility(cfg.safety)
        status_period = db.spec_for(ControllerStatus).cycle_time
        self.status_period_s: float = status_period if status_period else 0.05
        self._heartbeat = 0

    # ---- receive --------------------------------------------------------------------------

    def receive(self, msg: can.Message, now: float) -> Sample | None:
        """The decoded sample of a good frame, None for a rejected or untracked one."""
        sample = self.receiver.receive(msg, now)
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
        if self.receiver.is_valid(sample_type, now):
            return SignalHealth(True)
        last = self.receiver.last_good_time(sample_type)
        if last is None:
            return SignalHealth(False, "not received yet")
        rej = self.receiver.last_rejection
        spec = self.db.spec_for(sample_type)
        period = spec.cycle_time or 0.0
        if period and now - last > period * self.cfg.safety.stale_cycles:
            return SignalHealth(False, f"stale (no valid frame for {1e3 * (now - last):.0f} ms)")
        if rej is not None and rej.message == spec.name:
            return SignalHealth(False, f"invalid ({rej.reason.value})")
        return SignalHealth(False, "invalid (waiting for consecutive good frames)")

    def read_inputs(self, now: float) -> CycleInputs:
        """The read phase: latest valid samples and the health of each."""
        r = self.receiver
        imu_h = self._signal(ImuSample, now)
        travel_h = self._signal(TravelSample, now)
        amp_h = self._signal(AmplifierStatus, now)
        travel_s = r.latest(TravelSample)
        travel = travel_s.travel if travel_s is not None else (0.0, 0.0, 0.0, 0.0)
        per_corner = [
            travel_h if not travel_h.ok else self.plausibility.health(i)
            for i in range(len(CORNERS))
        ]
        amp = r.latest(AmplifierStatus)
        faults = int(amp.faults) if (amp is not None and amp_h.ok) else 0
        fault_text = _fault_text(amp) if faults and amp is not None else ""
        imu = r.latest(ImuSample) if imu_h.ok else None
        return CycleInputs(HealthInputs(imu_h, per_corner, amp_h, faults, fault_text), imu, travel)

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
    ) -> can.Message:
        """One CONTROLLER_STATUS frame; the heartbeat advances by one per frame."""
        a = [min(max(float(x), 0.0), 1.0) if math.isfinite(x) else 0.0 for x in alphas]
        hb = self._heartbeat
        self._heartbeat = (hb + 1) % 256
        flags = (bool(degraded[0]), bool(degraded[1]), bool(degraded[2]), bool(degraded[3]))
        return self.encoder.encode(
            ControllerStatus(mode, (a[0], a[1], a[2], a[3]), min(overruns, 65535), hb, flags)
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
