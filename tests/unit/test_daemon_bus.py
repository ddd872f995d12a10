"""Bus settings from config, the --bus override, the reopen back-off and fatal-error triage."""

from __future__ import annotations

import asyncio
import errno

import can
import pytest
from test_daemon_run import _FlakyBus

from semiactive.config import BusConfig
from semiactive.daemon.bus import Backoff, BusOpenError, is_fatal, open_bus, parse_bus_override
from semiactive.errors import UserError


def test_override_replaces_interface_and_channel_only() -> None:
    base = BusConfig(bitrate=500_000, options={"receive_own_messages": True})
    cfg = parse_bus_override("socketcan:vcan0", base)
    assert (cfg.interface, cfg.channel, cfg.bitrate) == ("socketcan", "vcan0", 500_000)
    assert cfg.options == {"receive_own_messages": True}


@pytest.mark.parametrize("text", ["can0", ":can0", "socketcan:", ""])
def test_override_needs_interface_and_channel(text: str) -> None:
    with pytest.raises(UserError, match="expected INTERFACE:CHANNEL"):
        parse_bus_override(text, BusConfig())


def test_open_bus_uses_the_config_and_names_a_failure() -> None:
    bus = open_bus(BusConfig(interface="virtual", channel="bus-test", options={"rx_queue_size": 5}))
    try:
        assert bus.channel_info.startswith("Virtual bus channel bus-test")
    finally:
        bus.shutdown()
    with pytest.raises(BusOpenError, match="cannot open CAN bus nope:can0"):
        open_bus(BusConfig(interface="nope", channel="can0"))


def test_backoff_doubles_to_the_cap_and_resets() -> None:
    b = Backoff(cap=1.0, first=0.1)
    assert [b.fail() for _ in range(6)] == pytest.approx([0.1, 0.2, 0.4, 0.8, 1.0, 1.0])
    b.reset()
    assert b.fail() == pytest.approx(0.1)


def test_only_a_vanished_interface_is_fatal() -> None:
    assert is_fatal(can.CanOperationError("Failed to transmit: Network is down", errno.ENETDOWN))
    assert is_fatal(OSError(errno.ENODEV, "No such device"))
    assert not is_fatal(can.CanOperationError("Transmit buffer full"))
    assert not is_fatal(can.CanOperationError("No buffer space", errno.ENOBUFS))


# ---- BusLink: the bus owned apart from the daemon (callbacks only) ------------------------


class _Counters:
    def __init__(self) -> None:
        self.frames_sent = self.send_failures = self.bus_failures = self.bus_reopens = 0


def test_bus_link_sends_receives_fails_and_reopens() -> None:
    from semiactive.daemon.bus import BusLink

    cfg = BusConfig(interface="virtual", channel="link-test", reopen_backoff_max=0.2)
    opened: list[int] = []

    def factory(c: BusConfig) -> can.BusABC:
        opened.append(1)
        real = can.Bus(c.channel, interface="virtual")
        return _FlakyBus(real, fail_after=2) if len(opened) == 1 else real  # type: ignore[return-value]

    async def main() -> tuple[list[can.Message], list[can.Message], list[tuple[str, str]]]:
        received: list[can.Message] = []
        sent: list[can.Message] = []
        events: list[tuple[str, str]] = []
        counters = _Counters()
        link = BusLink(
            cfg,
            factory=factory,
            on_frame=received.append,
            on_sent=sent.append,
            on_event=lambda kind, message, level: events.append((kind, message)),
            counters=counters,
        )
        stop = asyncio.Event()
        link.attach(asyncio.get_running_loop(), stop)
        peer = can.Bus("link-test", interface="virtual")
        try:
            link.open()
            peer.send(can.Message(arbitration_id=0x10, data=b"\x01", is_extended_id=False))
            for _ in range(100):
                if received:
                    break
                await asyncio.sleep(0.01)
            msg = can.Message(arbitration_id=0x20, data=b"\x02", is_extended_id=False)
            assert link.send(msg) and link.send(msg)
            assert not link.send(msg)  # ENETDOWN: fatal, the bus is torn down at once
            assert not link.is_open and counters.bus_failures == 1
            assert not link.send(msg)  # closed: not sent, not counted as a failure
            for _ in range(100):
                if counters.bus_reopens:
                    break
                await asyncio.sleep(0.01)
            assert link.is_open and link.send(msg)
        finally:
            stop.set()
            link.cancel_reopen()
            link.close()
            link.detach()
            peer.shutdown()
        assert (counters.frames_sent, counters.send_failures) == (3, 1)
        return received, sent, events

    received, sent, events = asyncio.run(main())
    assert [m.arbitration_id for m in received] == [0x10]
    assert len(sent) == 3 and len(opened) == 2
    assert events[0][0] == "bus" and "Network is down" in events[0][1]
    assert events[1] == ("bus", "CAN bus virtual:link-test reopened")


def test_sync_clock_unwraps_the_cycle_counter() -> None:
    from semiactive.daemon.ratekeeper import SyncClock

    clock = SyncClock(0.001, modulus=256)
    clock.advance(250)  # the first SYNC sets the period count
    assert clock.periods == 250
    for cycle in (251, 255, 0, 1):  # a gap of 4 (lost SYNCs), then the wrap
        clock.advance(cycle)
    assert clock.periods == 257 and clock.cycle == 1
    clock.advance(1)  # a repeated SYNC still moves time forward
    assert clock.periods == 258
    assert clock.now() == pytest.approx(0.258)
