"""The simulated vehicle as a CAN node: sensor frames out, damper commands in, faults on cue.

Three parts, so that the physics and the frames never depend on the clock or the transport:

* :class:`VehicleNodeCore` (pure: no bus, no clock) is the vehicle of the offline closed loop
  (:mod:`semiactive.hil_sim.simulate`: the same plant, road, manoeuvres and seeded sensors) with
  a CAN face and the amplifier of :class:`~semiactive.firmware_interface.amplifier.
  AmplifierContract`. :meth:`~VehicleNodeCore.start` gives the frames due at ``t = 0``; each
  :meth:`~VehicleNodeCore.step` advances the plant one period with what the amplifier applies
  (the latest accepted command, or its fallback duty once commands stopped for longer than
  ``amplifier.command_timeout``) and returns the frames due at the new time.
  :meth:`~VehicleNodeCore.receive` takes a received frame. The scenario's faults
  (:mod:`semiactive.hil_sim.faults`) are applied to the frames here.
* :class:`LockstepClock` drives it deterministically: send the frames of cycle ``k``, send
  ``SYNC(k)``, wait for the DAMPER_COMMAND echoing ``k``, advance. As fast as the CPUs allow;
  the daemon runs with ``trigger: sync``.
* :class:`RealtimeClock` drives it at its fixed rate on absolute deadlines (``time.monotonic``),
  taking commands in between ticks. Late ticks are counted; the periods they missed are still
  simulated and their frames sent, so the plant stays on the wall clock.

Frames follow the DBC cycle times (IMU and TRAVEL every 1 ms, AMPLIFIER_STATUS and WHEEL_LOAD
every 10 ms, VEHICLE_SPEED every 20 ms), each carrying its sensor's latest reading. A
quarter-car scenario goes on the four-corner bus as one corner seen four times: its travel, load
and current are sent for every corner, and the front-left channel drives it.
"""

from __future__ import annotations

import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import can
import numpy as np

from semiactive.config import CORNERS, Config
from semiactive.errors import UserError
from semiactive.firmware_interface.amplifier import AmplifierContract
from semiactive.firmware_interface.codec import (
    Database,
    FrameEncoder,
    FrameReceiver,
    MessageSpec,
    database_for,
    secure_link,
)
from semiactive.firmware_interface.frames import (
    AmplifierStatus,
    DamperCommand,
    ImuSample,
    Sample,
    SpeedSample,
    SyncFrame,
    TravelSample,
    WheelLoadSample,
    sync_echo_matches,
)
from semiactive.firmware_interface.matrix import binding_for
from semiactive.firmware_interface.secoc import SecOCKey
from semiactive.hil_sim.faults import (
    CHANNEL_FAULTS,
    TARGET_FRAMES,
    FaultTimeline,
    check_flood_ids,
)
from semiactive.hil_sim.plant import DamperCharacteristic
from semiactive.hil_sim.scenario import Scenario, ScenarioError
from semiactive.hil_sim.sensors import SensorConfig, SensorSuite
from semiactive.hil_sim.simulate import build_plant, road_heights

# Node-sent sample types and their fault target names, in the order they go out each period.
_SENT: tuple[tuple[type[Any], str], ...] = (
    (ImuSample, "imu"),
    (TravelSample, "travel"),
    (WheelLoadSample, "wheel_load"),
    (AmplifierStatus, "amplifier_status"),
    (SpeedSample, "speed"),
)


MAX_INTERVALS = 1000
"""Fallback intervals kept in :class:`NodeStats` (the count goes on)."""


def sensor_rng(scenario: Scenario) -> np.random.Generator:
    """The sensor-noise generator of a scenario: the same child stream of ``scenario.seed`` as
    :func:`semiactive.hil_sim.simulate.simulate` uses, so a HIL run sees the same noise."""
    return np.random.default_rng(np.random.SeedSequence(scenario.seed).spawn(3)[2])


@dataclass
class NodeStats:
    """What a node run did (printed by ``semiactive sim node``, used by ``semiactive hil``)."""

    periods: int = 0
    sim_time: float = 0.0
    frames_sent: Counter[str] = field(default_factory=Counter)
    """Frames handed to the bus per DBC message name (SYNC included, the flood as
    ``<flood>``, the attacker's forged frames as ``<spoof>``), counted when sent: frames made
    but never sent (the last period of a lockstep run, a stop) do not count."""
    faulted: Counter[str] = field(default_factory=Counter)
    """Frames a fault acted on, by ``"<kind> <MESSAGE>"`` (dropped, stuck, bad CRC, ...)."""
    commands_accepted: int = 0
    commands_rejected: Counter[str] = field(default_factory=Counter)
    """DAMPER_COMMAND frames the amplifier refused, by reject reason."""
    fallback_periods: int = 0
    """Periods the amplifier ran on its fallback duty (command timeout)."""
    fallbacks: int = 0
    """How many times the amplifier entered its fallback."""
    fallback_intervals: list[list[float | None]] = field(default_factory=list)
    """``[start, end]`` [s, sim time] of the first :data:`MAX_INTERVALS` fallbacks (end None
    while it lasts)."""
    last_command_time: float | None = None
    sync_sent: int = 0
    reply_timeouts: int = 0
    """Lockstep: SYNC frames not answered within the reply timeout (the period went on)."""
    ticks: int = 0
    late_ticks: int = 0
    """Real time: ticks that ran more than one period after their deadline."""
    missed_periods: int = 0
    """Real time: periods simulated late, in a catch-up burst."""
    lateness_max_us: float = 0.0
    wall_time: float = 0.0
    clock: str = ""

    def as_dict(self) -> dict[str, Any]:
        return {
            "periods": self.periods,
            "sim_time": self.sim_time,
            "frames_sent": dict(self.frames_sent),
            "faulted": dict(self.faulted),
            "commands_accepted": self.commands_accepted,
            "commands_rejected": dict(self.commands_rejected),
            "fallback_periods": self.fallback_periods,
            "fallbacks": self.fallbacks,
            "fallback_intervals": self.fallback_intervals,
            "last_command_time": self.last_command_time,
            "sync_sent": self.sync_sent,
            "reply_timeouts": self.reply_timeouts,
            "ticks": self.ticks,
            "late_ticks": self.late_ticks,
            "missed_periods": self.missed_periods,
            "lateness_max_us": self.lateness_max_us,
            "wall_time": self.wall_time,
            "clock": self.clock,
        }

    def describe(self) -> str:
        sent = sum(self.frames_sent.values())
        rejected = sum(self.commands_rejected.values())
        text = (
            f"{self.periods} periods ({self.sim_time:.3f} s simulated in {self.wall_time:.1f} s, "
            f"{self.clock}), {sent} frames sent, commands accepted {self.commands_accepted} "
            f"rejected {rejected}, amplifier fallback {self.fallback_periods} periods"
        )
        if self.clock == "lockstep":
            text += f", unanswered SYNC {self.reply_timeouts}"
        else:
            text += (
                f", late ticks {self.late_ticks} (missed periods {self.missed_periods}, "
                f"max lateness {self.lateness_max_us:.0f} us)"
            )
        if self.faulted:
            text += "; faults acted: " + ", ".join(
                f"{k} {v}" for k, v in sorted(self.faulted.items())
            )
        return text


class VehicleNodeCore:
    """The simulated vehicle on the bus, one period at a time (pure: no bus, no clock).

    ``rate_hz`` is the period of the node's steps and defaults to ``cfg.controller.rate_hz``
    (the offline loop's step, so lockstep runs step exactly like :func:`simulate`);
    ``substeps`` integration sub-steps per period (1, like the offline loop).

    SecOC (``cfg.security.authenticate``, docs/security.md): the node sends the IMU as its
    secured CAN FD variant and its amplifier accepts only verified secured DAMPER_COMMAND
    frames, with ``secoc_key`` (the caller reads it: :func:`semiactive.keystore.load_key`).
    A command that fails the MAC or the freshness is refused like any bad command: the
    amplifier keeps its last accepted command, reports ``AMP_FaultCmdInvalid``, and applies
    its fallback duty once no command was accepted for ``amplifier.command_timeout``.
    """

    def __init__(
        self,
        cfg: Config,
        scenario: Scenario,
        *,
        db: Database | None = None,
        rate_hz: float | None = None,
        sensor_config: SensorConfig | None = None,
        damper: DamperCharacteristic | None = None,
        substeps: int = 1,
        secoc_key: SecOCKey | None = None,
    ) -> None:
        if substeps < 1:
            raise ValueError(f"substeps must be >= 1 (got {substeps})")
        self.cfg = cfg
        self.scenario = scenario
        self.db = db if db is not None else database_for(cfg)
        self.rate_hz = float(rate_hz if rate_hz is not None else cfg.controller.rate_hz)
        self.dt = 1.0 / self.rate_hz
        self.n_periods = max(1, round(scenario.total_duration / self.dt))
        self.kind = scenario.vehicle
        self.corners: tuple[str, ...] = ("fl",) if self.kind == "quarter" else CORNERS
        t = np.arange(self.n_periods + 1, dtype=np.float64) * self.dt
        self._road: list[list[float]] = road_heights(cfg, self.corners, scenario, t).tolist()
        ax, ay = scenario.acceleration_inputs(t)
        self._ax: list[float] = ax.tolist()
        self._ay: list[float] = ay.tolist()
        self._speed: list[float] = scenario.speed_at(t).tolist()
        self.plant = build_plant(cfg, self.kind, "fl", damper)
        # integration sub-steps per period (road heights interpolated within the period)
        self.plant.substeps = substeps
        self.sensors = SensorSuite(
            sensor_config or SensorConfig(), len(self.corners), sensor_rng(scenario)
        )
        self.amplifier = AmplifierContract(cfg.amplifier)
        self.encoder = FrameEncoder(self.db)
        self.receiver = FrameReceiver(self.db, cfg.safety, accept={DamperCommand})
        self._command_spec = self.db.spec_for(DamperCommand)
        secured_command = self.db.secured.get(self._command_spec.name)
        self._command_ids = {self._command_spec.frame_id}
        if secured_command is not None:
            self._command_ids.add(secured_command.frame_id)
        if cfg.security.authenticate:
            if secoc_key is None:
                raise UserError(
                    "the vehicle node needs the SecOC key: security.authenticate names "
                    + ", ".join(cfg.security.authenticate)
                )
            secure_link(
                self.db,
                cfg.security.authenticate,
                secoc_key,
                encoder=self.encoder,
                receiver=self.receiver,
                window=cfg.security.acceptance_window,
            )
        self.faults = FaultTimeline(scenario.faults)
        self._check_faults()
        self._every = {
            target: self._periods_of(self.db.spec_for(sample_type)) for sample_type, target in _SENT
        }
        self.k = 0
        self.stats = NodeStats()
        self._held: dict[tuple[str, int | None], Any] = {}
        self._frozen: dict[str, int] = {}
        self._flood_credit = 0.0
        self._flood_seq = 0
        self._in_fallback = False
        self._forged: set[int] = set()  # id() of this period's forged frames (``<spoof>``)
        self._sent_names: dict[int, str] = {s.frame_id: s.name for s in self.db.specs}
        # a SecOC variant counts as the message it carries (docs/security.md)
        self._sent_names.update({x.frame_id: x.authentic_name for x in self.db.secured.values()})

    # ---- set-up ---------------------------------------------------------------------------

    def _periods_of(self, spec: MessageSpec) -> int:
        cycle = spec.cycle_time or self.dt
        return max(1, round(cycle / self.dt))

    def _check_faults(self) -> None:
        where = self.scenario.source
        for f in self.faults.faults:
            kind = getattr(f, "kind", "")
            target = getattr(f, "target", None)
            if kind in ("bad_crc", "frozen_counter", "spoof") and target is not None:
                spec = self.db.spec_by_name(TARGET_FRAMES[target])
                if spec.compiled.e2e is None:
                    raise ScenarioError(
                        f"{where}: faults: {kind} on {target}: {spec.name} has no counter/CRC "
                        "in this DBC (protected: imu, travel, amplifier_status)"
                    )
        try:
            check_flood_ids(self.faults.faults, (s.frame_id for s in self.db.specs))
        except ValueError as exc:
            raise ScenarioError(f"{where}: faults: {exc}") from None

    # ---- time -----------------------------------------------------------------------------

    @property
    def t(self) -> float:
        """Simulated time of the current period [s]."""
        return self.k * self.dt

    @property
    def done(self) -> bool:
        """The scenario's last period has been simulated."""
        return self.k >= self.n_periods

    def silent(self) -> bool:
        """A ``bus_silence`` fault is active: the node sends nothing (SYNC included)."""
        return self.faults.silent(self.t)

    # ---- receive --------------------------------------------------------------------------

    def receive(self, msg: can.Message) -> DamperCommand | None:
        """Take one received frame at the current time; the command if the amplifier accepted
        one (other frames on the bus are ignored)."""
        if msg.arbitration_id not in self._command_ids or msg.is_error_frame:
            return None
        now = self.t
        sample = self.receiver.receive(msg, now)
        if isinstance(sample, DamperCommand):
            self.amplifier.command(sample, now)
            self.stats.commands_accepted += 1
            self.stats.last_command_time = now
            return sample
        rej = self.receiver.last_rejection
        if rej is not None:
            self.amplifier.command_rejected(now)
            self.stats.commands_rejected[rej.reason.value] += 1
        return None

    @staticmethod
    def answers(command: DamperCommand | None, cycle: int) -> bool:
        """Whether ``command`` is the daemon's reply to ``SYNC(cycle)``."""
        return command is not None and sync_echo_matches(command, cycle)

    # ---- advance --------------------------------------------------------------------------

    def start(self) -> list[can.Message]:
        """The frames due at ``t = 0`` (call once, before the first :meth:`step`)."""
        return self._frames()

    def step(self) -> list[can.Message]:
        """Advance the plant one period with the amplifier's output; the frames then due."""
        k = self.k
        now = self.t
        self._set_power_stage(now)
        out = self.amplifier.output(now)
        self._note_fallback(out.fallback, now)
        drive = list(out.current[: len(self.corners)])
        self.plant.step(self.dt, self._road[k + 1], drive, self._ax[k + 1], self._ay[k + 1])
        self.k = k + 1
        self.stats.periods = self.k
        self.stats.sim_time = self.t
        return self._frames()

    def _set_power_stage(self, now: float) -> None:
        over = [False] * 4
        open_coil = [False] * 4
        overtemp = undervolt = False
        for f in self.faults.amplifier_faults(now):
            if f.fault in CHANNEL_FAULTS and f.corner is not None:
                (over if f.fault == "overcurrent" else open_coil)[CORNERS.index(f.corner)] = True
            elif f.fault == "overtemp":
                overtemp = True
            else:
                undervolt = True
        self.amplifier.set_power_stage(
            overtemperature=overtemp,
            undervoltage=undervolt,
            overcurrent=(over[0], over[1], over[2], over[3]),
            open_coil=(open_coil[0], open_coil[1], open_coil[2], open_coil[3]),
        )

    def _note_fallback(self, fallback: bool, now: float) -> None:
        s = self.stats
        if fallback:
            s.fallback_periods += 1
            if not self._in_fallback:
                s.fallbacks += 1
                if len(s.fallback_intervals) < MAX_INTERVALS:  # bounded: runs may be long
                    s.fallback_intervals.append([now, None])
        elif self._in_fallback and s.fallback_intervals and s.fallbacks <= MAX_INTERVALS:
            s.fallback_intervals[-1][1] = now
        self._in_fallback = fallback

    # ---- frames ---------------------------------------------------------------------------

    def _four(self, values: list[float]) -> tuple[float, float, float, float]:
        if len(values) == 1:
            v = values[0]
            return (v, v, v, v)
        return (values[0], values[1], values[2], values[3])

    def _sample(self, target: str) -> Sample:
        s = self.sensors
        if target == "imu":
            return ImuSample(s.heave_accel, s.roll_rate, s.pitch_rate)
        if target == "travel":
            return TravelSample(self._four(s.travel))
        if target == "wheel_load":
            return WheelLoadSample(self._four(s.wheel_load))
        if target == "speed":
            return SpeedSample(self._speed[self.k])
        self._set_power_stage(self.t)
        return self.amplifier.status(self.t, self._four(s.current))

    def _apply_stuck(self, target: str, sample: Sample) -> Sample:
        """Hold the values a stuck fault froze (captured at the fault's first frame)."""
        active = self.faults.stuck(target, self.t)
        live = {key for key in self._held if key[0] == target}
        if not active:
            for key in live:
                del self._held[key]
            return sample
        if isinstance(sample, TravelSample | WheelLoadSample):
            values = list(sample.travel if isinstance(sample, TravelSample) else sample.load)
            for f in active:
                idx = [CORNERS.index(f.corner)] if f.corner else list(range(4))
                for i in idx:
                    held = self._held.setdefault((target, i), values[i])
                    values[i] = held
            four = (values[0], values[1], values[2], values[3])
            return TravelSample(four) if isinstance(sample, TravelSample) else WheelLoadSample(four)
        held_sample = self._held.setdefault((target, None), sample)
        return held_sample

    def _encode(self, target: str, sample: Sample) -> can.Message:
        frame_id, payload = self.encoder.encode_payload(sample)
        spec = self.db.spec_by_name(TARGET_FRAMES[target])
        c = spec.compiled
        now = self.t
        if c.e2e is not None and c.check is not None:
            if self.faults.frozen_counter(target, now):
                frozen = self._frozen.setdefault(target, c.check(payload))
                payload = c.pack(binding_for(sample).to_values(sample), frozen)
                self.stats.faulted[f"frozen_counter {spec.name}"] += 1
            else:
                self._frozen.pop(target, None)
            if self.faults.bad_crc(target, now):
                data = bytearray(payload)
                data[c.e2e.crc_byte] ^= 0xA5  # any non-zero xor makes the CRC wrong
                payload = bytes(data)
                self.stats.faulted[f"bad_crc {spec.name}"] += 1
        return self.encoder.frame(frame_id, payload, now)  # secured if SecOC is on for it

    def _spoofed(self, target: str, real: Sample) -> list[can.Message]:
        """The attacker's forged frames that go just before the real ``target`` frame: the
        counter the real one is about to carry, a correct CRC, the forged heave acceleration."""
        spoofs = self.faults.spoofs(target, self.t)
        if not spoofs or not isinstance(real, ImuSample):
            return []
        out = []
        spec = self.db.spec_by_name(TARGET_FRAMES[target])
        counter = self.encoder.counter(ImuSample)
        for f in spoofs:
            if round((self.t - f.at) / self.dt) % f.every:
                continue
            forged = ImuSample(f.heave_accel, real.roll_rate, real.pitch_rate)
            payload = spec.compiled.pack(binding_for(forged).to_values(forged), counter)
            out.append(
                can.Message(
                    timestamp=self.t,
                    arbitration_id=spec.frame_id,
                    is_extended_id=False,
                    data=payload,
                    check=False,
                )
            )
            self.stats.faulted[f"spoof {spec.name}"] += 1
            self._forged.add(id(out[-1]))
        return out

    def _frames(self) -> list[can.Message]:
        now = self.t
        self._forged.clear()  # the last period's frames are sent (or dropped) by now
        # Sampled every period whatever is sent, exactly like the offline loop (same noise).
        self.sensors.update(now, self.plant)
        out: list[can.Message] = []
        silent = self.faults.silent(now)
        for _, target in _SENT:
            if self.k % self._every[target]:
                continue
            name = TARGET_FRAMES[target]
            if silent:
                self.stats.faulted[f"bus_silence {name}"] += 1
                continue
            if self.faults.dropped(target, now):
                self.stats.faulted[f"dropout {name}"] += 1
                continue
            sample = self._sample(target)
            stuck = self._apply_stuck(target, sample)
            if stuck is not sample:
                self.stats.faulted[f"stuck {name}"] += 1
            out.extend(self._spoofed(target, stuck))
            out.append(self._encode(target, stuck))
        out.extend(self._flood(now))
        return out

    def _flood(self, now: float) -> list[can.Message]:
        floods = self.faults.floods(now)
        if not floods:
            self._flood_credit = 0.0
            return []
        out = []
        for f in floods:
            self._flood_credit += f.rate_hz * self.dt
            n = int(self._flood_credit)
            self._flood_credit -= n
            for _ in range(n):
                self._flood_seq += 1
                payload = (self._flood_seq & 0xFFFFFFFFFFFFFFFF).to_bytes(8, "little")[: f.dlc]
                out.append(
                    can.Message(
                        timestamp=now,
                        arbitration_id=f.can_id,
                        is_extended_id=False,
                        data=payload,
                        check=False,
                    )
                )
            self.stats.faulted[f"flood 0x{f.can_id:03X}"] += n
        return out

    def sync_frame(self) -> can.Message | None:
        """``SYNC(k)`` for the current period (None during bus silence)."""
        if self.silent():
            return None
        self.stats.sync_sent += 1
        return self.encoder.encode(SyncFrame(self.k), timestamp=self.t)

    def sent(self, msg: can.Message) -> None:
        """Count a frame the clock handed to the bus (``NodeStats.frames_sent``)."""
        if id(msg) in self._forged:
            self.stats.frames_sent["<spoof>"] += 1
            return
        self.stats.frames_sent[self._sent_names.get(msg.arbitration_id, "<flood>")] += 1


# ---- clocks -------------------------------------------------------------------------------

Progress = Callable[[VehicleNodeCore], None]


def _send_all(bus: Any, core: VehicleNodeCore, frames: list[can.Message]) -> None:
    for msg in frames:
        bus.send(msg)
        core.sent(msg)


class LockstepClock:
    """SYNC(k) -> wait for the command echoing k -> advance one period (deterministic).

    ``reply_timeout`` [s, wall clock] bounds the wait; an unanswered SYNC is counted and the
    period goes on with whatever the amplifier applies (its fallback once ``command_timeout``
    of simulated time passed without a command: a dead daemon). After ``lost_after`` unanswered
    SYNCs in a row the node stops waiting the full timeout (``lost_poll`` per period) until a
    command arrives again. ``startup_timeout`` is the wait for the very first answer, during
    which SYNC(0) is repeated every ``reply_timeout`` (the daemon may still be starting).
    """

    kind = "lockstep"

    def __init__(
        self,
        core: VehicleNodeCore,
        bus: Any,
        *,
        reply_timeout: float = 1.0,
        startup_timeout: float = 60.0,
        lost_after: int = 3,
        lost_poll: float = 0.005,
        progress: Progress | None = None,
        progress_every: int = 1000,
    ) -> None:
        self.core = core
        self.bus = bus
        self.reply_timeout = reply_timeout
        self.startup_timeout = startup_timeout
        self.lost_after = lost_after
        self.lost_poll = lost_poll
        self.progress = progress
        self.progress_every = max(1, progress_every)
        self._unanswered = 0

    def _wait_reply(self, cycle: int, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return False
            msg = self.bus.recv(timeout=remaining)
            if msg is None:
                return False
            cmd = self.core.receive(msg)
            if cmd is not None and self.core.answers(cmd, cycle):
                return True
            if cmd is not None and self._unanswered >= self.lost_after:
                # a (restarted) daemon is back: wait properly from the next period on
                self._unanswered = 0

    def run(self, stop: threading.Event | None = None) -> NodeStats:
        core = self.core
        core.stats.clock = self.kind
        t0 = time.monotonic()
        frames = core.start()
        first = True
        while not core.done and not (stop is not None and stop.is_set()):
            _send_all(self.bus, core, frames)
            sync = core.sync_frame()
            if sync is not None:
                _send_all(self.bus, core, [sync])
                if first:
                    self._first_reply(sync, stop)
                    first = False
                else:
                    lost = self._unanswered >= self.lost_after
                    ok = self._wait_reply(core.k, self.lost_poll if lost else self.reply_timeout)
                    if ok:
                        self._unanswered = 0
                    else:
                        self._unanswered += 1
                        core.stats.reply_timeouts += 1
            frames = core.step()
            if self.progress is not None and core.k % self.progress_every == 0:
                self.progress(core)
        core.stats.wall_time = time.monotonic() - t0
        return core.stats

    def _first_reply(self, sync: can.Message, stop: threading.Event | None) -> None:
        cycle = self.core.k  # 0, unless the scenario starts with bus silence
        give_up = time.monotonic() + self.startup_timeout
        while not self._wait_reply(cycle, self.reply_timeout):
            if time.monotonic() >= give_up or (stop is not None and stop.is_set()):
                raise NodeError(
                    f"no DAMPER_COMMAND answered SYNC({cycle}) within "
                    f"{self.startup_timeout:g} s: is the daemon running on this bus with "
                    "--trigger sync?"
                )
            _send_all(self.bus, self.core, [sync])
            self.core.stats.sync_sent += 1


class RealtimeClock:
    """Fixed-rate ticks on absolute deadlines ``t0 + k * dt``; commands taken between ticks."""

    kind = "realtime"

    def __init__(
        self,
        core: VehicleNodeCore,
        bus: Any,
        *,
        progress: Progress | None = None,
        progress_every: int = 1000,
    ) -> None:
        self.core = core
        self.bus = bus
        self.progress = progress
        self.progress_every = max(1, progress_every)

    def _drain_until(self, deadline: float) -> None:
        bus, core = self.bus, self.core
        while True:
            remaining = deadline - time.monotonic()
            msg = bus.recv(timeout=max(0.0, remaining)) if remaining > 0 else bus.recv(timeout=0)
            if msg is None:
                if remaining <= 0:
                    return
                continue
            core.receive(msg)

    def run(self, stop: threading.Event | None = None) -> NodeStats:
        core = self.core
        st = core.stats
        st.clock = self.kind
        dt = core.dt
        t0 = time.monotonic()
        _send_all(self.bus, core, core.start())
        while not core.done and not (stop is not None and stop.is_set()):
            deadline = t0 + (core.k + 1) * dt
            self._drain_until(deadline)
            lateness = time.monotonic() - deadline
            st.ticks += 1
            st.lateness_max_us = max(st.lateness_max_us, lateness * 1e6)
            behind = int(lateness / dt)
            if behind > 0:
                st.late_ticks += 1
                st.missed_periods += behind
            for _ in range(behind + 1):
                if core.done:
                    break
                _send_all(self.bus, core, core.step())
                if self.progress is not None and core.k % self.progress_every == 0:
                    self.progress(core)
        st.wall_time = time.monotonic() - t0
        return st


class NodeError(UserError):
    """The node cannot go on (no daemon answering in lockstep)."""
