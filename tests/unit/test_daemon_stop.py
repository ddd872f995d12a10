"""The stop path (issue 24): the commanded currents ramp to the failsafe current instead of a step.

The daemon runs in-process on python-can's virtual bus in lockstep (tests/unit/test_daemon_run.py's
Feeder) with the ``constant_current`` controller at 4.2 A, so a step at stop would be 2.2 A in
one frame. Every test reads the DAMPER_COMMAND frames the daemon sent, with the bus's send
timestamps, and checks them against ``safety.current_ramp_rate``: at a stop event, at SIGTERM
(what ``systemctl stop`` sends), when the amplifier is already on its timeout fallback, and when
the bus is down at stop (can0 gone: nothing can be sent, the amplifier falls back by itself).
The last test: a stop at 1 kHz on the host with the real log writer drops no record.
"""

from __future__ import annotations

import asyncio
import errno
import itertools
import os
import signal
from pathlib import Path
from typing import Any

import can
import pytest

from semiactive.config import Config, load_config
from semiactive.daemon.daemon import Daemon, RunSummary
from semiactive.firmware_interface.amplifier import AmplifierContract, currents_for_duties
from semiactive.firmware_interface.frames import ControllerMode, DamperCommand, SyncFrame
from semiactive.hil.inprocess import run_virtual
from semiactive.recording import read_events
from tests.hil.hilkit import short_rough
from tests.unit.test_daemon_run import DT, Feeder, make_cfg, run

HIGH = 4.2  # A: the amplifier's max_current in sts.yaml, 2.2 A above the failsafe current
QUANTUM = 0.0042 + 1e-6
"""A: two duties each rounded to the DBC's 0.001 (x gain 4.2 A) may differ by this much more."""


@pytest.fixture
def cfg(sts_config_path: Path, tmp_path: Path) -> Config:
    return make_cfg(
        load_config(sts_config_path), tmp_path, kind="constant_current", constant_current=HIGH
    )


class Recorder(Feeder):
    """The Feeder, draining the frames still coming after a stop."""

    async def drain(self, quiet: float = 0.2) -> None:
        """Take every command still coming (the stop ramp) until the bus is quiet ``quiet`` s."""
        while True:
            try:
                await self.next_command(timeout=quiet)
            except TimeoutError:
                return

    @property
    def timed(self) -> list[tuple[float, DamperCommand]]:
        """Every command received, with the bus's send timestamp [s]."""
        return list(zip(self.command_times, self.commands, strict=True))


def currents(cfg: Config, cmd: DamperCommand) -> tuple[float, float, float, float]:
    return currents_for_duties(cmd.duty, cfg.amplifier)


def assert_ramped(cfg: Config, timed: list[tuple[float, DamperCommand]]) -> int:
    """No step above the ramp, the last command FAILSAFE at the failsafe current; returns the
    number of commands after the last controlled one.

    The ramp moves by rate x the time since the previous frame (at least one period, at most
    the coil time constant), timed by the daemon just before each send; the bus stamps the
    frame a little later, by an amount that varies (a GIL switch, a preemption). So: each frame
    within rate x (its gap + half a period), and over any stretch of frames no faster than the
    rate with one period of slack (that jitter does not add up)."""
    rate = cfg.safety.current_ramp_rate
    tau = cfg.amplifier.coil_time_constant
    fs = cfg.safety.failsafe_current
    # from the last controlled command on: the stop path (before it, in lockstep, cycles come
    # as fast as the feeder sends SYNCs, and the daemon's clock is cycle x period, not wall time)
    controlled = [k for k, (_, c) in enumerate(timed) if c.mode == ControllerMode.ACTIVE]
    amps = [(t, currents(cfg, c)) for t, c in timed[controlled[-1] :]]
    for (t0, a), (t1, b) in itertools.pairwise(amps):
        allowed = rate * min(max(t1 - t0, DT) + DT / 2, tau) + QUANTUM
        for ia, ib in zip(a, b, strict=True):
            assert abs(ib - ia) <= allowed, (ia, ib, t1 - t0)
    for i, (t0, a) in enumerate(amps):
        for t1, b in amps[i + 1 :]:
            for ia, ib in zip(a, b, strict=True):
                assert abs(ib - ia) <= rate * (t1 - t0 + DT) + QUANTUM, (ia, ib, t1 - t0)
    last = timed[-1][1]
    assert last.mode == ControllerMode.FAILSAFE
    assert currents(cfg, last) == pytest.approx((fs,) * 4, abs=QUANTUM)
    return len(timed) - 1 - controlled[-1]


async def _to_high(feeder: Recorder, cfg: Config) -> int:
    """Lockstep cycles until every corner is commanded HIGH; returns the next cycle number."""
    for k in range(400):
        cmd = await feeder.step(k)
        if min(currents(cfg, cmd)) > HIGH - QUANTUM:
            return k + 1
    raise AssertionError("the constant 4.2 A was never commanded")


async def _start(cfg: Config, **run_kw: Any) -> tuple[Daemon, Recorder, asyncio.Task[RunSummary]]:
    daemon = Daemon(cfg)
    ready = asyncio.Event()
    task = asyncio.create_task(daemon.run(ready=ready.set, **run_kw))
    await asyncio.wait_for(ready.wait(), 10)
    return daemon, Recorder(cfg.bus.channel), task


def _stop_events(summary: RunSummary) -> list[str]:
    return [e["message"] for e in read_events(summary.log_files[0]) if e["kind"] == "stop"]


def test_a_stop_ramps_the_currents_to_failsafe_at_the_ramp_rate(cfg: Config) -> None:
    async def main() -> tuple[Recorder, RunSummary, float]:
        stop = asyncio.Event()
        _daemon, feeder, task = await _start(cfg, stop_event=stop)
        loop = asyncio.get_running_loop()
        try:
            await _to_high(feeder, cfg)
            t_stop = loop.time()
            stop.set()
            summary = await task
            took = loop.time() - t_stop
            await feeder.drain()
        finally:
            feeder.close()
        return feeder, summary, took

    feeder, summary, took = run(main())
    n = assert_ramped(cfg, feeder.timed)
    # 2.2 A at 100 A/s: 22 ms, one frame per 1 ms period (0.1 A each; a frame that comes late
    # moves by rate x its lateness), plus the final failsafe frame; never more than that
    assert 3 <= n <= 24, n
    ramp = feeder.timed[-n - 1 :]
    span = ramp[-1][0] - ramp[0][0]
    assert 2.2 / cfg.safety.current_ramp_rate - DT <= span < 0.5, span
    assert took < 2.0  # well inside TimeoutStopSec (10 s) on any host
    [ramped] = [m for m in _stop_events(summary) if "ramped" in m]
    assert "from 4.2/4.2/4.2/4.2 A to the failsafe current 2 A" in ramped


def test_sigterm_ramps_too(cfg: Config) -> None:
    """SIGTERM (``systemctl stop``'s KillSignal) takes the same path as a stop event."""

    async def main() -> Recorder:
        _daemon, feeder, task = await _start(cfg, handle_signals=True)
        try:
            await _to_high(feeder, cfg)
            os.kill(os.getpid(), signal.SIGTERM)
            await feeder.drain()
            await task
        finally:
            feeder.close()
        return feeder

    feeder = run(main())
    assert 3 <= assert_ramped(cfg, feeder.timed) <= 24


def test_a_stop_after_the_amplifier_timed_out_ramps_from_its_fallback(cfg: Config) -> None:
    """No command for longer than amplifier.command_timeout: the amplifier drives its fallback
    duty (2 A), not the last 4.2 A command; ramping from 4.2 A would jolt it back up."""

    async def main() -> Recorder:
        stop = asyncio.Event()
        _daemon, feeder, task = await _start(cfg, stop_event=stop)
        try:
            await _to_high(feeder, cfg)
            await asyncio.sleep(3 * cfg.amplifier.command_timeout)  # no SYNC: no cycle
            stop.set()
            await feeder.drain()
            await task
        finally:
            feeder.close()
        return feeder

    feeder = run(main())
    fallback = currents_for_duties((cfg.amplifier.fallback_duty,) * 4, cfg.amplifier)
    stop_frames = [c for _, c in feeder.timed if c.mode == ControllerMode.FAILSAFE]
    assert stop_frames
    for got in (currents(cfg, c) for c in stop_frames):
        for i, f in zip(got, fallback, strict=True):
            assert abs(i - f) <= cfg.safety.current_ramp_rate * DT + QUANTUM


class _DownBus:
    """A virtual bus whose interface goes away (ENETDOWN on send) once ``down`` is set."""

    down = False

    def __init__(self, real: can.BusABC) -> None:
        self._real = real

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if _DownBus.down:
            raise can.CanOperationError("Failed to transmit: Network is down", errno.ENETDOWN)
        self._real.send(msg, timeout)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._real, name)


@pytest.mark.parametrize("when", ["before stop", "at stop"])
def test_a_bus_lost_at_stop_sends_nothing_and_the_amplifier_falls_back(
    cfg: Config, when: str
) -> None:
    """can0 gone (``ip link del can0``, BindsTo): before the stop the link is torn down, at the
    stop the first ramp frame fails. Either way nothing more reaches the bus, the daemon exits
    at once and says so, and the amplifier (its contract) holds the last command for
    ``command_timeout``, then applies its fallback duty: the only "ramp" left is the coil's lag."""
    opened: list[int] = []

    def factory(bus_cfg: Any) -> Any:
        opened.append(1)
        if len(opened) > 1:
            raise OSError(errno.ENODEV, "No such device")  # can0 stays gone
        return _DownBus(can.Bus(bus_cfg.channel, interface="virtual"))

    async def main() -> tuple[Recorder, RunSummary, float]:
        _DownBus.down = False
        stop = asyncio.Event()
        daemon = Daemon(cfg, bus_factory=factory)
        ready = asyncio.Event()
        task = asyncio.create_task(daemon.run(stop, ready=ready.set))
        await asyncio.wait_for(ready.wait(), 10)
        feeder = Recorder(cfg.bus.channel)
        loop = asyncio.get_running_loop()
        try:
            k = await _to_high(feeder, cfg)
            _DownBus.down = True
            if when == "before stop":
                feeder.sensors(k)
                feeder.send(SyncFrame(k % 256))
                for _ in range(100):
                    if not daemon.link.is_open:
                        break
                    await asyncio.sleep(0.01)
                assert not daemon.link.is_open
            t0 = loop.time()
            stop.set()
            summary = await task
            took = loop.time() - t0
            await feeder.drain()
        finally:
            feeder.close()
            _DownBus.down = False
        return feeder, summary, took

    feeder, summary, took = run(main())
    assert took < 1.0
    # nothing after the loss: the last frame on the bus is the last 4.2 A command
    assert min(currents(cfg, feeder.timed[-1][1])) > HIGH - QUANTUM
    events = _stop_events(summary)
    if when == "before stop":
        assert any("down at stop: no failsafe ramp can be sent" in m for m in events), events
    else:
        assert any("stop ramp cut short after 0 frames" in m for m in events), events
    # what the coils get then: the amplifier's own timeout fallback
    amp = AmplifierContract(cfg.amplifier)
    _, last = feeder.timed[-1]
    amp.command(last, 0.0)
    assert amp.output(cfg.amplifier.command_timeout * 0.9).current == pytest.approx(
        (HIGH,) * 4, abs=QUANTUM
    )
    out = amp.output(cfg.amplifier.command_timeout * 1.1)
    assert out.fallback
    assert out.current == pytest.approx(
        currents_for_duties((cfg.amplifier.fallback_duty,) * 4, cfg.amplifier)
    )


def test_a_stop_at_1khz_on_the_host_drops_no_log_record(cfg: Config, tmp_path: Path) -> None:
    """The real writer (RunLog), the timer trigger at 1 kHz and the vehicle node in real time
    (every IMU, TRAVEL, command frame and cycle record queued: ~5 records per cycle), then the
    stop: every record queued is written, none dropped by the full queue or at the close budget
    (logging.close_timeout). In the emulated guest the same stop drops thousands (the writer
    starves behind the SCHED_FIFO cycle: docs/daemon.md, "Under systemd"); here it must not."""
    run = run_virtual(cfg, short_rough(1.0), "adaptive", tmp_path / "host", lockstep=False)
    s = run.daemon
    # the node ran (its frames were received and queued); the final mode may be FAILSAFE: two
    # real-time loops in one process on a busy host miss deadlines (not what is checked here)
    assert s["cycles"] > 1000 and s["frames_received"] > s["cycles"], s
    assert s["log_dropped"] == 0, s
    assert s["log_dropped_at_close"] == 0
    assert s["log_records"] > 3 * s["cycles"]
