"""systemd's notify protocol: datagrams like ``READY=1`` to the socket in ``$NOTIFY_SOCKET``.

Written here instead of depending on a package because it is a dozen lines: an ``AF_UNIX``
datagram socket, where a leading ``@`` names an abstract socket (a NUL byte on the wire).
Without ``$NOTIFY_SOCKET`` (not started by systemd) every call is a no-op.
"""

from __future__ import annotations

import os
import socket
from collections.abc import Mapping


class SdNotifier:
    """Sends notify messages; ``enabled`` is False when not run under a notify-type unit."""

    def __init__(self, env: Mapping[str, str] | None = None) -> None:
        env = os.environ if env is None else env
        addr = env.get("NOTIFY_SOCKET", "")
        self._addr: str | bytes | None = None
        if addr.startswith("@"):
            self._addr = b"\0" + addr[1:].encode()
        elif addr.startswith("/"):
            self._addr = addr
        self.watchdog_usec = _int_or_zero(env.get("WATCHDOG_USEC", ""))
        # WATCHDOG_PID, when set, says which process the watchdog is meant for.
        pid = _int_or_zero(env.get("WATCHDOG_PID", ""))
        if pid and pid != os.getpid():
            self.watchdog_usec = 0
        self.errors = 0

    @property
    def enabled(self) -> bool:
        return self._addr is not None

    @property
    def watchdog_interval(self) -> float | None:
        """Ping interval [s]: half of ``$WATCHDOG_USEC``, or None without a watchdog."""
        return self.watchdog_usec / 2e6 if self.watchdog_usec > 0 else None

    def notify(self, *fields: str) -> bool:
        """Send ``fields`` (e.g. ``"READY=1", "STATUS=ACTIVE"``) in one datagram."""
        if self._addr is None:
            return False
        try:
            with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC) as s:
                s.sendto("\n".join(fields).encode(), self._addr)
        except OSError:
            self.errors += 1
            return False
        return True


def _int_or_zero(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        return 0
