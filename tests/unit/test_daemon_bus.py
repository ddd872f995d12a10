"""Bus settings from config, the --bus override, the reopen back-off and fatal-error triage."""

from __future__ import annotations

import errno

import can
import pytest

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
