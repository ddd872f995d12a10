"""The daemon in-process on python-can's virtual bus, fed by a scripted sensor node.

Lockstep (``trigger: sync``) makes these deterministic: each step the feeder sends IMU, TRAVEL
(and every 10th step AMPLIFIER_STATUS) frames, then SYNC(k), and waits for the DAMPER_COMMAND
that echoes k. Timer-mode checks use only bounds that hold on any machine.
"""

from __future__ import annotations

import asyncio
import contextlib
import errno
import itertools
import math
import time
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

import can
import pytest

from semiactive.config import Config, load_config
from semiactive.daemon.daemon import Daemon, RunSummary
from semiactive.errors import UserError
from semiactive.firmware_interface.amplifier import duty_for_current
from semiactive.firmware_interface.codec import FrameEncoder, FrameReceiver, load_database
from semiactive.firmware_interface.frames import (
    AmplifierFault,
    AmplifierStatus,
    BusAlarm,
    BusHealth,
    ControllerMode,
    ControllerStatus,
    DamperCommand,
    ImuSample,
    SyncFrame,
    TravelSample,
    sync_echo_matches,
)
from semiactive.recording import CYCLE_SCHEMA, read_cycles, read_events, read_frames

_channels = itertools.count()
DT = 1e-3


def make_cfg(base: Config, tmp_path: Path, trigger: str = "sync", **controller: Any) -> Config:
    channel = f"daemon-test-{next(_channels)}"
    return base.model_copy(
        update={
            "bus": base.bus.model_copy(update={"interface": "virtual", "channel": channel}),
            "controller": base.controller.model_copy(update={"trigger": trigger, **controller}),
            "logging": base.logging.model_copy(update={"directory": str(tmp_path / "logs")}),
        }
    )


@pytest.fixture
def cfg(sts_config_path: Path, tmp_path: Path) -> Config:
    return make_cfg(load_config(sts_config_path), tmp_path)


class Feeder:
    """A scripted vehicle node: sensor frames encoded with FrameEncoder, commands decoded."""

    def __init__(self, channel: str) -> None:
        self.db = load_database()
        self.enc = FrameEncoder(self.db)
        self.rx = FrameReceiver(self.db, accept={DamperCommand, ControllerStatus, BusHealth})
        self.bus = can.Bus(channel, interface="virtual")
        self.frames: asyncio.Queue[can.Message] = asyncio.Queue()
        self.notifier = can.Notifier(
            self.bus, [self.frames.put_nowait], timeout=0.05, loop=asyncio.get_running_loop()
        )
        self.statuses: list[ControllerStatus] = []
        self.bus_health: list[BusHealth] = []
        self.commands: list[DamperCommand] = []
        self.command_times: list[float] = []
        """The bus's send timestamp [s] of each of ``commands``."""
        self.sent = 0
        self.frozen: dict[int, float] = {}

    def travel(self, k: int) -> tuple[float, float, float, float]:
        t = [0.01 * math.sin(2 * math.pi * 3 * k * DT + i) for i in range(4)]
        for i, v in self.frozen.items():
            t[i] = v
        return (t[0], t[1], t[2], t[3])

    def send(self, sample: Any) -> None:
        self.bus.send(self.enc.encode(sample))
        self.sent += 1

    def sensors(self, k: int, *, imu: bool = True, faults: AmplifierFault | None = None) -> None:
        if imu:
            self.send(ImuSample(0.5 * math.sin(2 * math.pi * 1.5 * k * DT), 0.01, -0.02))
        self.send(TravelSample(self.travel(k)))
        if k % 10 == 0:
            self.send(AmplifierStatus((2.0,) * 4, faults or AmplifierFault.NONE))

    async def next_command(self, timeout: float = 5.0) -> DamperCommand:
        while True:
            msg = await asyncio.wait_for(self.frames.get(), timeout)
            sample = self.rx.receive(msg, 0.0)
            assert sample is not None, f"rejected {self.rx.last_rejection}"
            if isinstance(sample, ControllerStatus):
                self.statuses.append(sample)
            elif isinstance(sample, BusHealth):
                self.bus_health.append(sample)
            elif isinstance(sample, DamperCommand):
                self.commands.append(sample)
                self.command_times.append(msg.timestamp)
                return sample

    async def step(self, k: int, **kw: Any) -> DamperCommand:
        """One lockstep cycle: sensors, SYNC(k), the command answering it."""
        self.sensors(k, **kw)
        self.send(SyncFrame(k % 256))
        cmd = await self.next_command()
        assert sync_echo_matches(cmd, k), (cmd, k)
        return cmd

    def close(self) -> None:
        self.notifier.stop()
        self.bus.shutdown()


@asynccontextmanager
async def running(
    cfg: Config, feeder_cls: type[Feeder] | None = None, **daemon_kw: Any
) -> AsyncIterator[tuple[Daemon, Feeder, Callable[[], Any]]]:
    daemon = Daemon(cfg, **daemon_kw)
    stop = asyncio.Event()
    ready = asyncio.Event()
    task = asyncio.create_task(daemon.run(stop, ready=ready.set))
    await asyncio.wait_for(ready.wait(), 10)
    feeder = (feeder_cls or Feeder)(cfg.bus.channel)
    result: list[RunSummary] = []

    async def finish() -> RunSummary:
        stop.set()
        result.append(await task)
        return result[0]

    try:
        yield daemon, feeder, finish
    finally:
        if not result:
            stop.set()
            await task
        feeder.close()


def run(coro: Any) -> Any:
    return asyncio.run(asyncio.wait_for(coro, 60))


def test_lockstep_cycles_emit_one_checked_command_per_sync(cfg: Config) -> None:
    n = 300  # past the SYNC counter's wrap at 256

    async def main() -> None:
        async with running(cfg) as (daemon, feeder, finish):
            modes = [(await feeder.step(k)).mode for k in range(n)]
            summary = await finish()
            # On stop the ramp to the failsafe current (test_daemon_stop.py), the failsafe
            # command last, then nothing more.
            stop_cmds = [await feeder.next_command()]
            with contextlib.suppress(TimeoutError):
                while True:
                    stop_cmds.append(await feeder.next_command(timeout=0.2))
            assert all(c.mode == ControllerMode.FAILSAFE for c in stop_cmds)
            assert all(c.sync_cycle is None for c in stop_cmds)
        assert summary.cycles == n
        # Every frame passed the feeder's CRC and counter checks (one encoder, +1 each).
        assert feeder.rx.stats.rejected == 0
        assert len(feeder.commands) == n + len(stop_cmds)
        assert modes[0] == ControllerMode.WAIT_SENSORS
        assert modes[-1] == ControllerMode.ACTIVE
        # valid_after=3 good frames of IMU, TRAVEL and (every 10th step) AMPLIFIER_STATUS, the
        # third at step 20, then recover_cycles (10) valid cycles in a row.
        first_active = modes.index(ControllerMode.ACTIVE)
        m = cfg.safety.recover_cycles
        assert 20 + m - 1 <= first_active <= 22 + m
        # CONTROLLER_STATUS at its DBC period (50 ms = 50 cycles), heartbeat +1 each.
        assert [s.heartbeat for s in feeder.statuses] == list(range(len(feeder.statuses)))
        assert len(feeder.statuses) == math.ceil(n / 50)
        # Before ACTIVE every corner is commanded the failsafe current.
        fs = duty_for_current(2.0, cfg.amplifier.corners["fl"], cfg.amplifier.max_current)
        assert feeder.commands[0].duty == pytest.approx((fs,) * 4, abs=1e-3)
        # BUS_HEALTH at its DBC period (100 ms): a clean bus, nothing lost or rejected.
        assert feeder.bus_health == [BusHealth(BusAlarm.NONE, 0, 0, 0, 0)] * math.ceil(n / 100)
        assert stop_cmds[-1].duty == pytest.approx((fs,) * 4, abs=1e-3)
        assert summary.frames_sent == n + len(feeder.statuses) + len(feeder.bus_health) + len(
            stop_cmds
        )
        assert summary.frames_received == feeder.sent
        assert summary.frames_rejected == 0
        # The lockstep clock unwrapped the 8-bit SYNC cycle: no stale gap at the wrap.
        assert daemon.now() == pytest.approx((n - 1) * DT)
        assert modes[first_active:] == [ControllerMode.ACTIVE] * (n - first_active)

    run(main())


def test_lockstep_is_deterministic(cfg: Config, tmp_path: Path) -> None:
    async def once(c: Config) -> list[tuple[float, ...]]:
        async with running(c) as (_, feeder, _finish):
            return [(await feeder.step(k)).duty for k in range(80)]

    first = run(once(cfg))
    second = run(once(make_cfg(cfg, tmp_path / "b")))
    assert first == second
    assert len(set(first[30:])) > 5  # the controller really acts on the inputs


def test_lost_imu_means_failsafe_after_the_timeout_then_recovery(cfg: Config) -> None:
    """The IMU stops at step 40: held 5 periods (control pauses, currents ramp to failsafe),
    lost after timeout_periods (10): FAILSAFE; back after valid_after good frames and then
    recover_cycles valid cycles in a row."""
    timeout, m = cfg.safety.timeout_periods, cfg.safety.recover_cycles

    async def main() -> None:
        async with running(cfg) as (daemon, feeder, finish):
            for k in range(60):
                assert (await feeder.step(k)).mode in (
                    ControllerMode.WAIT_SENSORS,
                    ControllerMode.ACTIVE,
                )
            assert daemon.health.mode == ControllerMode.ACTIVE
            modes = [(await feeder.step(k, imu=False)).mode for k in range(60, 100)]
            # the last IMU frame came with step 59: lost once it is > 10 periods old
            first_fs = modes.index(ControllerMode.FAILSAFE)
            assert timeout - 1 <= first_fs <= timeout + 1, modes
            assert modes[first_fs:] == [ControllerMode.FAILSAFE] * (40 - first_fs)
            cmd = feeder.commands[-1]
            fs = duty_for_current(2.0, cfg.amplifier.corners["fl"], cfg.amplifier.max_current)
            assert cmd.duty == pytest.approx((fs,) * 4, abs=1e-3)
            back = [(await feeder.step(k)).mode for k in range(100, 130)]
            first_active = back.index(ControllerMode.ACTIVE)
            assert cfg.safety.valid_after - 1 + m - 1 <= first_active <= cfg.safety.valid_after + m
            assert back[first_active:] == [ControllerMode.ACTIVE] * (30 - first_active)
            summary = await finish()
        events = list(read_events(summary.log_files[0]))
        mode_events = [(e["old"], e["new"]) for e in events if e["kind"] == "mode"]
        assert mode_events == [
            ("INIT", "WAIT_SENSORS"),
            ("WAIT_SENSORS", "ACTIVE"),
            ("ACTIVE", "FAILSAFE"),
            ("FAILSAFE", "ACTIVE"),
        ]
        failsafe = next(e for e in events if e.get("new") == "FAILSAFE")
        assert failsafe["reason"].startswith("IMU lost: not valid for 1")
        assert failsafe["reason"].endswith("ms (stale: no frame arrived)")

    run(main())


def test_one_stuck_travel_sensor_degrades_only_that_corner(cfg: Config) -> None:
    async def main() -> None:
        async with running(cfg) as (daemon, feeder, finish):
            for k in range(40):
                await feeder.step(k)
            feeder.frozen[2] = feeder.travel(39)[2]  # rl sticks at its last value
            modes = [(await feeder.step(k)).mode for k in range(40, 130)]
            assert modes[-1] == ControllerMode.DEGRADED
            assert daemon.health.corner_failsafe == [False, False, True, False]
            cmd = feeder.commands[-1]
            fs = duty_for_current(2.0, cfg.amplifier.corners["rl"], cfg.amplifier.max_current)
            assert cmd.duty[2] == pytest.approx(fs, abs=1e-3)
            # ...and the published status (cycle 150, read while waiting for 151) says which.
            for k in range(130, 152):
                await feeder.step(k)
            assert feeder.statuses[-1].degraded == (False, False, True, False)
            assert feeder.statuses[-1].mode == ControllerMode.DEGRADED
            del feeder.frozen[2]
            modes = [(await feeder.step(k)).mode for k in range(152, 180)]
            assert modes[-1] == ControllerMode.ACTIVE
            summary = await finish()
        cycles = list(read_cycles(summary.log_files[0]))
        degraded = [c for c in cycles if c["mode"] == "DEGRADED"]
        assert degraded and all(c["failsafe"] == [False, False, True, False] for c in degraded)
        # rl ramps to its failsafe current (no step), then holds it
        ramp = cfg.safety.current_ramp_rate * DT
        rl = [cycles[degraded[0]["cycle"] - 1]["current"][2]] + [c["current"][2] for c in degraded]
        assert max(abs(a - b) for a, b in itertools.pairwise(rl)) <= ramp + 1e-9
        n_ramp = math.ceil(cfg.amplifier.max_current / ramp)
        assert all(c["current"][2] == 2.0 for c in degraded[n_ramp:])
        corner_events = [e for e in read_events(summary.log_files[0]) if e["kind"] == "corner"]
        assert [e["corner"] for e in corner_events] == ["rl", "rl"]

    run(main())


def test_amplifier_fault_bits_mean_failsafe(cfg: Config) -> None:
    async def main() -> None:
        async with running(cfg) as (daemon, feeder, _):
            for k in range(40):
                await feeder.step(k)
            await feeder.step(40, faults=AmplifierFault.OPEN_COIL)
            assert daemon.health.mode == ControllerMode.FAILSAFE
            assert "open_coil" in daemon.health.reason

    run(main())


def test_cycle_records_hold_the_controller_state(cfg: Config) -> None:
    async def main() -> RunSummary:
        async with running(cfg) as (_, feeder, finish):
            for k in range(60):
                await feeder.step(k)
            return await finish()

    summary = run(main())
    [path] = summary.log_files
    cycles = list(read_cycles(path))
    assert [c["cycle"] for c in cycles] == list(range(60))
    active = cycles[-1]
    for key in ("rattle_velocity", "tire_force", "alpha_f", "alpha_s", "alpha", "force_demand"):
        assert len(active[key]) == 4
    assert len(active["current"]) == len(active["duty"]) == 4
    assert active["mode"] == "ACTIVE" and active["sync_cycle"] == 59
    assert active["t"] == pytest.approx(59 * DT)
    # every record is what the channel's schema (made from CycleRecord) says
    written = [{k: v for k, v in c.items() if k != "log_time_ns"} for c in cycles]  # reader's
    assert set(written[-1]) == set(CYCLE_SCHEMA["properties"])
    for c in written:
        _conforms(c, CYCLE_SCHEMA)
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        summary_mcap = make_reader(fh).get_summary()
    assert summary_mcap is not None
    [schema] = [s for s in summary_mcap.schemas.values() if s.name == "semiactive.ControlCycle"]
    # format 2: the channel's schema is ControlCycle's FileDescriptorSet (issue 15)
    from google.protobuf import descriptor_pb2

    from semiactive.recording.schemas import ControlCycle

    assert schema.encoding == "protobuf"
    files = descriptor_pb2.FileDescriptorSet.FromString(schema.data).file
    [cc] = [m for f in files for m in f.message_type if m.name == "ControlCycle"]
    assert [f.name for f in cc.field] == list(ControlCycle.DESCRIPTOR.fields_by_name)
    frames = list(read_frames(path))
    assert sum(f.direction == "tx" for f in frames) == summary.frames_sent
    assert sum(f.direction == "rx" for f in frames) == summary.frames_received


def test_a_remote_frame_is_logged_as_one(cfg: Config) -> None:
    """Issue 14.15: an RTR frame on the bus reached /can/rx as a 0-byte data frame."""

    async def main() -> RunSummary:
        async with running(cfg) as (_, feeder, finish):
            await feeder.step(0)
            feeder.bus.send(
                can.Message(arbitration_id=0x7AB, is_extended_id=False, is_remote_frame=True, dlc=6)
            )
            for k in range(1, 5):
                await feeder.step(k)
            return await finish()

    summary = run(main())
    [path] = summary.log_files
    [rtr] = [f for f in read_frames(path, directions=["rx"]) if f.arbitration_id == 0x7AB]
    assert rtr.is_remote and rtr.dlc == 6 and rtr.data == b"" and not rtr.is_extended


def test_status_records_carry_the_counters_at_the_status_period(cfg: Config) -> None:
    """/status (issue 15): the daemon's counters, one record per CONTROLLER_STATUS frame."""
    from semiactive.recording import read_status

    async def main() -> tuple[RunSummary, int]:
        async with running(cfg) as (daemon, feeder, finish):
            for k in range(250):
                await feeder.step(k)
            period = daemon.status_period_cycles
            return await finish(), period

    summary, period = run(main())
    [path] = summary.log_files
    statuses = list(read_status(path))
    # one per status period, and the final counters written at shutdown (what hil.logread
    # takes as the run's counts)
    *periodic, final = statuses
    assert len(periodic) == len(range(0, 250, period)) >= 2
    assert [s["cycles"] for s in periodic] == list(range(0, 250, period))
    assert final["cycles"] == summary.cycles
    assert final["frames_received"] == summary.frames_received
    assert final["frames_rejected"] == summary.frames_rejected
    received = [s["frames_received"] for s in statuses]
    assert received == sorted(received) and received[-1] > 0
    assert periodic[-1]["mode"] == "ACTIVE" and final["rejections"] == {}
    assert final["frames_sent"] > 0 and final["log_records"] > 0


_JSON_TYPES = {
    "integer": int,
    "number": (int, float),
    "string": str,
    "boolean": bool,
    "array": list,
    "null": type(None),
}


def _conforms(value: Any, schema: dict[str, Any], where: str = "record") -> None:
    """A small JSON-schema check (type, properties, required, items, min/maxItems)."""
    kinds = schema["type"] if isinstance(schema["type"], list) else [schema["type"]]
    ok = any(
        isinstance(value, _JSON_TYPES[k]) and not (k in ("integer", "number") and value is True)
        for k in kinds
        if k != "object"
    ) or ("object" in kinds and isinstance(value, dict))
    assert ok, f"{where}: {value!r} is not {kinds}"
    if isinstance(value, dict):
        missing = set(schema.get("required", ())) - set(value)
        assert not missing, f"{where}: missing {sorted(missing)}"
        unknown = set(value) - set(schema.get("properties", {}))
        assert not unknown, f"{where}: keys not in the schema {sorted(unknown)}"
        for k, v in value.items():
            _conforms(v, schema["properties"][k], f"{where}.{k}")
    if isinstance(value, list):
        assert schema["minItems"] <= len(value) <= schema["maxItems"], where
        for i, v in enumerate(value):
            _conforms(v, schema["items"], f"{where}[{i}]")


def test_the_schema_checker_sees_a_bad_record() -> None:
    good = {"cycle": 1, "failsafe": [True, False, False, True]}
    schema = {
        "type": "object",
        "properties": {k: CYCLE_SCHEMA["properties"][k] for k in good},
        "required": list(good),
    }
    _conforms(good, schema)
    for bad in ({"cycle": 1.5, "failsafe": good["failsafe"]}, {"cycle": 1, "failsafe": [True]}):
        with pytest.raises(AssertionError):
            _conforms(bad, schema)


def write_map(path: Path) -> None:
    """A valid calibration file (the built-in map written out)."""
    from semiactive.damper_file import load_damper_map, save_damper_map

    dmap = load_damper_map("builtin:default")
    save_damper_map(dmap, path, provenance={"tool": "test"}, fit_quality={})


def test_reload_keeps_the_old_map_when_the_new_file_is_bad(cfg: Config, tmp_path: Path) -> None:
    good = tmp_path / "map.yaml"
    write_map(good)
    c = cfg.model_copy(update={"vehicle": cfg.vehicle.model_copy(update={"damper_map": str(good)})})

    async def main() -> None:
        async with running(c) as (daemon, feeder, finish):
            for k in range(30):
                await feeder.step(k)
            before = daemon.controller.damper_map
            good.write_text("format: nonsense\n")
            assert not await daemon.reload_calibration()
            assert daemon.controller.damper_map is before
            for k in range(30, 35):
                await feeder.step(k)  # still cycling on the old map
            write_map(good)
            assert await daemon.reload_calibration()
            assert daemon.controller.damper_map is not before
            summary = await finish()
        assert (summary.reloads, summary.reloads_refused) == (1, 1)
        reloads = [e for e in read_events(summary.log_files[0]) if e["kind"] == "reload"]
        assert [e["ok"] for e in reloads] == [False, True]
        assert "refused" in reloads[0]["message"] and "format" in reloads[0]["message"]

    run(main())


def test_timer_mode_runs_at_most_the_configured_rate(cfg: Config, tmp_path: Path) -> None:
    c = make_cfg(cfg, tmp_path, trigger="timer", rate_hz=500.0)

    async def main() -> None:
        loop = asyncio.get_running_loop()
        started = time.monotonic()
        async with running(c) as (_daemon, feeder, finish):
            t0 = loop.time()
            k = 0
            while loop.time() - t0 < 0.4:
                feeder.sensors(k)
                k += 1
                await asyncio.sleep(DT)
            summary = await finish()
        elapsed = time.monotonic() - started  # covers the daemon's whole run
        assert summary.tick_source in ("timerfd", "call_at")
        # The tick source never replays missed deadlines: every deadline that passed is either
        # one cycle or one missed deadline, never more.
        assert summary.cycles + summary.missed_deadlines <= elapsed * 500 + 1
        assert summary.cycles >= 20  # it did run (lenient on a loaded machine)
        assert summary.lateness["samples"] == summary.cycles
        tx = [f for f in read_frames(summary.log_files[0], directions=["tx"])]
        assert len(tx) == summary.frames_sent

    run(main())


def test_imu_trigger_runs_one_cycle_per_imu_frame_and_a_backup_without(
    cfg: Config, tmp_path: Path
) -> None:
    c = make_cfg(cfg, tmp_path, trigger="imu")

    async def main() -> None:
        async with running(c) as (daemon, feeder, finish):
            s = daemon.summary
            for k in range(40):
                feeder.sensors(k)
                # One cycle per IMU frame; backup cycles only if this machine stalled >10 ms.
                while s.cycles - s.backup_cycles < k + 1:
                    cmd = await feeder.next_command()
                    assert cmd.sync_cycle is None
                assert s.cycles - s.backup_cycles == k + 1
            # Reaching ACTIVE takes recover_cycles valid cycles in a row, judged on the wall
            # clock: a loaded machine may need more frames than the 40 above, so feed on until
            # it is ACTIVE (the FAILSAFE below is only reachable from a controlling mode).
            k = 40
            while daemon.health.mode != ControllerMode.ACTIVE:
                assert k < 5000, f"never ACTIVE: {daemon.health.mode.name} ({daemon.health.reason})"
                feeder.sensors(k)
                await feeder.next_command()
                k += 1
            # The IMU goes quiet: the backup timer still runs cycles, which go FAILSAFE.
            backups = daemon.summary.backup_cycles
            while daemon.summary.backup_cycles < backups + 3:
                await feeder.next_command()
            assert daemon.health.mode == ControllerMode.FAILSAFE
            assert "IMU" in daemon.health.reason
            summary = await finish()
        assert summary.tick_source == "imu" and summary.backup_cycles > 0

    run(main())


class _FlakyBus:
    """A virtual bus that starts failing its sends like an interface that went down."""

    def __init__(self, real: Any, fail_after: int) -> None:
        self._real = real
        self._left = fail_after

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._left -= 1
        if self._left < 0:
            raise can.CanOperationError("Failed to transmit: Network is down", errno.ENETDOWN)
        self._real.send(msg, timeout)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._real, name)


def test_a_failed_bus_is_reopened_and_cycles_go_on(cfg: Config, tmp_path: Path) -> None:
    c = make_cfg(cfg, tmp_path, trigger="timer", rate_hz=200.0)
    opened: list[int] = []

    def factory(bus_cfg: Any) -> Any:
        opened.append(1)
        real = can.Bus(bus_cfg.channel, interface="virtual")
        return _FlakyBus(real, fail_after=20) if len(opened) == 1 else real

    async def main() -> RunSummary:
        async with running(c, bus_factory=factory) as (daemon, _feeder, finish):
            for _ in range(200):
                if daemon.summary.bus_reopens:
                    break
                await asyncio.sleep(0.02)
            cycles_at_reopen = daemon.summary.cycles
            await asyncio.sleep(0.1)
            summary = await finish()
        assert summary.cycles > cycles_at_reopen
        return summary

    summary = run(main())
    assert len(opened) == 2 and summary.bus_failures == 1 and summary.bus_reopens == 1
    assert summary.frames_sent > 20  # sending resumed after the reopen
    bus_events = [e["message"] for e in read_events(summary.log_files[0]) if e["kind"] == "bus"]
    assert "Network is down" in bus_events[0] and "reopened" in bus_events[1]


def test_a_bus_that_cannot_be_opened_is_a_clear_error(cfg: Config, tmp_path: Path) -> None:
    # a known interface on a channel that does not exist (an unknown interface name is
    # refused when the Daemon is built: test_config_rules / test_bad_inputs)
    c = cfg.model_copy(
        update={"bus": cfg.bus.model_copy(update={"interface": "socketcan", "channel": "nosuch9"})}
    )

    async def main() -> None:
        await Daemon(c).run(asyncio.Event())

    with pytest.raises(UserError, match="cannot open CAN bus socketcan:nosuch9"):
        run(main())
    # an aborted start leaves no log (issue 25 item 12: it held nothing but its start)
    assert list((tmp_path / "logs").glob("*.mcap")) == []


def test_disk_full_stops_logging_but_not_control(cfg: Config) -> None:
    def disk_full(item: Any) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    async def main() -> RunSummary:
        async with running(cfg) as (daemon, feeder, finish):
            for k in range(20):
                await feeder.step(k)
            assert daemon.runlog is not None
            daemon.runlog._write = disk_full  # type: ignore[method-assign]
            for k in range(20, 60):
                await feeder.step(k)  # control goes on, every cycle still answers
            return await finish()

    summary = run(main())
    assert summary.cycles == 60
    assert summary.log_failed is not None and "No space left on device" in summary.log_failed
    assert summary.log_dropped > 0


class _BrokenController:
    def step(self, *args: Any) -> Any:
        raise ValueError("boom")

    def reset(self) -> None:
        pass


def test_a_failing_control_step_still_sends_the_failsafe_command(cfg: Config) -> None:
    async def main() -> RunSummary:
        async with running(cfg) as (daemon, feeder, finish):
            for k in range(30):
                await feeder.step(k)
            daemon.controller = _BrokenController()  # type: ignore[assignment]
            cmds = [await feeder.step(k) for k in range(30, 40)]
            fs = duty_for_current(2.0, cfg.amplifier.corners["fl"], cfg.amplifier.max_current)
            assert all(c.duty == pytest.approx((fs,) * 4, abs=1e-3) for c in cmds)
            return await finish()

    summary = run(main())
    assert summary.cycles == 40 and summary.cycle_errors == 10


def test_overload_message_only_when_the_rate_is_not_sustained() -> None:
    from semiactive.daemon.daemon import overload_message

    assert overload_message(1000, 5000, 0, 5.0, fifo=True) is None
    assert overload_message(1000, 4600, 400, 5.0, fifo=True) is None  # 8 %: jitter, not overload
    assert overload_message(1000, 0, 0, 5.0, fifo=False) is None
    text = overload_message(1000, 2000, 3000, 5.0, fifo=True)
    assert text is not None and text.startswith("cannot sustain 1000 Hz: 60 % of the deadlines")
    assert "SCHED_FIFO" in text
    other = overload_message(1000, 2000, 3000, 5.0, fifo=False)
    assert other is not None and "SCHED_FIFO" not in other


def test_status_records_count_rejected_frames_live_as_the_exit_summary_does(cfg: Config) -> None:
    """Issue 25 item 7: /status said ``frames_rejected: 0`` (filled only at exit) beside
    ``rejections {"IMU:crc": 1994}``. At every status record the counter is the sum of the
    rejections, and the last one agrees with the exit summary."""
    from semiactive.recording import read_status

    async def main() -> RunSummary:
        async with running(cfg) as (_daemon, feeder, finish):
            for k in range(120):
                if k % 3 == 0:  # an IMU frame with a damaged CRC byte
                    msg = feeder.enc.encode(ImuSample(0.1, 0.0, 0.0))
                    msg.data[0] ^= 0xFF
                    feeder.bus.send(msg)
                await feeder.step(k)
            return await finish()

    summary = run(main())
    [path] = summary.log_files
    statuses = list(read_status(path))
    assert len(statuses) >= 2
    for s in statuses:
        assert s["frames_rejected"] == sum(s["rejections"].values()), s
    assert statuses[-1]["frames_rejected"] > 0
    assert summary.frames_rejected == sum(summary.rejections.values())
    assert summary.frames_rejected >= statuses[-1]["frames_rejected"]
