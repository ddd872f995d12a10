"""Bus monitoring (issue 14.12-14.14 detection): second senders, spoofers, implausible IMU,
the bus alarm's failsafe, and the SocketCAN drop counter's ancillary-data parsing.

No bus here except python-can's ``virtual`` one; the real SocketCAN receive path runs in the
vcan tier (tests/hil/test_hil_vcan.py).
"""

from __future__ import annotations

import asyncio
import socket
import struct
from pathlib import Path
from typing import Any

import can
import pytest
from can.interfaces.socketcan import constants as sc
from can.interfaces.socketcan.socketcan import build_can_frame
from test_daemon_run import Feeder, make_cfg, run, running

from semiactive.config import Config, load_config
from semiactive.daemon import bus as busmod
from semiactive.daemon.busmon import (
    ALARM_HOLD_S,
    PATTERN_REPEATS,
    BusMonitor,
    HeavePlausibility,
)
from semiactive.daemon.health import OK, HealthInputs, HealthMonitor
from semiactive.damper_file import default_damper_map
from semiactive.firmware_interface.codec import FrameEncoder, FrameReceiver, load_database
from semiactive.firmware_interface.frames import (
    BusAlarm,
    BusHealth,
    ControllerMode,
    ControllerStatus,
    DamperCommand,
    ImuSample,
    TravelSample,
)
from semiactive.recording import read_events

ROOT = Path(__file__).resolve().parents[2]
DB = load_database()
DT = 1e-3


@pytest.fixture(scope="module")
def sts() -> Config:
    return load_config(ROOT / "config" / "sts.yaml")


@pytest.fixture
def cfg(sts: Config, tmp_path: Path) -> Config:
    return make_cfg(sts, tmp_path)


def monitor(cfg: Config, **kw: Any) -> tuple[BusMonitor, FrameReceiver]:
    mon = BusMonitor(DB, cfg, default_damper_map(), **kw)
    return mon, FrameReceiver(DB, cfg.safety)


def feed(mon: BusMonitor, rx: FrameReceiver, msg: can.Message, now: float) -> Any:
    """The monitor's first piece of evidence for this frame, None if none."""
    sample = rx.receive(msg, now)
    found = mon.frame(msg, now, sample, rx.last_rejection, rx.last_missed > 0)
    return found[0] if found else None


# ---- health: the one entry for the bus alarm ------------------------------------------------


def test_a_bus_alarm_means_failsafe_and_names_the_reason(sts: Config) -> None:
    # the mode logic alone: recovery after one valid cycle, currents change over at once
    safety = sts.safety.model_copy(update={"recover_cycles": 1, "current_ramp_rate": 1e9})
    h = HealthMonitor(safety, wait_grace_cycles=1)
    h.start()
    h.update(HealthInputs(OK, (OK,) * 4, OK))
    assert h.mode == ControllerMode.ACTIVE
    [t] = h.update(HealthInputs(OK, (OK,) * 4, OK, bus_alarm="another node sends X"))
    assert t.new == ControllerMode.FAILSAFE and t.reason == "bus alarm: another node sends X"
    assert h.currents([0.1] * 4) == [safety.failsafe_current] * 4


# ---- item 13: frames on the controller's own IDs --------------------------------------------


def test_a_frame_on_an_own_id_from_another_node_raises_the_alarm(cfg: Config) -> None:
    mon, rx = monitor(cfg)
    forged = can.Message(
        arbitration_id=0x020, data=bytes.fromhex("AA50E8A38F3EFA00"), is_extended_id=False
    )
    ev = feed(mon, rx, forged, 1.0)
    assert ev is not None and ev.kind is BusAlarm.FOREIGN_SENDER and ev.message == "DAMPER_COMMAND"
    assert "another node sends DAMPER_COMMAND (0x020)" in mon.alarm(1.0)
    assert mon.foreign_frames == 1 and mon.alarms == 1
    assert mon.alarm_kind(1.0 + ALARM_HOLD_S / 2) is BusAlarm.FOREIGN_SENDER
    assert mon.alarm(1.0 + ALARM_HOLD_S + 1e-6) == ""  # held, then clear by itself
    status = FrameEncoder(DB).encode(ControllerStatus(ControllerMode.ACTIVE, (0,) * 4, 0, 1))
    assert feed(mon, rx, status, 5.0) is not None and mon.foreign_frames == 2


def test_own_echoes_are_not_a_second_sender(cfg: Config) -> None:
    # what python-can's virtual bus (and DropCountingSocketcanBus) mark as our own frame
    mon, rx = monitor(cfg)
    echo = FrameEncoder(DB).encode(DamperCommand((0.5,) * 4))
    echo.is_rx = False
    assert feed(mon, rx, echo, 1.0) is None and mon.alarm(1.0) == "" and mon.foreign_frames == 0


def test_the_virtual_bus_never_returns_a_senders_own_frames() -> None:
    # the in-process HIL harness relies on it: the daemon's commands never come back to it
    a = can.Bus("busmon-loop", interface="virtual")
    b = can.Bus("busmon-loop", interface="virtual")
    try:
        a.send(can.Message(arbitration_id=0x020, data=b"\x00" * 8, is_extended_id=False))
        assert a.recv(0.05) is None
        got = b.recv(1.0)
        assert got is not None and got.is_rx
    finally:
        a.shutdown()
        b.shutdown()


# ---- item 14: two senders, by counter pattern and by rate -----------------------------------


def imu_stream(enc: FrameEncoder, heave: float = 0.1) -> can.Message:
    return enc.encode(ImuSample(heave, 0.0, 0.0))


def test_a_spoofer_one_counter_ahead_is_found_by_its_counter_pattern(cfg: Config) -> None:
    # issue 14.14's attack: per period one forged IMU frame with the next counter and a good
    # CRC, sent before the real one, which the receiver then rejects as counter_repeat
    mon, rx = monitor(cfg, frame_timestamps=False)
    real = FrameEncoder(DB)
    found = []
    for k in range(50):
        c = real.counter(ImuSample)
        forged = FrameEncoder(DB, first_counter=c)
        now = k * DT
        if k >= 10:
            found.append(feed(mon, rx, imu_stream(forged, 30.0), now))
        feed(mon, rx, imu_stream(real), now)
    hits = [e for e in found if e is not None]
    assert hits and hits[0].kind is BusAlarm.TWO_SENDERS
    assert "counter repeats between good frames" in hits[0].text
    # found after PATTERN_REPEATS periods of the attack, not later
    assert found.index(hits[0]) <= PATTERN_REPEATS + 1
    assert mon.alarm(49 * DT).startswith("two senders of IMU")


def test_a_single_sender_with_loss_or_a_frozen_counter_is_not_two_senders(cfg: Config) -> None:
    mon, rx = monitor(cfg, frame_timestamps=False)
    enc = FrameEncoder(DB)
    k = 0
    for period in range(3000):
        msg = imu_stream(enc)
        if period % 7 in (1, 2, 3) or period % 101 == 0:
            continue  # lost: counter gaps and jumps
        if 1000 <= period < 1030:  # frozen counter: runs of repeats
            data = bytearray(msg.data)
            msg = can.Message(
                arbitration_id=msg.arbitration_id, data=bytes(data), is_extended_id=False
            )
        assert feed(mon, rx, msg, period * DT) is None, period
        k += 1
    assert mon.alarm(3.0) == "" and rx.stats.missed > 0


def test_frames_at_twice_their_cycle_rate_are_two_senders(cfg: Config) -> None:
    # two senders each with its own consistent counter: bad CRC for neither, the rate tells
    mon, rx = monitor(cfg, frame_timestamps=False)
    enc = FrameEncoder(DB)
    found = None
    for k in range(2000):
        for _ in range(2):
            ev = feed(mon, rx, enc.encode(TravelSample((0.0,) * 4)), k * DT)
            found = found or ev
    assert (
        found is not None and found.kind is BusAlarm.TWO_SENDERS and "frames within" in found.text
    )


def test_a_late_sender_catching_up_is_not_two_senders(cfg: Config) -> None:
    # the frames due in 1.0..1.4 s all go out in one burst at 1.4 s (the real-time HIL node
    # catches up like that): a window starting just before 1.4 s holds 1.4x the cycle rate
    mon, rx = monitor(cfg, frame_timestamps=True)
    enc = FrameEncoder(DB)
    for k in range(3000):
        stamp = 1.4 if 1000 <= k < 1400 else k * DT
        msg = enc.encode(TravelSample((0.0,) * 4), timestamp=stamp)
        assert feed(mon, rx, msg, 0.0) is None, k  # frame timestamps, not the daemon's clock
    # then a second sender doubling the rate is found
    for k in range(3000, 3600):
        for stamp in (k * DT, k * DT + DT / 2):
            found = feed(mon, rx, enc.encode(TravelSample((0.0,) * 4), timestamp=stamp), 0.0)
            if found is not None:
                assert found.kind is BusAlarm.TWO_SENDERS
                return
    raise AssertionError("twice the rate was not found")


# ---- item 14: heave plausibility ------------------------------------------------------------


def test_heave_bound_follows_the_damper_map_and_the_springs(sts: Config) -> None:
    dmap = default_damper_map()
    hp = HeavePlausibility(sts.vehicle, dmap, DT)
    assert hp.bound() is None  # no travel yet
    for _ in range(hp.span + 1):
        hp.travel((0.01, 0.01, 0.01, 0.01))
    mass = sum(c.sprung_mass for c in sts.vehicle.corner_list())
    k = sts.vehicle.corner("fl").spring_stiffness
    assert hp.spring_accel() == pytest.approx(-4 * k * 0.01 / mass)
    f_slow = max(abs(dmap.force(v, i)) for v in (0.1, -0.1) for i in dmap.current_grid)
    assert hp.bound() == pytest.approx(
        hp.FORCE_FACTOR * 4 * f_slow / mass + hp.ACCEL_MARGIN, rel=1e-6
    )
    # the envelope grows with the velocity and goes on past the map's last velocity
    assert hp.damper_force_bound(3.0) > hp.damper_force_bound(1.5) >= hp.damper_force_bound(0.5)
    for _ in range(hp.span + 1):
        hp.travel((-0.078, 0.0, 0.0, 0.0))  # within STOP_MARGIN of the jounce bumper
    assert hp.bound() is None


def test_a_spoofed_heave_acceleration_is_implausible_a_real_one_is_not(sts: Config) -> None:
    hp = HeavePlausibility(sts.vehicle, default_damper_map(), DT)
    for _ in range(hp.span + 1):
        hp.travel((0.0,) * 4)
    assert all(hp.imu(1.5) is None for _ in range(100))  # inside the bound
    texts = [hp.imu(49.0) for _ in range(hp.IMPLAUSIBLE_FRAMES)]
    assert texts[:-1] == [None] * (hp.IMPLAUSIBLE_FRAMES - 1)
    assert texts[-1] is not None and "49.00 m/s^2 does not fit the suspension" in texts[-1]
    assert hp.residual_ratio_max > 1.0
    assert hp.imu(0.0) is None  # one good frame resets the run


# ---- the daemon: alarm -> FAILSAFE, events, summary, BUS_HEALTH -----------------------------


def test_daemon_goes_failsafe_on_a_second_sender_and_reports_it(cfg: Config) -> None:
    async def main() -> tuple[Any, Feeder, list[ControllerMode]]:
        async with running(cfg) as (_daemon, feeder, finish):
            modes = [(await feeder.step(k)).mode for k in range(60)]
            intruder = can.Bus(cfg.bus.channel, interface="virtual")
            intruder.send(
                can.Message(
                    arbitration_id=0x020,
                    data=bytes.fromhex("AA50E8A38F3EFA00"),
                    is_extended_id=False,
                )
            )
            intruder.shutdown()
            await asyncio.sleep(0.05)  # the notifier delivers it before the next SYNC
            stray = await asyncio.wait_for(feeder.frames.get(), 5)  # the feeder hears it too
            assert stray.arbitration_id == 0x020
            modes += [(await feeder.step(k)).mode for k in range(60, 250)]
            summary = await finish()
        return summary, feeder, modes

    summary, feeder, modes = run(main())
    assert modes[59] == ControllerMode.ACTIVE
    assert set(modes[61:250]) == {ControllerMode.FAILSAFE}  # held for ALARM_HOLD_S = 1000 cycles
    assert summary.foreign_frames == 1 and summary.bus_alarms == 1
    assert summary.bus_evidence == {"foreign_sender DAMPER_COMMAND": 1}
    assert "bus alarms 1 (foreign_sender DAMPER_COMMAND 1) (foreign frames 1)" in summary.describe()
    health = [h for h in feeder.bus_health if h.alarm is not BusAlarm.NONE]
    assert health and health[0] == BusHealth(BusAlarm.FOREIGN_SENDER, 1, 0, 0, 0)
    events = list(read_events(summary.log_files[0]))
    alarms = [e for e in events if e["kind"] == "bus_alarm"]
    assert alarms and "another node sends DAMPER_COMMAND" in alarms[0]["message"]
    modes_ev = [e for e in events if e["kind"] == "mode" and e.get("new") == "FAILSAFE"]
    assert modes_ev and "bus alarm" in modes_ev[0]["reason"]


def test_exit_summary_counts_rejections_by_reason_and_counter_gaps(cfg: Config) -> None:
    async def main() -> Any:
        async with running(cfg) as (_daemon, feeder, finish):
            for k in range(40):
                if k in (20, 21):  # two IMU frames lost on the way: one counter step of 3
                    feeder.enc.encode(ImuSample(0.0, 0.0, 0.0))
                    await feeder.step(k, imu=False)
                else:
                    await feeder.step(k)
            feeder.bus.send(can.Message(arbitration_id=0x7E0, data=b"\x01", is_extended_id=False))
            await feeder.step(40)
            return await finish()

    summary = run(main())
    assert summary.frames_missed["IMU"] == 2 and summary.frames_missed["TRAVEL"] == 0
    assert summary.frames_missed["SYNC"] == 0
    assert summary.rejections == {"<unknown>:unknown_id": 1}
    text = summary.describe()
    assert "rejected=1 (<unknown>:unknown_id 1)" in text
    assert "2 missed by counter gaps (IMU 2)" in text


# ---- item 12: the SocketCAN receive path's ancillary data -----------------------------------


def _timestamp(sec: int, nsec: int) -> tuple[int, int, bytes]:
    return (socket.SOL_SOCKET, sc.SO_TIMESTAMPNS, struct.pack("@ll", sec, nsec))


def _drops(n: int) -> tuple[int, int, bytes]:
    return (socket.SOL_SOCKET, busmod.SO_RXQ_OVFL, struct.pack("@I", n))


def test_ancillary_data_gives_timestamp_and_drop_count() -> None:
    assert busmod.parse_ancillary([_timestamp(12, 500_000_000)]) == (12.5, None)
    assert busmod.parse_ancillary([_timestamp(3, 0), _drops(17)]) == (3.0, 17)
    assert busmod.parse_ancillary([_drops(4), _timestamp(3, 0)]) == (3.0, 4)
    assert busmod.parse_ancillary([(socket.SOL_IP, 99, b"xx"), _timestamp(1, 0)]) == (1.0, None)
    with pytest.raises(can.CanOperationError, match="truncated SO_RXQ_OVFL"):
        busmod.parse_ancillary([(*_drops(1)[:2], b"\x01")])
    with pytest.raises(can.CanOperationError, match="truncated SO_TIMESTAMPNS"):
        busmod.parse_ancillary([(*_timestamp(1, 0)[:2], b"\x01\x02")])
    # python-can's own path has room for one control message only: both need more
    assert socket.CMSG_SPACE(16) + socket.CMSG_SPACE(4) <= busmod.ANCILLARY_BUFFER


def test_raw_frames_become_messages_with_is_rx_from_msg_confirm() -> None:
    sent = can.Message(arbitration_id=0x030, data=b"\x01\x02\x03", is_extended_id=False)
    frame = build_can_frame(sent)
    rx = busmod.message_from_frame(frame, 2.0, socket.MSG_DONTROUTE, "vcan0")
    assert rx.is_rx  # from another process on this host (cansend): received
    assert (rx.arbitration_id, bytes(rx.data), rx.dlc, rx.timestamp) == (
        0x30,
        b"\x01\x02\x03",
        3,
        2.0,
    )
    assert rx.channel == "vcan0" and not rx.is_extended_id and not rx.is_remote_frame
    own = busmod.message_from_frame(frame, 2.0, socket.MSG_DONTROUTE | socket.MSG_CONFIRM)
    assert not own.is_rx  # this socket's own frame (receive_own_messages)
    ext = busmod.message_from_frame(
        build_can_frame(can.Message(arbitration_id=0x1ABCDE, is_extended_id=True, data=b"")), 0, 0
    )
    assert ext.is_extended_id and ext.arbitration_id == 0x1ABCDE
    rtr = busmod.message_from_frame(
        build_can_frame(
            can.Message(arbitration_id=0x30, is_remote_frame=True, dlc=7, is_extended_id=False)
        ),
        0,
        0,
    )
    assert rtr.is_remote_frame and rtr.dlc == 7


def test_the_kernel_drop_counter_is_unwrapped() -> None:
    bus = object.__new__(busmod.DropCountingSocketcanBus)  # no AF_CAN on the host
    bus.rx_dropped, bus._drops_raw = 0, 0
    bus.note_drops(None)
    assert bus.rx_dropped == 0
    bus.note_drops(5)
    bus.note_drops(5)
    bus.note_drops(0xFFFFFFFE)
    bus.note_drops(3)  # wrapped: 5 more
    assert bus.rx_dropped == 0xFFFFFFFE + 5


def test_socketcan_opens_the_drop_counting_bus(
    monkeypatch: pytest.MonkeyPatch, sts: Config
) -> None:
    made: dict[str, Any] = {}

    class Fake(busmod.DropCountingSocketcanBus):
        def __init__(self, channel: str = "", **kwargs: Any) -> None:
            made.update(channel=channel, **kwargs)

    monkeypatch.setattr(busmod, "DropCountingSocketcanBus", Fake)
    bus_cfg = sts.bus.model_copy(
        update={"channel": "vcan7", "options": {"receive_own_messages": True}}
    )
    assert isinstance(busmod.open_bus(bus_cfg), Fake)
    assert made == {
        "channel": "vcan7",
        "bitrate": 1_000_000,
        "fd": False,
        "receive_own_messages": True,
    }


def test_own_frames_looped_back_are_neither_received_nor_a_second_sender(cfg: Config) -> None:
    # bus.options.receive_own_messages: python-can returns the daemon's own frames to it
    looped = cfg.model_copy(
        update={"bus": cfg.bus.model_copy(update={"options": {"receive_own_messages": True}})}
    )

    async def main() -> Any:
        async with running(looped) as (_daemon, feeder, finish):
            modes = [(await feeder.step(k)).mode for k in range(120)]
            return modes, await finish()

    modes, summary = run(main())
    assert modes[-1] == ControllerMode.ACTIVE and summary.bus_alarms == 0
    assert summary.own_echoes >= 120 and summary.foreign_frames == 0


def test_secoc_variants_share_the_checks_of_their_message(cfg: Config) -> None:
    # the CAN FD secured variants (docs/security.md) are the same messages on other IDs
    mon, _ = monitor(cfg)
    cmd = DB.secured_layout("DAMPER_COMMAND")
    imu = DB.secured_layout("IMU")
    assert mon.own_ids[cmd.frame_id] == cmd.name
    forged = can.Message(
        arbitration_id=cmd.frame_id, data=bytes(cmd.length), is_fd=True, is_extended_id=False
    )
    [ev] = mon.frame(forged, 0.0, None, None)
    assert ev.kind is BusAlarm.FOREIGN_SENDER and ev.message == cmd.name
    # secured IMU frames count for the IMU's rate check (one sender on each ID: twice the rate)
    found = []
    for k in range(1000):
        for fid in (imu.frame_id, imu.authentic_id):
            m = can.Message(arbitration_id=fid, data=b"", is_extended_id=False, timestamp=k * DT)
            found += mon.frame(m, k * DT, None, None)
    assert any(e.kind is BusAlarm.TWO_SENDERS and e.message == "IMU" for e in found)


def test_lost_sync_frames_are_counted_by_the_cycle_numbers_they_skip(cfg: Config) -> None:
    # issue 14.12: the flood cost SYNC frames too; SYNC has no counter but its cycle number
    async def main() -> Any:
        async with running(cfg) as (_daemon, feeder, finish):
            for k in range(30):
                if k in (10, 20, 21):
                    feeder.sensors(k)  # this period's SYNC is lost: no command answers it
                    continue
                await feeder.step(k)
            return await finish()

    summary = run(main())
    assert summary.frames_missed["SYNC"] == 3
    assert "3 missed by counter gaps (SYNC 3)" in summary.describe()


def test_sync_clock_counts_skipped_cycles_through_the_wrap() -> None:
    from semiactive.daemon.ratekeeper import SyncClock

    clock = SyncClock(DT)
    for cycle in (250, 251, 253, 2, 2, 3):  # 252 lost; 254, 255, 0, 1 lost; a repeat
        clock.advance(cycle)
    assert clock.missed == 5 and clock.periods == 250 + 1 + 2 + 5 + 1 + 1
