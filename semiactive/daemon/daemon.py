"""The controller daemon: one control cycle at a fixed rate over CAN, like ros2_control's loop.

Each cycle, all four corners at once (docs/daemon.md, docs/architecture.md "Data path"):

* **read**: latest valid samples from the frame receiver (IMU, four travels, amplifier status),
  health update (:class:`~semiactive.daemon.health.HealthMonitor`);
* **update**: estimator -> controller -> inverse damper map
  (:meth:`semiactive.control.VehicleController.step`), failsafe currents where a signal is bad;
* **write**: current -> duty (:func:`~semiactive.firmware_interface.amplifier.duty_for_current`)
  -> one damper command frame (counter and CRC filled in by the encoder), a controller status
  frame at its DBC period, one cycle record to the log queue.

Cycles are triggered by a timerfd tick (``trigger: timer``), by each valid IMU frame
(``imu``) or by each SYNC frame of the HIL node (``sync``: the command echoes its cycle and the
daemon's clock is ``cycle * dt``, so a lockstep run is deterministic).

Rooms (docs/architecture.md): :class:`Daemon` keeps the cycle and the modes (health, reload,
signals, triggers, watchdog, stats); :class:`~semiactive.daemon.bus.BusLink` owns the bus
(open, close, reopen with back-off, send, the ``can.Notifier`` listener on the asyncio loop,
reader errors) and calls back with each frame; :class:`~semiactive.daemon.ratekeeper.Ratekeeper`
and :class:`~semiactive.daemon.ratekeeper.SyncClock` keep the time. Nothing on the cycle path
blocks: logging goes through :class:`~semiactive.daemon.logwriter.RunLog`'s bounded queue, a bus
failure tears the bus down and reopens it with back-off while cycles go on.

In-process use (HIL, tests)::

    daemon = Daemon(cfg, bus_factory=lambda bus_cfg: can.Bus("hil", interface="virtual"))
    summary = await daemon.run(stop_event)
"""

from __future__ import annotations

import asyncio
import logging
import math
import os
import signal
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import can

from semiactive import __version__
from semiactive.config import CORNERS, Config, ConfigError
from semiactive.control.damper_map import DamperMap
from semiactive.control.pipeline import CornerResult
from semiactive.daemon import frames_io, freshness
from semiactive.daemon.bus import SEND_FAILURES_PER_SECOND_FOR_REOPEN, BusFactory, BusLink
from semiactive.daemon.busmon import BusMonitor, Evidence
from semiactive.daemon.health import HealthMonitor, Transition
from semiactive.daemon.logwriter import RETRY_MAX_S, RunLog
from semiactive.daemon.offloop import OffLoopBusy, OffLoopRunner, OffLoopTimeout
from semiactive.daemon.ratekeeper import (
    LatenessHistogram,
    Ratekeeper,
    SyncClock,
    Tick,
    Ticker,
    start_ticker,
)
from semiactive.daemon.sdnotify import SdNotifier
from semiactive.errors import UserError
from semiactive.firmware_interface.amplifier import currents_for_duties
from semiactive.firmware_interface.codec import Database
from semiactive.firmware_interface.frames import BusHealth, ControllerMode
from semiactive.firmware_interface.secoc import SecOCKey
from semiactive.recording import CycleRecord

if TYPE_CHECKING:  # imported by the CLI only with --live (the daemon's import path stays lean)
    from semiactive.daemon.live import LiveView

log = logging.getLogger("semiactive.daemon")

STATS_INTERVAL_S = 60.0
"""How often the running daemon logs its cycle/lateness statistics [s]."""
FRESHNESS_CHECK_S = 0.5
"""How often the SecOC freshness reserve is looked at [s] (a reserve lasts 10 s at 1 kHz)."""
LOSS_EVENT_INTERVAL_S = 1.0
"""Frames lost (socket drops, counter gaps): at most one ``loss`` event this often."""

OVERLOAD_WINDOW_S = 5.0
"""Timer trigger: how often the share of missed deadlines is checked."""
OVERLOAD_MISSED_SHARE = 0.1
"""More missed deadlines than this share of a window: the rate is not sustained (warning)."""


def overload_message(
    rate_hz: float, cycles: int, missed: int, window_s: float, fifo: bool
) -> str | None:
    """The warning for a window with ``cycles`` run and ``missed`` deadlines, or None if fine.

    Why it matters beyond the control itself: a SCHED_FIFO loop that cannot keep its rate runs
    cycle after cycle and leaves every SCHED_OTHER process (systemd, journald, systemctl) only
    the kernel's real-time throttling share (50 ms/s by default), so even ``systemctl reload``
    or ``stop`` takes seconds (measured in docs/daemon.md, "Under systemd").
    """
    total = cycles + missed
    if total == 0 or missed <= OVERLOAD_MISSED_SHARE * total:
        return None
    text = (
        f"cannot sustain {rate_hz:g} Hz: {100.0 * missed / total:.0f} % of the deadlines of the "
        f"last {window_s:g} s missed ({cycles} cycles run)"
    )
    if fifo:
        text += (
            "; at SCHED_FIFO this starves every other process (systemd included) down to the "
            "kernel's real-time throttling share"
        )
    return text


@dataclass
class RunSummary:
    """What a run did; printed by ``semiactive run`` at exit and returned by :meth:`Daemon.run`."""

    cycles: int = 0
    missed_deadlines: int = 0
    frames_sent: int = 0
    frames_received: int = 0
    frames_rejected: int = 0
    send_failures: int = 0
    bus_failures: int = 0
    bus_reopens: int = 0
    error_frames: int = 0
    own_echoes: int = 0
    """Frames this daemon sent that came back to it (``receive_own_messages``): not received."""
    rejections: dict[str, int] = field(default_factory=dict)
    """Rejected frames by ``"MESSAGE:reason"`` (``<unknown>`` for IDs not in the DBC)."""
    socket_drops: int = 0
    """Frames the kernel dropped from the full receive queue (SocketCAN ``SO_RXQ_OVFL``)."""
    frames_missed: dict[str, int] = field(default_factory=dict)
    """Frames missed according to each protected message's rolling counter (and, in lockstep,
    SYNC frames by the cycle numbers they skipped)."""
    foreign_frames: int = 0
    """Frames of the controller's own messages sent by another node."""
    bus_alarms: int = 0
    """Times the bus alarm was raised (FAILSAFE while it lasts)."""
    bus_evidence: dict[str, int] = field(default_factory=dict)
    """What raised or held the bus alarm, by ``"<kind> <MESSAGE>"``."""
    heave_residual_ratio_max: float = 0.0
    """Largest IMU heave residual over its plausibility bound seen (1 = the bound)."""
    backup_cycles: int = 0
    """imu trigger: cycles the backup timer ran because no IMU frame came."""
    cycle_errors: int = 0
    """Cycles whose control step raised (failsafe currents were sent instead)."""
    output_guard_trips: int = 0
    """Cycles whose currents or duties were not finite or out of range (failsafe duty sent)."""
    reloads: int = 0
    reloads_refused: int = 0
    mode: str = "INIT"
    transitions: int = 0
    tick_source: str = ""
    lateness: dict[str, float] = field(default_factory=dict)
    cycle_time: dict[str, float] = field(default_factory=dict)
    log_files: list[str] = field(default_factory=list)
    log_records: int = 0
    log_dropped: int = 0
    log_dropped_at_close: int = 0
    """Of ``log_dropped``: still queued when ``logging.close_timeout`` ran out at stop."""
    log_close_seconds: float | None = None
    log_failed: str | None = None
    live: dict[str, int] = field(default_factory=dict)
    """``--live``: records queued, sent, dropped (queue full) by the live view."""

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    def describe(self) -> str:
        lat = self.lateness
        lat_text = (
            f", lateness p50 {lat['p50_us']:.0f} us p99 {lat['p99_us']:.0f} us "
            f"max {lat['max_us']:.0f} us"
            if lat.get("samples")
            else ""
        )
        logs = ", ".join(self.log_files) or "none"
        return (
            f"{self.cycles} cycles ({self.missed_deadlines} missed deadlines{lat_text}), "
            f"frames sent={self.frames_sent} received={self.frames_received} "
            f"rejected={self.frames_rejected}{_counts(self.rejections)}, "
            f"lost: {self.socket_drops} dropped by the socket queue, "
            f"{sum(self.frames_missed.values())} missed by counter gaps"
            f"{_counts(self.frames_missed)}, bus alarms {self.bus_alarms}"
            f"{_counts(self.bus_evidence)} (foreign frames {self.foreign_frames}), "
            f"send failures {self.send_failures}, "
            f"bus reopens {self.bus_reopens}, final mode {self.mode}; "
            f"log: {logs} ({self.log_records} records, {self.log_dropped} dropped"
            + (
                f" ({self.log_dropped_at_close} of them queued at stop)"
                if self.log_dropped_at_close
                else ""
            )
            + (
                f", closed in {self.log_close_seconds:.2f} s"
                if self.log_close_seconds is not None
                else ""
            )
            + (f", FAILED: {self.log_failed}" if self.log_failed else "")
            + ")"
            + (
                f"; live view: {self.live.get('sent', 0)} messages sent, "
                f"{self.live.get('dropped', 0)} dropped"
                if self.live
                else ""
            )
        )


def _amps(currents: Sequence[float]) -> str:
    """``4.2/4.2/2/2`` of four corner currents [A]."""
    return "/".join(f"{x:.3g}" for x in currents)


def _counts(counts: dict[str, int]) -> str:
    """`` (a 3, b 1)`` of the non-zero counts, "" if none."""
    parts = [f"{k} {n}" for k, n in sorted(counts.items()) if n]
    return f" ({', '.join(parts)})" if parts else ""


@dataclass(frozen=True)
class Loaded:
    """Everything ``--check`` validates: the config plus its calibration and DBC."""

    cfg: Config
    damper_map: DamperMap
    database: Database
    map_source: str
    dbc_source: str
    secoc_key: SecOCKey | None = None
    """The SecOC key when ``security.authenticate`` names messages (its repr hides the key)."""


def load_all(cfg: Config) -> Loaded:
    """Load the calibration, DBC and SecOC key named by ``cfg``; raises a UserError naming
    what is wrong."""
    from semiactive.damper_file import damper_map_for
    from semiactive.firmware_interface.codec import database_for
    from semiactive.keystore import load_key

    db = database_for(cfg)
    key = None
    if cfg.security.authenticate:
        for name in cfg.security.authenticate:
            db.secured_layout(name)  # a message without a SecOC variant: a UserError
        key = load_key(cfg)
    return Loaded(
        cfg,
        damper_map_for(cfg),
        db,
        cfg.resolve_ref(cfg.vehicle.damper_map),
        cfg.resolve_ref(cfg.dbc),
        key,
    )


MAX_BUS_LOAD_PCT = 100.0
"""Worst-case load above which the bus cannot carry the matrix at the control rate [%]."""


def startup_problems(cfg: Config, database: Database, *, realtime: bool) -> list[str]:
    """What would stop or break ``semiactive run`` with ``cfg`` on this host although the config
    itself is valid: the bus cannot carry the frames at ``controller.rate_hz`` (worst-case load
    of the DBC's frames with DAMPER_COMMAND, and SYNC for ``trigger: sync``, sent once per
    cycle), the safety counter step does not fit the DBC's counters, the CPUs of
    ``realtime.cpu_affinity`` are not this process's (``realtime``: the run would pin them).
    One line per problem naming the key; empty when the daemon can start."""
    from semiactive.firmware_interface.busload import bus_load

    out: list[str] = []
    if cfg.bus.interface not in can.interfaces.VALID_INTERFACES:
        known = ", ".join(sorted(can.interfaces.VALID_INTERFACES))
        out.append(f"bus.interface: unknown python-can interface {cfg.bus.interface!r} ({known})")
    rate = cfg.controller.rate_hz
    per_cycle = {"DAMPER_COMMAND"} | ({"SYNC"} if cfg.controller.trigger == "sync" else set())
    secured = set(cfg.security.authenticate)
    rows = []
    for m in sorted(database.dbc.messages, key=lambda m: m.frame_id):
        # on the bus: a SecOC variant (CAN FD) instead of its authentic message when the
        # config authenticates that message, else the classic message
        attr = (m.dbc.attributes if m.dbc is not None else {}).get("SecOCAuthenticPdu")
        authentic = str(attr.value) if attr is not None and attr.value else None
        if (authentic is not None and authentic not in secured) or m.name in secured:
            continue
        name = authentic or m.name
        cycle_ms = 1000.0 / rate if name in per_cycle else m.cycle_time
        rows.append(
            (
                m.name,
                m.frame_id,
                m.length,
                float(cycle_ms) if cycle_ms else None,
                tuple(m.senders or ()),
                bool(m.is_extended_frame),
            )
        )
    data_bitrate = cfg.bus.options.get("data_bitrate", cfg.bus.bitrate)
    if not isinstance(data_bitrate, int) or isinstance(data_bitrate, bool) or data_bitrate <= 0:
        out.append(f"bus.options.data_bitrate: must be a whole number > 0 (got {data_bitrate!r})")
        return out
    try:
        load = bus_load(rows, cfg.bus.bitrate, fd=cfg.bus.fd, data_bitrate=data_bitrate)
    except ValueError as exc:
        out.append(f"bus: {exc}")
        return out
    pct = load.total_pct if cfg.controller.trigger == "sync" else load.vehicle_pct
    if pct > MAX_BUS_LOAD_PCT:
        out.append(
            f"controller.rate_hz: {rate:g} Hz needs {pct:.0f} % of the {cfg.bus.bitrate} bit/s "
            f"bus (worst case, {database.path.name} frames; at most {MAX_BUS_LOAD_PCT:g} %)"
        )
    moduli = [s.compiled.e2e.counter_modulus for s in database.specs if s.compiled.e2e is not None]
    if moduli and cfg.safety.counter_max_step >= min(moduli):
        out.append(
            f"safety.counter_max_step: {cfg.safety.counter_max_step} must be below the rolling "
            f"counter's modulus ({min(moduli)}): a jump of a whole cycle reads as a repeat"
        )
    if realtime and cfg.realtime.cpu_affinity:
        try:
            allowed = sorted(os.sched_getaffinity(0))
        except (AttributeError, OSError):
            allowed = list(range(os.cpu_count() or 1))
        foreign = [c for c in cfg.realtime.cpu_affinity if c not in allowed]
        if foreign:
            out.append(
                f"realtime.cpu_affinity: CPU {', '.join(map(str, foreign))} not available to "
                f"this process (it may use {', '.join(map(str, allowed))})"
            )
    return out


def recorded_inputs(cfg: Config, loaded: Loaded) -> dict[str, str]:
    """The recording metadata that lets ``semiactive replay`` rebuild this run's controller:
    ``config_json`` (the effective config), ``damper_map_text`` and ``dbc_text`` (the files'
    contents as loaded; empty where a file cannot be read back)."""
    from semiactive.damper_file import damper_map_path
    from semiactive.firmware_interface.codec import resolve_dbc

    def text(path: Path) -> str:
        try:
            return path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError):
            return ""

    return {
        "config_json": cfg.model_dump_json(),
        "damper_map_text": text(damper_map_path(loaded.map_source)),
        "dbc_text": text(resolve_dbc(loaded.dbc_source)),
    }


def describe_secoc(loaded: Loaded) -> str:
    """Which messages are SecOC-authenticated and where the key came from (never the key)."""
    names = loaded.cfg.security.authenticate
    if not names or loaded.secoc_key is None:
        return "off"
    return f"{', '.join(names)} (key {loaded.secoc_key.source})"


def describe_map(dmap: Any) -> str:
    """One line naming a damper map by source and grids (reload messages, the journal)."""
    i, v = dmap.current_grid, dmap.velocity_grid
    return (
        f"{dmap.source}, {len(i)} currents {float(i[0]):g}..{float(i[-1]):g} A, "
        f"{len(v)} velocities {float(v[0]):g}..{float(v[-1]):g} m/s"
    )


RELOAD_TIMEOUT_S = 5.0
"""A SIGHUP reload that has not read and checked the map by then is refused [s]. A map of a
few hundred kB loads in well under 0.1 s; a read that takes seconds is a hung file system."""


class Daemon:
    """The control daemon; construct it (loads and checks everything), then ``await run()``.

    ``bus_factory`` makes the bus from ``cfg.bus`` (default :func:`.bus.open_bus`);
    ``log_dir`` overrides ``cfg.logging.directory``; ``record=False`` disables the MCAP log;
    ``realtime=True`` applies ``cfg.realtime`` (SCHED_FIFO etc.; the CLI does, tests do not);
    ``clock`` replaces the monotonic clock of the timer/imu triggers (replay: the log's times);
    ``live`` (``--live``) serves the log's channels to Foxglove clients, off the loop.
    """

    def __init__(
        self,
        cfg: Config,
        *,
        bus_factory: BusFactory | None = None,
        log_dir: str | Path | None = None,
        record: bool | None = None,
        realtime: bool = False,
        notifier: SdNotifier | None = None,
        clock: Callable[[], float] | None = None,
        live: LiveView | None = None,
    ) -> None:
        from semiactive.control.pipeline import VehicleController

        self.cfg = cfg
        self.loaded = load_all(cfg)
        problems = startup_problems(cfg, self.loaded.database, realtime=realtime)
        if problems:
            raise ConfigError(f"{cfg.source}: {problems[0]}")
        self.rate_hz = float(cfg.controller.rate_hz)
        self.dt = 1.0 / self.rate_hz
        self.trigger = cfg.controller.trigger
        self.controller = VehicleController(cfg, self.loaded.damper_map, dt=self.dt)
        self.io = frames_io.FrameIO(self.loaded.database, cfg, self.loaded.secoc_key)
        self.health = HealthMonitor(
            cfg.safety,
            wait_grace_cycles=max(1, int(self.rate_hz)),
            dt=self.dt,
            coil_time_constant=cfg.amplifier.coil_time_constant,
        )
        self.warmup_cycles = math.ceil(cfg.safety.estimator_warmup * self.rate_hz - 1e-9)
        """Cycles after a controller reset whose outputs do not drive the currents."""
        self._warmup_left = 0
        self._corner_warmup = [0] * len(CORNERS)
        """Per corner: warm-up cycles left after that corner alone came back from failsafe
        (DEGRADED -> ACTIVE; issue 25 item 12: its estimator had run on the bad input)."""
        self._failsafe_before = [False] * len(CORNERS)
        self._last_cycle_t: float | None = None
        self._guard_logged = 0
        self.busmon = BusMonitor(
            self.loaded.database,
            cfg,
            self.loaded.damper_map,
            frame_timestamps=self.trigger != "sync",
        )
        self._bus_alarm = ""
        self._loss_seen = (0, 0)
        self._loss_logged_at = -1e9
        self._log_dir = Path(log_dir) if log_dir is not None else None
        self._record = cfg.logging.enabled if record is None else record
        self._realtime = realtime
        self.notifier = notifier or SdNotifier()
        self.summary = RunSummary()
        self.runlog: RunLog | None = None
        self.live = live
        self.link = BusLink(
            cfg.bus,
            factory=bus_factory,
            on_frame=self._on_frame,
            on_sent=self._log_tx,
            on_event=self._bus_event,
            counters=self.summary,
            send_failure_limit=max(3, int(self.rate_hz * SEND_FAILURES_PER_SECOND_FOR_REOPEN)),
        )
        self._ticker: Ticker | None = None
        self._ratekeeper: Ratekeeper | None = None
        self._stop: asyncio.Event | None = None
        self._t0_ns = time.monotonic_ns()
        self._t0_wall_ns = time.time_ns()
        self._clock = clock
        self.sync_clock = SyncClock(self.dt)
        self._stepped_last = False
        self._cycle_hist = LatenessHistogram()
        self._last_cycle_ns = 0
        self._commanded_ns: int | None = None
        """monotonic_ns of the last DAMPER_COMMAND the bus took (None: none yet)."""
        self._stopping = False
        """Set by the stop ramp: no more control cycles, the ramp alone commands."""
        self._receive_errors_logged = 0
        self._undecodable = 0
        """Frames whose decoding raised (counted with the receiver's rejections)."""
        self._tasks: list[asyncio.Task[Any]] = []
        self.status_period_cycles = max(1, round(self.io.status_period_s * self.rate_hz))
        health_period = self.loaded.database.spec_for(BusHealth).cycle_time or 0.1
        self.health_period_cycles = max(1, round(health_period * self.rate_hz))
        self.freshness: freshness.FreshnessKeeper | None = None
        """SecOC freshness kept across restarts (daemon/freshness.py), None without a file."""
        self._freshness_path = freshness.state_path(cfg) if cfg.security.authenticate else None
        self._freshness_warning = ""
        if self._freshness_path is not None:
            state, self._freshness_warning = freshness.load_state(self._freshness_path)
            self.freshness = freshness.FreshnessKeeper(
                self.io.authenticators, self.io.verifiers, state
            )
        self._map_text = describe_map(self.loaded.damper_map)
        self._reloader = OffLoopRunner("calibration reload")

    # ---- clock ----------------------------------------------------------------------------

    def now(self) -> float:
        """The daemon's clock [s]: monotonic since start, or ``sync cycle * dt`` in sync mode."""
        if self.trigger == "sync":
            return self.sync_clock.now()
        if self._clock is not None:
            return self._clock()
        return (time.monotonic_ns() - self._t0_ns) * 1e-9

    # ---- events ---------------------------------------------------------------------------

    def _event(self, kind: str, message: str, level: int = logging.INFO, **fields: Any) -> None:
        log.log(level, "%s", message)
        t_ns = time.time_ns()
        if self.runlog is not None:
            self.runlog.event(kind, message, t_ns, **fields)
        if self.live is not None:
            self.live.event(kind, message, t_ns, **fields)

    def _status_line(self, text: str) -> str:
        """systemd's STATUS= line: the mode, and that the log is down while it is."""
        down = self.runlog.down if self.runlog is not None else None
        return f"{text}; NO LOG ({down}), retrying" if down else text

    def _publish_transitions(self, transitions: Sequence[Transition]) -> None:
        for t in transitions:
            level = logging.WARNING if t.new.name in ("FAILSAFE", "DEGRADED") else logging.INFO
            self._event(
                "corner" if t.corner else "mode",
                t.describe(),
                level,
                old=t.old.name,
                new=t.new.name,
                reason=t.reason,
                corner=t.corner,
            )
            if t.corner is None:
                self.notifier.notify(f"STATUS={self._status_line(f'{t.new.name}: {t.reason}')}")
        self.summary.transitions = self.health.transitions
        self.summary.mode = self.health.mode.name

    # ---- bus (owned by self.link) -----------------------------------------------------

    @property
    def bus(self) -> can.BusABC | None:
        """The open CAN bus, None while it is closed or being reopened."""
        return self.link.bus

    def _bus_event(self, kind: str, message: str, level: int) -> None:
        self._event(kind, message, level)

    def _log_tx(self, msg: can.Message) -> None:
        if self.runlog is not None:
            self.runlog.frame("tx", msg, time.time_ns())
        if self.live is not None:
            self.live.frame("tx", msg, time.time_ns())

    # ---- receive --------------------------------------------------------------------------

    def _on_frame(self, msg: can.Message) -> None:
        if msg.is_error_frame:
            self.summary.error_frames += 1
            self.io.note_error_frame(msg, self._event)
            return
        if not msg.is_rx:
            # our own frame looped back (receive_own_messages): neither received nor a sender
            self.summary.own_echoes += 1
            return
        self.summary.frames_received += 1
        # the receive time, read before the log's put (which may hand the GIL to the writer
        # thread for milliseconds), next to the wall clock the log records: replay maps one to
        # the other through the clock origin of the tick event
        now = self.now()
        t_ns = time.time_ns()
        if self.runlog is not None:
            self.runlog.frame("rx", msg, t_ns)
        if self.live is not None:
            self.live.frame("rx", msg, t_ns)
        try:
            sample = self.io.receive(msg, now)
        except Exception as exc:  # a receiver bug must not kill the daemon
            self._undecodable += 1
            if self._receive_errors_logged < 10:
                self._receive_errors_logged += 1
                log.error("frame 0x%x could not be decoded: %s", msg.arbitration_id, exc)
            return
        rx = self.io.receiver
        for evidence in self.busmon.frame(msg, now, sample, rx.last_rejection, rx.last_missed > 0):
            if self.busmon.should_log(evidence, now):
                self._evidence_event(evidence)
        if sample is None:
            return
        if self.trigger == "sync" and self.io.is_sync(sample):
            self.sync_clock.advance(self.io.sync_cycle(sample))
            self._cycle(None, 0, self.sync_clock.cycle)
        elif self.trigger == "imu" and self.io.is_imu(sample):
            self._cycle(None, 0, None)

    def _evidence_event(self, ev: Evidence) -> None:
        self._event(
            "bus_alarm",
            f"bus alarm ({ev.kind.name.lower()}): {ev.text}; FAILSAFE while it lasts",
            logging.ERROR,
            alarm=ev.kind.name.lower(),
            frame=ev.message,
            count=self.busmon.evidence[f"{ev.kind.name.lower()} {ev.message}"],
        )

    def _bus_alarm_now(self, t: float) -> str:
        """The bus alarm for this cycle; an event when it clears."""
        alarm = self.busmon.alarm(t)
        if self._bus_alarm and not alarm:
            self._event("bus_alarm", "bus alarm cleared: no more evidence", logging.WARNING)
        self._bus_alarm = alarm
        return alarm

    def _note_loss(self, t: float) -> None:
        """A ``loss`` event when frames were dropped or missed since the last one (<= 1/s)."""
        drops = self.link.socket_drops
        missed = self._frames_missed()
        seen_drops, seen_missed = self._loss_seen
        if (drops, missed) == (seen_drops, seen_missed) or (
            t - self._loss_logged_at < LOSS_EVENT_INTERVAL_S
        ):
            return
        self._loss_seen = (drops, missed)
        self._loss_logged_at = t
        by_msg = self._missed_by_message()
        self._event(
            "loss",
            f"frames lost: {drops - seen_drops} dropped by the receive socket queue (full), "
            f"{missed - seen_missed} missed by counter gaps; totals {drops} dropped, "
            f"{missed} missed{_counts(by_msg)}",
            logging.WARNING,
            socket_drops=drops,
            missed=missed,
            missed_by_message=by_msg,
        )

    def _missed_by_message(self) -> dict[str, int]:
        """Frames missed by counter gaps per message, and SYNC's by its cycle numbers."""
        missed = self.io.receiver.missed_by_message()
        if self.trigger == "sync":
            missed["SYNC"] = self.sync_clock.missed
        return missed

    def _frames_missed(self) -> int:
        return self.io.receiver.stats.missed + (
            self.sync_clock.missed if self.trigger == "sync" else 0
        )

    def _bus_health(self, t: float) -> can.Message:
        return self.io.encoder.encode(
            BusHealth(
                self.busmon.alarm_kind(t),
                self.busmon.foreign_frames,
                self.link.socket_drops,
                self._frames_missed(),
                self.io.receiver.stats.rejected,
            )
        )

    # ---- the cycle ------------------------------------------------------------------------

    def _on_tick(self, tick: Tick) -> None:
        self._cycle(tick.lateness_ns, tick.missed, None)

    def _cycle(self, lateness_ns: int | None, missed: int, sync_cycle: int | None) -> None:
        if self._stopping:
            return  # the stop ramp commands from here on (_ramp_to_failsafe)
        start = time.perf_counter_ns()
        t = self.now()
        n = self.summary.cycles

        # read
        inputs = self.io.read_inputs(t)
        alarm = self._bus_alarm_now(t)
        health_inputs = replace(inputs.health, bus_alarm=alarm) if alarm else inputs.health
        transitions = self.health.update(health_inputs)
        if transitions:
            self._publish_transitions(transitions)
        if self.health.notes:
            for note in self.health.notes:
                self._event("waiting", note, logging.WARNING)
            self.health.notes.clear()

        # update
        results: Sequence[CornerResult] | None = None
        if self.health.controlling and inputs.imu is not None and inputs.usable:
            if not self._stepped_last:
                # Control resumes after a gap: start the estimator filters and adaptation
                # afresh instead of from states that are stale by the length of the gap; its
                # first outputs (primed at rest: rattle velocity exactly 0) do not drive the
                # currents until it has settled (safety.estimator_warmup).
                self.controller.reset()
                self._warmup_left = self.warmup_cycles
            else:
                self._restart_recovered_corners()
            imu = inputs.imu
            try:
                results = self.controller.step(
                    imu.heave_accel,
                    imu.roll_rate,
                    imu.pitch_rate,
                    inputs.travel,
                    t,
                    inputs.speed,
                    inputs.fresh,
                )
            except Exception as exc:  # a control-law bug must still leave a safe command
                self._cycle_error(exc)
        if results is not None:
            demanded = [r.current for r in results]
        else:
            demanded = [self.cfg.safety.failsafe_current] * len(CORNERS)
        self._stepped_last = results is not None
        self._failsafe_before = list(self.health.corner_failsafe)
        settled = [
            results is not None and self._warmup_left == 0 and left == 0
            for left in self._corner_warmup
        ]
        if results is not None:
            self._warmup_left = max(0, self._warmup_left - 1)
            self._corner_warmup = [max(0, left - 1) for left in self._corner_warmup]
        elapsed = t - self._last_cycle_t if self._last_cycle_t is not None else None
        self._last_cycle_t = t
        currents = self.health.currents(demanded, controlled=settled, elapsed=elapsed)

        # write
        duties, problem = self.io.safe_duties(currents)
        if problem is not None:
            self._output_guard(problem)
            currents = [self.cfg.safety.failsafe_current] * len(CORNERS)
        cmd = self.io.command(duties, self.health.mode, sync_cycle)
        sent = self.link.send(cmd)
        if sent:
            self._commanded_ns = time.monotonic_ns()
        if n % self.status_period_cycles == 0:
            alphas = [r.alpha for r in results] if results else [0.0] * len(CORNERS)
            self.link.send(
                self.io.status(
                    self.health.mode,
                    alphas,
                    self.summary.missed_deadlines,
                    self.health.corner_failsafe,
                    log_down=self.runlog is not None and self.runlog.down is not None,
                )
            )
            if self.runlog is not None or self.live is not None:
                status, t_status = self._status_record(), time.time_ns()
                if self.runlog is not None:
                    self.runlog.status(status, t_status)
                if self.live is not None:
                    self.live.status(status, t_status)
        if n % self.health_period_cycles == 0:
            self.link.send(self._bus_health(t))
            self._note_loss(t)

        self.summary.cycles = n + 1
        self.summary.missed_deadlines += missed
        self._last_cycle_ns = time.monotonic_ns()
        exec_ns = time.perf_counter_ns() - start
        self._cycle_hist.add(exec_ns)
        if self.runlog is not None or self.live is not None:
            got = inputs.imu
            fs = self.health.corner_failsafe
            record = CycleRecord(
                cycle=n,
                t=t,
                mode=self.health.mode.name,
                failsafe=(fs[0], fs[1], fs[2], fs[3]),
                heave_accel=got.heave_accel if got is not None else None,
                roll_rate=got.roll_rate if got is not None else None,
                pitch_rate=got.pitch_rate if got is not None else None,
                travel_in=inputs.travel,
                current=(currents[0], currents[1], currents[2], currents[3]),
                duty=duties,
                sent=sent,
                lateness_us=lateness_ns / 1000.0 if lateness_ns is not None else None,
                missed=missed,
                sync_cycle=sync_cycle,
                exec_us=exec_ns / 1000.0,
                outputs=frames_io.corner_outputs(results) if results is not None else None,
            )
            # encoded by the log's writer thread (RunLog.cycle), not here on the cycle
            t_ns = time.time_ns()
            if self.runlog is not None:
                self.runlog.cycle(record, t_ns)
            if self.live is not None:
                self.live.cycle(record, t_ns)

    def _restart_recovered_corners(self) -> None:
        """A corner back from failsafe while control ran on (DEGRADED -> ACTIVE): its filters
        ran on the input that was bad; restart them and warm them up like after a gap."""
        pipelines = getattr(self.controller, "pipelines", None)
        for i, (was, now) in enumerate(
            zip(self._failsafe_before, self.health.corner_failsafe, strict=True)
        ):
            if was and not now:
                if pipelines is not None:
                    pipelines[i].reset()
                self._corner_warmup[i] = self.warmup_cycles

    def _status_record(self) -> dict[str, Any]:
        """The ``/status`` record: the run's counters so far (at the status frame period)."""
        s = self.summary
        runlog = self.runlog
        return {
            "mode": self.health.mode.name,
            "cycles": s.cycles,
            "missed_deadlines": s.missed_deadlines,
            "frames_sent": s.frames_sent,
            "frames_received": s.frames_received,
            # live, as the exit summary counts them (issue 25 item 7: the summary's field is
            # filled at exit only, so /status said 0 beside 1994 CRC rejections)
            "frames_rejected": self._frames_rejected(),
            "error_frames": s.error_frames,
            "send_failures": s.send_failures,
            "bus_reopens": s.bus_reopens,
            "cycle_errors": s.cycle_errors,
            "log_records": runlog.written if runlog is not None else 0,
            "log_dropped": runlog.dropped if runlog is not None else 0,
            "rejections": {
                f"{name}:{reason.value}": n
                for (name, reason), n in self.io.receiver.rejections.items()
            },
        }

    def _output_guard(self, problem: str) -> None:
        """A command that is not a finite duty in [0, 1] was replaced by the failsafe duty."""
        self.summary.output_guard_trips += 1
        if self._guard_logged < 10:  # the first few as events, then only counted
            self._guard_logged += 1
            self._event(
                "guard",
                f"command not sent ({problem}): failsafe duty {self.io.failsafe_duties[0]:.3f} "
                "sent instead",
                logging.ERROR,
            )

    def _cycle_error(self, exc: Exception) -> None:
        self.summary.cycle_errors += 1
        if self.summary.cycle_errors <= 10:  # the first few in full, then only counted
            log.exception("control step failed (failsafe currents this cycle): %s", exc)

    # ---- offline drive (semiactive.logtools.replay) ---------------------------------------

    def start_offline(self, bus: can.BusABC) -> None:
        """Start without loop, trigger or bus link: ``bus`` takes what is sent. Then
        :meth:`feed` each received frame and :meth:`tick` each timer cycle (replay)."""
        self.link.bus = bus
        self._publish_transitions(self.health.start())

    def feed(self, msg: can.Message) -> None:
        """One received frame, down the same path as a frame from the bus (sync: the cycle)."""
        self._on_frame(msg)

    def tick(self, lateness_ns: int | None, missed: int) -> None:
        """One timer-triggered cycle, as :meth:`_on_tick` runs it."""
        self._cycle(lateness_ns, missed, None)

    # ---- calibration reload ---------------------------------------------------------------

    async def reload_calibration(self) -> bool:
        """Reload the damper map named in the config; a bad file is refused, the old map stays.

        The file is read in a daemon thread (:class:`~.offloop.OffLoopRunner`) with a limit of
        :data:`RELOAD_TIMEOUT_S`, only if it is a regular file (a FIFO or device is refused
        without blocking), and nothing on the way out waits for that thread (issue 14 item 11).
        """
        from semiactive.damper_file import damper_map_for

        try:
            # Parsing and validating happen off the loop; the swap is one assignment between
            # two cycles, so a cycle never sees half a map.
            dmap = await self._reloader.run(lambda: damper_map_for(self.cfg), RELOAD_TIMEOUT_S)
        except (UserError, OffLoopTimeout, OffLoopBusy) as exc:
            self.summary.reloads_refused += 1
            self._event(
                "reload",
                f"calibration reload refused, keeping the map in use ({self._map_text}): {exc}",
                logging.ERROR,
                ok=False,
            )
            return False
        self.controller.set_damper_map(dmap)
        self.busmon.heave.set_damper_map(dmap)
        self._map_text = describe_map(dmap)
        self.summary.reloads += 1
        self._event("reload", f"calibration reloaded: {self._map_text}", ok=True)
        return True

    # ---- run ------------------------------------------------------------------------------

    def request_stop(self) -> None:
        """Ask a running :meth:`run` to stop (safe from signal handlers and other tasks)."""
        if self._stop is not None:
            self._stop.set()

    async def run(
        self,
        stop_event: asyncio.Event | None = None,
        *,
        duration: float | None = None,
        handle_signals: bool = False,
        ready: Callable[[], None] | None = None,
    ) -> RunSummary:
        """Run until ``stop_event`` is set, ``duration`` [s] elapsed or SIGTERM/SIGINT.

        On the way out the failsafe command is sent, the log is flushed and closed.
        ``handle_signals`` installs SIGTERM/SIGINT (stop) and SIGHUP (reload) handlers.
        ``ready`` is called once the bus is open and cycles are about to start.
        """
        loop = asyncio.get_running_loop()
        self._stop = stop_event or asyncio.Event()
        self.link.attach(loop, self._stop)
        installed: list[int] = []
        try:
            # the live view first: a port in use is refused before a log file is created
            live_url = self.live.start() if self.live is not None else None
            self._start_log()
            if live_url is not None:
                self._event("live", f"live view (Foxglove WebSocket) on {live_url}")
            if self._realtime:
                from semiactive.daemon.realtime import configure_realtime

                for step, outcome in configure_realtime(self.cfg.realtime).items():
                    self._event("realtime", f"realtime {step}: {outcome}")
                prio = self.cfg.realtime.sched_fifo_priority
                if self.runlog is not None and prio > 1 and _is_fifo():
                    outcome = self.runlog.set_fifo_priority(prio - 1)
                    self._event("realtime", f"realtime log writer thread: {outcome}")
            self._start_freshness()
            try:
                self.link.open()
            except UserError:
                # a log of a run that never had a bus holds nothing but its start (issue 25
                # item 12: three records per failed start, a log per restart of the unit)
                if self.runlog is not None:
                    self.runlog.discard()
                raise
            self._publish_transitions(self.health.start())
            if handle_signals:
                installed = self._install_signals(loop)
            if duration is not None:
                loop.call_later(duration, self._stop.set)
            self._t0_ns = self._last_cycle_ns = time.monotonic_ns()
            # the wall clock at the daemon clock's zero, for replay (log times are wall time)
            self._t0_wall_ns = time.time_ns()
            self._start_trigger(loop)
            self.notifier.notify("READY=1", f"STATUS={self._status_line(self.health.mode.name)}")
            if self.notifier.watchdog_interval:
                self._tasks.append(loop.create_task(self._watchdog()))
            self._tasks.append(loop.create_task(self._periodic_stats()))
            if self.freshness is not None:
                self._tasks.append(loop.create_task(self._keep_freshness()))
            if ready is not None:
                ready()
            await self._stop.wait()
            await self._ramp_to_failsafe()
        finally:
            self.notifier.notify("STOPPING=1")
            for sig in installed:
                loop.remove_signal_handler(sig)
            self._shutdown()
            self.link.detach()
        return self.summary

    # ---- SecOC freshness across restarts (daemon/freshness.py) ---------------------------

    def _start_freshness(self) -> None:
        """Take the recorded freshness and record the first reserve, before the first frame."""
        if self.freshness is None or self._freshness_path is None:
            if self.cfg.security.authenticate:
                self._event(
                    "secoc",
                    "SecOC freshness is not kept across restarts (no security.freshness_file, "
                    "no $STATE_DIRECTORY): after a restart the peers refuse this daemon's "
                    "frames until its counters pass the old ones (docs/security.md, Restarts)",
                    logging.WARNING,
                )
            return
        if self._freshness_warning:
            self._event("secoc", self._freshness_warning, logging.WARNING)
        self._record_freshness(self.freshness.reserve(self.now()))
        starts = ", ".join(
            f"{n} from {a.freshness + 1}" for n, a in self.freshness.authenticators.items()
        )
        self._event("secoc", f"SecOC freshness from {self._freshness_path}: {starts or '-'}")

    def _record_freshness(self, state: freshness.FreshnessState) -> bool:
        assert self._freshness_path is not None
        try:
            freshness.save_state(self._freshness_path, state)
        except freshness.OutputError as exc:
            self._event("secoc", f"SecOC freshness not recorded: {exc}", logging.WARNING)
            return False
        return True

    async def _keep_freshness(self) -> None:
        """Record the next reserve when a sender used half of it, and the received values
        every RX_RECORD_S, in a thread (a write and its fsync must not hold the loop)."""
        keeper = self.freshness
        assert keeper is not None
        while True:
            await asyncio.sleep(FRESHNESS_CHECK_S)
            now = self.now()
            if keeper.due(now):
                await asyncio.to_thread(self._record_freshness, keeper.reserve(now))

    def _start_log(self) -> None:
        if not self._record:
            return
        meta = {
            "program": f"semiactive {__version__}",
            "config": self.cfg.source,
            "vehicle": self.cfg.vehicle.name,
            "controller": self.cfg.controller.kind,
            "rate_hz": f"{self.rate_hz:g}",
            "trigger": self.trigger,
            "damper_map": self.loaded.map_source,
            "dbc": self.loaded.dbc_source,
            "bus": f"{self.cfg.bus.interface}:{self.cfg.bus.channel}",
            "corners": ",".join(CORNERS),
            # what a replay needs to run this recording's controller again (semiactive
            # replay): the effective config and the texts of the map and DBC it loaded
            **recorded_inputs(self.cfg, self.loaded),
            "secoc": describe_secoc(self.loaded),
        }
        self.runlog = RunLog(
            self.cfg.logging, meta, directory=self._log_dir, database=self.loaded.database
        )
        self.runlog.start()
        if self.runlog.down is not None:
            # a full or read-only log disk never keeps the car from being controlled
            self._event(
                "log",
                f"cannot open a log ({self.runlog.down}): control starts without a log; "
                f"retrying with a back-off up to every {RETRY_MAX_S:g} s",
                logging.ERROR,
                down=self.runlog.down,
            )
        else:
            log.info("logging to %s", self.runlog.files[0])

    def _install_signals(self, loop: asyncio.AbstractEventLoop) -> list[int]:
        assert self._stop is not None
        stop = self._stop

        def on_stop(signame: str) -> None:
            log.info("%s received: stopping", signame)
            stop.set()

        def on_hup() -> None:
            log.info("SIGHUP received: reloading the calibration")
            self._tasks.append(loop.create_task(self.reload_calibration()))

        loop.add_signal_handler(signal.SIGTERM, on_stop, "SIGTERM")
        loop.add_signal_handler(signal.SIGINT, on_stop, "SIGINT")
        loop.add_signal_handler(signal.SIGHUP, on_hup)
        return [signal.SIGTERM, signal.SIGINT, signal.SIGHUP]

    def _start_trigger(self, loop: asyncio.AbstractEventLoop) -> None:
        if self.trigger == "timer":
            self._ticker, text = start_ticker(loop, self.rate_hz, self._on_tick)
            self._ratekeeper = self._ticker.ratekeeper
            self.summary.tick_source = self._ticker.kind
            self._event(
                "tick",
                text,
                logging.INFO if self._ticker.kind == "timerfd" else logging.WARNING,
                clock_origin_wall_ns=self._t0_wall_ns,
            )
            self._tasks.append(loop.create_task(self._overload_watch()))
            return
        self.summary.tick_source = self.trigger
        self._event(
            "tick",
            f"cycles triggered by each valid {self.trigger.upper()} frame",
            clock_origin_wall_ns=self._t0_wall_ns,
        )
        if self.trigger == "imu":
            # Without IMU frames there are no cycles: a slow backup timer still runs one when
            # the IMU has been silent for longer than the amplifier's command timeout / 2, so
            # FAILSAFE is entered, published and commanded.
            self._tasks.append(loop.create_task(self._imu_backup()))

    async def _imu_backup(self) -> None:
        assert self._stop is not None
        interval = self.cfg.amplifier.command_timeout / 2.0
        while not self._stop.is_set():
            await asyncio.sleep(interval)
            if time.monotonic_ns() - self._last_cycle_ns > interval * 1e9:
                self.summary.backup_cycles += 1
                self._cycle(None, 0, None)

    async def _watchdog(self) -> None:
        """WATCHDOG=1 only while cycles advance: a stuck cycle path gets the unit restarted."""
        assert self._stop is not None and self.notifier.watchdog_interval
        interval = self.notifier.watchdog_interval
        last = -1
        while not self._stop.is_set():
            if self.summary.cycles != last:
                last = self.summary.cycles
                self.notifier.notify("WATCHDOG=1")
            await asyncio.sleep(interval)

    async def _overload_watch(self) -> None:
        """Timer trigger: warn (journal, /events) while the rate is not sustained, once a minute."""
        prev_cycles, prev_missed = self.summary.cycles, self.summary.missed_deadlines
        warned_at: float | None = None
        while True:
            await asyncio.sleep(OVERLOAD_WINDOW_S)
            s = self.summary
            text = overload_message(
                self.rate_hz,
                s.cycles - prev_cycles,
                s.missed_deadlines - prev_missed,
                OVERLOAD_WINDOW_S,
                _is_fifo(),
            )
            prev_cycles, prev_missed = s.cycles, s.missed_deadlines
            if text is None:
                warned_at = None
                continue
            now = time.monotonic()
            if warned_at is None or now - warned_at >= STATS_INTERVAL_S:
                warned_at = now
                self._event("overload", text, logging.WARNING)

    async def _periodic_stats(self) -> None:
        """Every STATS_INTERVAL_S: cycles, missed deadlines, lateness, log drops (journal+MCAP)."""
        while True:
            await asyncio.sleep(STATS_INTERVAL_S)
            self._fill_summary()
            if self.runlog is not None:
                # the log may have come back (or gone): STATUS= says how it is now
                self.notifier.notify(f"STATUS={self._status_line(self.health.mode.name)}")
            s = self.summary
            lat = s.lateness
            self._event(
                "stats",
                f"{s.cycles} cycles, {s.missed_deadlines} missed, mode {s.mode}"
                + (
                    f", lateness p50 {lat['p50_us']:.0f} us p99 {lat['p99_us']:.0f} us "
                    f"max {lat['max_us']:.0f} us"
                    if lat.get("samples")
                    else ""
                )
                + f", {s.frames_rejected} frames rejected{_counts(s.rejections)}"
                + f", {s.socket_drops} dropped by the socket queue"
                + f", {sum(s.frames_missed.values())} missed by counter gaps"
                + f"{_counts(s.frames_missed)}, bus alarms {s.bus_alarms}"
                + f", {s.log_dropped} log records dropped",
                cycles=s.cycles,
                missed=s.missed_deadlines,
                lateness=lat,
                # not "rejections": hil.logread takes an event with that key for the final
                # counts of a run (and sums them over events)
                rejected_by=s.rejections,
                socket_drops=s.socket_drops,
                frames_missed=s.frames_missed,
                bus_alarms=s.bus_alarms,
                foreign_frames=s.foreign_frames,
            )

    async def _ramp_to_failsafe(self) -> None:
        """At stop (SIGTERM, ``systemctl stop``, can0 gone): take the commanded currents to
        ``safety.failsafe_current`` at ``safety.current_ramp_rate`` instead of a step.

        The control cycles end here; one DAMPER_COMMAND (mode FAILSAFE) per control period
        carries the health ramp (:meth:`HealthMonitor.currents` with no corner controlled: the
        same rate x elapsed rule, capped at the coil time constant, as a mode change), from the
        currents the amplifier applies now: the last command, or its ``fallback_duty`` when the
        last accepted one is older than ``amplifier.command_timeout``. 4.2 A -> 2 A at 100 A/s
        is 22 frames (22 ms at 1 kHz); a config whose ramp would take longer than
        ``config.MAX_STOP_RAMP_S`` is refused at load. Without a bus nothing can be sent: the
        amplifier then holds the last command for ``command_timeout`` and applies its fallback
        duty (its own contract, firmware_interface/amplifier.py), smoothed only by the coil's
        lag.
        """
        self._stopping = True
        if self._ticker is not None:
            self._ticker.stop()
            self._ticker = None
        amp = self.cfg.amplifier
        fs = self.cfg.safety.failsafe_current
        if not self.link.is_open:
            self._event(
                "stop",
                f"CAN bus {self.link.name} down at stop: no failsafe ramp can be sent; the "
                f"amplifier applies its fallback duty {amp.fallback_duty:g} after "
                f"amplifier.command_timeout {amp.command_timeout:g} s without a command",
                logging.WARNING,
            )
            return
        ramp = self.health.ramp
        now_ns = time.monotonic_ns()
        prev_ns = self._commanded_ns
        if prev_ns is None or now_ns - prev_ns > amp.command_timeout * 1e9:
            # the amplifier is on its timeout fallback: ramp from the current it drives
            ramp.start_from(currents_for_duties((amp.fallback_duty,) * 4, amp))
            prev_ns = now_ns - round(self.dt * 1e9)
        start_currents = list(ramp.output)
        target = [fs] * len(CORNERS)
        period_ns = round(self.dt * 1e9)
        t0_ns, frames = now_ns, 0
        while ramp.output != target:
            while (wait_ns := prev_ns + period_ns - time.monotonic_ns()) > 0:
                await asyncio.sleep(wait_ns * 1e-9)
            now_ns = time.monotonic_ns()
            currents = self.health.currents(
                target, controlled=False, elapsed=(now_ns - prev_ns) * 1e-9
            )
            prev_ns = now_ns
            duties, _ = self.io.safe_duties(currents)
            if not self.link.send(self.io.command(duties, ControllerMode.FAILSAFE, None)):
                self._event(
                    "stop",
                    f"stop ramp cut short after {frames} frames at "
                    f"{_amps(currents)} A: the send failed",
                    logging.WARNING,
                )
                return
            frames += 1
        if frames:
            self._event(
                "stop",
                f"currents ramped from {_amps(start_currents)} A to the failsafe current "
                f"{fs:g} A in {frames} frames, {(prev_ns - t0_ns) * 1e-6:.1f} ms "
                f"(safety.current_ramp_rate {self.cfg.safety.current_ramp_rate:g} A/s)",
                frames=frames,
            )

    def _shutdown(self) -> None:
        if self._ticker is not None:
            self._ticker.stop()
            self._ticker = None
        for task in self._tasks:
            task.cancel()
        self.link.cancel_reopen()
        if self.link.is_open:
            fs = [self.cfg.safety.failsafe_current] * len(CORNERS)
            if self.link.send(self.io.command(self.io.duties(fs), ControllerMode.FAILSAFE, None)):
                self._event("stop", "failsafe command sent")
        self._event("stop", f"stopping after {self.summary.cycles} cycles")
        if self.runlog is not None:
            # the run's final counters: readers of the log (hil.logread) take the last record
            self.runlog.status(self._status_record(), time.time_ns())
        self.link.close()
        if self.live is not None:
            self.live.close()
        if self.freshness is not None and self._freshness_path is not None:
            self._record_freshness(self.freshness.final())
        self._fill_summary()
        if self.runlog is not None:
            rl = self.runlog
            rl.close()
            self._fill_summary()
            # after close: the journal gets it even though the log file no longer can
            log.log(
                logging.WARNING if rl.dropped_at_close else logging.INFO,
                "log closed in %.2f s: %d records written, %d dropped (%d still queued at stop "
                "after logging.close_timeout %g s)",
                rl.close_seconds or 0.0,
                rl.written,
                rl.dropped,
                rl.dropped_at_close,
                self.cfg.logging.close_timeout,
            )

    def _frames_rejected(self) -> int:
        """Received frames refused: by the receiver's checks, or undecodable."""
        return self.io.rejected() + self._undecodable

    def _fill_summary(self) -> None:
        s = self.summary
        s.frames_rejected = self._frames_rejected()
        rx = self.io.receiver
        s.rejections = {f"{m}:{r.value}": n for (m, r), n in sorted(rx.rejections.items())}
        s.frames_missed = self._missed_by_message()
        s.socket_drops = self.link.socket_drops
        s.foreign_frames = self.busmon.foreign_frames
        s.bus_alarms = self.busmon.alarms
        s.bus_evidence = dict(self.busmon.evidence)
        s.heave_residual_ratio_max = round(self.busmon.heave.residual_ratio_max, 4)
        if self._ratekeeper is not None:
            s.lateness = self._ratekeeper.report()
        s.cycle_time = self._cycle_hist.summary()
        if self.live is not None:
            s.live = self.live.stats()
        if self.runlog is not None:
            s.log_files = [str(p) for p in self.runlog.files]
            s.log_records = self.runlog.written
            s.log_dropped = self.runlog.dropped
            s.log_dropped_at_close = self.runlog.dropped_at_close
            s.log_close_seconds = self.runlog.close_seconds
            s.log_failed = self.runlog.failed


def _is_fifo() -> bool:
    try:
        return os.sched_getscheduler(0) == os.SCHED_FIFO
    except (OSError, AttributeError):
        return False


def run_cli(
    cfg: Config,
    *,
    duration: float | None,
    log_dir: str | None,
    live: LiveView | None = None,
) -> int:
    """``semiactive run``: the daemon in this process with signals and the real-time set-up."""
    daemon = Daemon(cfg, log_dir=log_dir, realtime=True, live=live)
    summary = asyncio.run(daemon.run(duration=duration, handle_signals=True))
    print(f"semiactive run: {summary.describe()}", file=sys.stderr)
    return 0
