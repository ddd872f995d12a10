"""Opening the CAN bus from :class:`~semiactive.config.BusConfig`, and the reopen back-off.

Any python-can interface works: ``socketcan`` on ``can0`` in the vehicle, ``vcan0`` in the vcan
tests, ``virtual`` in-process. A failed bus is shut down and reopened with exponential back-off
(capped at ``BusConfig.reopen_backoff_max``); the daemon keeps cycling meanwhile.
"""

from __future__ import annotations

import errno
from collections.abc import Callable
from typing import Any

from semiactive.config import BusConfig
from semiactive.errors import UserError

BusFactory = Callable[[BusConfig], Any]
"""Makes a ``can.BusABC`` from the bus settings (tests and the HIL tool pass their own)."""

# errno values meaning the interface itself is gone or down: reopen at once.
FATAL_ERRNOS = frozenset(
    {errno.ENETDOWN, errno.ENODEV, errno.ENXIO, errno.EBADF, errno.ENETUNREACH}
)


def open_bus(cfg: BusConfig) -> Any:
    """``can.Bus`` with the configured interface, channel, bitrate, FD flag and options."""
    import can

    kwargs: dict[str, Any] = {"bitrate": cfg.bitrate, "fd": cfg.fd, **cfg.options}
    if cfg.interface == "virtual":
        # The virtual bus takes no bitrate; keeping it harmless avoids a confusing warning.
        kwargs.pop("bitrate", None)
    try:
        return can.Bus(interface=cfg.interface, channel=cfg.channel, **kwargs)
    except (can.CanError, OSError, ValueError, ImportError, TypeError) as exc:
        raise BusOpenError(f"cannot open CAN bus {cfg.interface}:{cfg.channel}: {exc}") from exc


class BusOpenError(UserError):
    """The configured bus cannot be opened (no such interface, driver missing, ...)."""


def parse_bus_override(text: str, base: BusConfig) -> BusConfig:
    """``interface:channel`` (e.g. ``virtual:hil``, ``socketcan:vcan0``) over ``base``."""
    interface, sep, channel = text.partition(":")
    if not sep or not interface or not channel:
        raise UserError(f"--bus {text!r}: expected INTERFACE:CHANNEL, e.g. socketcan:vcan0")
    return base.model_copy(update={"interface": interface, "channel": channel})


def is_fatal(exc: BaseException) -> bool:
    """Whether a bus exception means the interface is gone (reopen) rather than a full queue."""
    code = getattr(exc, "error_code", None)
    if code is None and isinstance(exc, OSError):
        code = exc.errno
    if code is None and isinstance(exc.__cause__, OSError):
        code = exc.__cause__.errno
    return code in FATAL_ERRNOS


class Backoff:
    """Exponential back-off: ``first``, 2x each failure, capped at ``cap`` [s]; reset on success."""

    def __init__(self, cap: float, first: float = 0.1) -> None:
        self.cap = cap
        self.first = min(first, cap)
        self.next = self.first

    def fail(self) -> float:
        """The delay to wait now; doubles the next one."""
        delay = self.next
        self.next = min(self.next * 2.0, self.cap)
        return delay

    def reset(self) -> None:
        self.next = self.first
