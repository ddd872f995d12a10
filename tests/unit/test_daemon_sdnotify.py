"""sd_notify datagrams to $NOTIFY_SOCKET (path and abstract '@' names) and the watchdog period."""

from __future__ import annotations

import os
import socket
from pathlib import Path

from semiactive.daemon.sdnotify import SdNotifier


def _receiver(address: str | bytes) -> socket.socket:
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    s.bind(address)
    s.settimeout(5)
    return s


def test_sends_to_a_path_socket(tmp_path: Path) -> None:
    path = str(tmp_path / "notify")
    with _receiver(path) as rx:
        n = SdNotifier({"NOTIFY_SOCKET": path})
        assert n.enabled
        assert n.notify("READY=1", "STATUS=WAIT_SENSORS")
        assert rx.recv(4096) == b"READY=1\nSTATUS=WAIT_SENSORS"


def test_sends_to_an_abstract_socket() -> None:
    name = f"semiactive-test-{os.getpid()}"
    with _receiver(b"\0" + name.encode()) as rx:
        n = SdNotifier({"NOTIFY_SOCKET": "@" + name})
        assert n.notify("WATCHDOG=1")
        assert rx.recv(4096) == b"WATCHDOG=1"


def test_without_notify_socket_nothing_is_sent() -> None:
    n = SdNotifier({})
    assert not n.enabled
    assert not n.notify("READY=1")
    assert n.watchdog_interval is None


def test_a_vanished_socket_is_counted_not_raised(tmp_path: Path) -> None:
    n = SdNotifier({"NOTIFY_SOCKET": str(tmp_path / "gone")})
    assert not n.notify("READY=1")
    assert n.errors == 1


def test_watchdog_interval_is_half_of_watchdog_usec() -> None:
    assert SdNotifier({"WATCHDOG_USEC": "2000000"}).watchdog_interval == 1.0
    # A watchdog meant for another process (WATCHDOG_PID) is not ours to ping.
    other = SdNotifier({"WATCHDOG_USEC": "2000000", "WATCHDOG_PID": str(os.getpid() + 1)})
    assert other.watchdog_interval is None
    assert SdNotifier({"WATCHDOG_USEC": "junk"}).watchdog_interval is None
