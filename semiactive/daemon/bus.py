"""The daemon's CAN bus: opening it from :class:`~semiactive.config.BusConfig`, the reopen
back-off, and :class:`BusLink`, which owns the bus for the daemon.

Any python-can interface works: ``socketcan`` on ``can0`` in the vehicle, ``vcan0`` in the vcan
tests, ``virtual`` in-process. A failed bus is shut down and reopened with exponential back-off
(capped at ``BusConfig.reopen_backoff_max``); the daemon keeps cycling meanwhile.

``socketcan`` opens :class:`DropCountingSocketcanBus`: python-can's SocketCAN bus with the
socket option ``SO_RXQ_OVFL`` on, so the kernel says how many frames it dropped because the
socket's receive queue was full (issue 14.12: under a flood the daemon saw ~4 % of the frames
and nothing said so). python-can's own receive path takes exactly one ancillary message (the
timestamp) and asserts so, hence the receive path here: the same ``recvmsg`` with room for both
control messages, parsed by :func:`parse_ancillary`, and ``is_rx`` from ``MSG_CONFIRM`` (set
only on a frame this socket itself sent, if ``receive_own_messages`` is on).
"""

from __future__ import annotations

import asyncio
import errno
import logging
import select
import socket
import struct
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import can
from can.interfaces.socketcan import constants as sc
from can.interfaces.socketcan.socketcan import SocketcanBus, dissect_can_frame

from semiactive.config import BusConfig
from semiactive.errors import UserError

log = logging.getLogger("semiactive.daemon")

BusFactory = Callable[[BusConfig], can.BusABC]
"""Makes a ``can.BusABC`` from the bus settings (tests and the HIL tool pass their own)."""

# errno values meaning the interface itself is gone or down: reopen at once.
FATAL_ERRNOS = frozenset(
    {errno.ENETDOWN, errno.ENODEV, errno.ENXIO, errno.EBADF, errno.ENETUNREACH}
)


SO_RXQ_OVFL = 40
"""``SOL_SOCKET`` option (asm-generic/socket.h; Python's socket module does not name it): the
kernel attaches the socket's count of dropped frames (uint32) to every frame received after
the first drop."""
_TIMESPEC = struct.Struct("@ll")
_DROPS = struct.Struct("@I")
ANCILLARY_BUFFER = socket.CMSG_SPACE(_TIMESPEC.size) + socket.CMSG_SPACE(_DROPS.size)
"""Room for both control messages of a received frame: the timestamp and the drop count."""


def parse_ancillary(ancdata: Sequence[tuple[int, int, bytes]]) -> tuple[float, int | None]:
    """(receive timestamp [s, CLOCK_REALTIME], the socket's dropped-frame count or None if the
    kernel sent none, i.e. nothing dropped yet) from ``recvmsg``'s ancillary data. Other
    control messages are ignored; a truncated one raises ``can.CanOperationError``."""
    timestamp = 0.0
    drops: int | None = None
    for level, kind, data in ancdata:
        if level != socket.SOL_SOCKET:
            continue
        if kind == sc.SO_TIMESTAMPNS:
            if len(data) < _TIMESPEC.size:
                raise can.CanOperationError(f"truncated SO_TIMESTAMPNS ({len(data)} bytes)")
            sec, nsec = _TIMESPEC.unpack_from(data)
            timestamp = sec + nsec * 1e-9
        elif kind == SO_RXQ_OVFL:
            if len(data) < _DROPS.size:
                raise can.CanOperationError(f"truncated SO_RXQ_OVFL ({len(data)} bytes)")
            (drops,) = _DROPS.unpack_from(data)
    return timestamp, drops


def message_from_frame(
    frame: bytes, timestamp: float, msg_flags: int, channel: Any = None
) -> can.Message:
    """A ``can.Message`` from a raw ``struct can_frame``/``canfd_frame`` as python-can's
    ``capture_message`` makes it, except ``is_rx``: False only for this socket's own frame
    (``MSG_CONFIRM``), so frames of other local processes (``cansend``) count as received."""
    can_id, dlc, flags, data = dissect_can_frame(frame)
    extended = bool(can_id & sc.CAN_EFF_FLAG)
    return can.Message(
        timestamp=timestamp,
        channel=channel,
        arbitration_id=can_id & (0x1FFFFFFF if extended else 0x7FF),
        is_extended_id=extended,
        is_remote_frame=bool(can_id & sc.CAN_RTR_FLAG),
        is_error_frame=bool(can_id & sc.CAN_ERR_FLAG),
        is_fd=len(frame) == sc.CANFD_MTU,
        is_rx=not msg_flags & socket.MSG_CONFIRM,
        bitrate_switch=bool(flags & sc.CANFD_BRS),
        error_state_indicator=bool(flags & sc.CANFD_ESI),
        dlc=dlc,
        data=data,
    )


class DropCountingSocketcanBus(SocketcanBus):
    """python-can's SocketCAN bus that also counts the frames the kernel dropped for it.

    ``rx_dropped``: frames dropped since this socket was opened because its receive queue was
    full (``SO_RXQ_OVFL``; the kernel's 32-bit counter is unwrapped).
    """

    def __init__(self, channel: str = "", **kwargs: Any) -> None:
        super().__init__(channel=channel, **kwargs)
        self.rx_dropped = 0
        self._drops_raw = 0
        self.socket.setsockopt(socket.SOL_SOCKET, SO_RXQ_OVFL, 1)

    def note_drops(self, raw: int | None) -> None:
        """Take the kernel's (wrapping uint32) drop count of a received frame."""
        if raw is None:
            return
        self.rx_dropped += (raw - self._drops_raw) & 0xFFFFFFFF
        self._drops_raw = raw

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        try:
            ready, _, _ = select.select([self.socket], [], [], timeout)
        except OSError as error:
            raise can.CanOperationError(
                f"Failed to receive: {error.strerror}", error.errno
            ) from error
        if not ready:
            return None, self._is_filtered
        try:
            frame, ancdata, msg_flags, addr = self.socket.recvmsg(sc.CANFD_MTU, ANCILLARY_BUFFER)
        except OSError as error:
            raise can.CanOperationError(
                f"Error receiving: {error.strerror}", error.errno
            ) from error
        timestamp, drops = parse_ancillary(ancdata)
        self.note_drops(drops)
        channel = self.channel or (addr[0] if isinstance(addr, tuple) else addr)
        return message_from_frame(frame, timestamp, msg_flags, channel), self._is_filtered


def open_bus(cfg: BusConfig) -> can.BusABC:
    """``can.Bus`` with the configured interface, channel, bitrate, FD flag and options
    (``socketcan``: :class:`DropCountingSocketcanBus`)."""
    kwargs: dict[str, Any] = {"bitrate": cfg.bitrate, "fd": cfg.fd, **cfg.options}
    if cfg.interface == "virtual":
        # The virtual bus takes no bitrate; keeping it harmless avoids a confusing warning.
        kwargs.pop("bitrate", None)
    try:
        if cfg.interface == "socketcan":
            return DropCountingSocketcanBus(channel=cfg.channel, **kwargs)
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


# Consecutive failed sends (queue full, no ACK) before the bus is treated as broken: 100 ms.
SEND_FAILURES_PER_SECOND_FOR_REOPEN = 0.1


class BusCounters(Protocol):
    """Where a :class:`BusLink` counts (the daemon's :class:`RunSummary` is one)."""

    frames_sent: int
    send_failures: int
    bus_failures: int
    bus_reopens: int


_ExceptionHandler = Callable[[asyncio.AbstractEventLoop, dict[str, Any]], object]

EventSink = Callable[[str, str, int], None]
"""``(kind, message, logging level)``: an event for the journal and the log."""


class _Listener:
    """``can.Listener``-shaped adapter: frames and reader errors go to the link."""

    def __init__(self, link: BusLink) -> None:
        self._link = link

    def __call__(self, msg: can.Message) -> None:
        self._link._deliver(msg)

    def on_message_received(self, msg: can.Message) -> None:
        self._link._deliver(msg)

    def on_error(self, exc: Exception) -> None:
        self._link.failed(exc, "receive")

    def stop(self) -> None:
        pass


class BusLink:
    """The daemon's CAN bus, owned in one place: open, close, reopen with back-off, send, the
    receive listener and the loop's exception handler for reader errors.

    Like ros2_control's resource manager under its controller manager: the daemon's cycle asks
    it to send and is called back with each received frame; it never sees a ``Daemon``.

    ``factory`` makes the bus from ``cfg``; ``on_frame(msg)`` gets each frame received while the
    bus is open (on the loop); ``on_sent(msg)`` each frame sent; ``on_event(kind, message,
    level)`` failures and reopens; ``counters`` counts sends, send failures, bus failures and
    reopens. ``send_failure_limit`` consecutive failed sends mean the bus is broken.
    """

    def __init__(
        self,
        cfg: BusConfig,
        *,
        factory: BusFactory | None = None,
        on_frame: Callable[[can.Message], None],
        on_event: EventSink,
        counters: BusCounters,
        on_sent: Callable[[can.Message], None] | None = None,
        send_failure_limit: int = 3,
    ) -> None:
        self.cfg = cfg
        self._factory: BusFactory = factory or open_bus
        self._on_frame = on_frame
        self._on_sent = on_sent
        self._on_event = on_event
        self.counters = counters
        self.send_failure_limit = send_failure_limit
        self.bus: can.BusABC | None = None
        """The open bus, None while closed or being reopened."""
        self._notifier: can.Notifier | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stop: asyncio.Event | None = None
        self._prev_handler: _ExceptionHandler | None = None
        self._backoff = Backoff(cfg.reopen_backoff_max)
        self._reopen_task: asyncio.Task[None] | None = None
        self._reset_backoff_on_send = False
        self._consecutive_send_failures = 0
        self._drops_closed = 0

    @property
    def socket_drops(self) -> int:
        """Frames the kernel dropped from the receive queue, over every bus opened (0 for
        buses that cannot tell: anything but :class:`DropCountingSocketcanBus`)."""
        return self._drops_closed + int(getattr(self.bus, "rx_dropped", 0))

    @property
    def name(self) -> str:
        return f"{self.cfg.interface}:{self.cfg.channel}"

    @property
    def is_open(self) -> bool:
        return self.bus is not None

    # ---- lifecycle ------------------------------------------------------------------------

    def attach(self, loop: asyncio.AbstractEventLoop, stop: asyncio.Event) -> None:
        """Bind to the running loop: its exception handler routes reader errors to a reopen;
        nothing is reopened once ``stop`` is set."""
        self._loop, self._stop = loop, stop
        self._prev_handler = loop.get_exception_handler()
        loop.set_exception_handler(self._loop_exception)

    def detach(self) -> None:
        """Give the loop its exception handler back (after :meth:`close`)."""
        if self._loop is not None:
            self._loop.set_exception_handler(self._prev_handler)

    def open(self) -> None:
        """Open the bus and start receiving (raises :class:`BusOpenError` if it cannot)."""
        assert self._loop is not None, "attach() first"
        bus = self._factory(self.cfg)
        try:
            notifier = can.Notifier(bus, [_Listener(self)], timeout=0.05, loop=self._loop)
        except Exception:
            bus.shutdown()
            raise
        self.bus, self._notifier = bus, notifier
        self._consecutive_send_failures = 0

    def cancel_reopen(self) -> None:
        """No more reopen tries (the daemon is stopping)."""
        if self._reopen_task is not None:
            self._reopen_task.cancel()

    def close(self) -> None:
        """Stop receiving and shut the bus down (errors of a dead interface are ignored)."""
        notifier, bus = self._notifier, self.bus
        self._drops_closed += int(getattr(bus, "rx_dropped", 0))
        self._notifier = self.bus = None
        if notifier is not None:
            try:
                notifier.stop(timeout=1.0)
            except Exception as exc:  # a dead interface may fail to stop cleanly
                log.debug("notifier stop: %s", exc)
        if bus is not None:
            try:
                bus.shutdown()
            except Exception as exc:
                log.debug("bus shutdown: %s", exc)

    def _stopping(self) -> bool:
        return self._stop is not None and self._stop.is_set()

    # ---- receive --------------------------------------------------------------------------

    def _deliver(self, msg: can.Message) -> None:
        if self._notifier is None:
            # delivered by a notifier already stopped (its callbacks queue on the loop): the bus
            # is closed, so the frame is not received; counting it would desynchronise the
            # receive counters from the (already closed) log
            return
        self._on_frame(msg)

    # ---- failure and reopen ---------------------------------------------------------------

    def failed(self, exc: BaseException, where: str) -> None:
        """A receive or send failure that means the bus is broken: tear down, reopen later."""
        if self.bus is None or self._stopping():
            return
        self.counters.bus_failures += 1
        self._on_event(
            "bus",
            f"CAN bus {self.name} failed on {where}: {exc}; "
            "cycles continue, nothing can be sent until it is reopened",
            logging.ERROR,
        )
        self.close()
        if self._loop is not None and (self._reopen_task is None or self._reopen_task.done()):
            self._reopen_task = self._loop.create_task(self._reopen())

    async def _reopen(self) -> None:
        assert self._stop is not None
        while not self._stop.is_set():
            delay = self._backoff.fail()
            try:
                await asyncio.wait_for(self._stop.wait(), timeout=delay)
                return
            except TimeoutError:
                pass
            try:
                self.open()
            except Exception as exc:
                log.warning(
                    "reopening the CAN bus failed (%s); next try in %.1f s", exc, self._backoff.next
                )
                continue
            # The back-off is reset by the first successful send, not here: a socket on an
            # interface that is down opens fine and fails on its first send.
            self._reset_backoff_on_send = True
            self.counters.bus_reopens += 1
            self._on_event("bus", f"CAN bus {self.name} reopened", logging.INFO)
            return

    def _loop_exception(self, loop: asyncio.AbstractEventLoop, context: dict[str, Any]) -> None:
        """Readers of fd-based buses raise inside the loop: route bus errors to the reopen."""
        exc = context.get("exception")
        if isinstance(exc, can.CanError | OSError) and self.bus is not None:
            self.failed(exc, "receive")
            return
        if self._prev_handler is not None:
            self._prev_handler(loop, context)
        else:
            loop.default_exception_handler(context)

    # ---- send -----------------------------------------------------------------------------

    def send(self, msg: can.Message) -> bool:
        """Send without blocking; False (and counted) if the bus is closed or the send fails."""
        bus = self.bus
        if bus is None:
            return False
        try:
            bus.send(msg, timeout=0)
        except Exception as exc:  # can.CanError and the OSErrors of a vanished interface
            self.counters.send_failures += 1
            self._consecutive_send_failures += 1
            if is_fatal(exc) or self._consecutive_send_failures >= self.send_failure_limit:
                self.failed(exc, "send")
            elif self._consecutive_send_failures == 1:
                log.warning("CAN send failed: %s", exc)
            return False
        self._consecutive_send_failures = 0
        if self._reset_backoff_on_send:
            self._reset_backoff_on_send = False
            self._backoff.reset()
        self.counters.frames_sent += 1
        if self._on_sent is not None:
            self._on_sent(msg)
        return True
