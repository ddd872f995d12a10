"""``semiactive run --live``: the log's channels served live over the Foxglove WebSocket protocol.

A Foxglove client (the app's "Open connection" -> ``ws://127.0.0.1:8765``, or any client of the
``foxglove.sdk.v1`` or ``foxglove.websocket.v1`` subprotocol: :mod:`.live_shim`) sees the same
channels as the MCAP log, with the same Protobuf schemas (:mod:`semiactive.recording.schemas`):
``/can/rx``, ``/can/tx``, ``/control/cycle`` (decimated to ``cycle_rate_hz``, 100 Hz by
default), ``/events`` (every one) and ``/status``.

Off the control loop, like the log (:mod:`semiactive.daemon.logwriter`): the cycle path only
calls ``put_nowait`` on a bounded queue (a full queue drops the record and counts it in
:attr:`LiveView.dropped`; it never blocks), and one thread encodes and hands the messages to the
server of the ``foxglove-sdk`` package, which sends them from its own threads and keeps a
bounded backlog per client (the oldest message is dropped for a client that does not read).
So a slow, stalled or vanished client never delays a cycle. Frames of a channel nobody
subscribes to are not even queued.

The daemon imports this module only when ``--live`` is given (the lean-import test checks it).
"""

from __future__ import annotations

import contextlib
import logging
import queue
import threading
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from semiactive.errors import UserError

log = logging.getLogger("semiactive.daemon")

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
DEFAULT_CYCLE_RATE_HZ = 100.0
DEFAULT_QUEUE_SIZE = 4096
"""Records waiting for the sender thread; beyond this they are dropped and counted."""
CLIENT_BACKLOG = 1024
"""Messages the server keeps per client (the SDK drops the oldest of a client that lags)."""

_STOP = object()


@dataclass(frozen=True)
class LiveAddress:
    host: str
    port: int

    def __str__(self) -> str:
        return f"{self.host}:{self.port}"


def parse_address(text: str) -> LiveAddress:
    """``HOST:PORT``, ``:PORT`` or ``HOST`` (the default port); a UserError if malformed."""
    host, sep, port_text = text.strip().rpartition(":")
    if not sep:
        host, port_text = port_text, str(DEFAULT_PORT)
    host = host.strip("[]") or DEFAULT_HOST
    try:
        port = int(port_text)
    except ValueError:
        raise UserError(f"--live {text!r}: port {port_text!r} is not a number") from None
    if not 0 <= port <= 65535:
        raise UserError(f"--live {text!r}: port {port} is not in 0..65535")
    return LiveAddress(host, port)


class LiveView:
    """The Foxglove WebSocket server of one daemon and the thread that feeds it.

    ``frame``/``cycle``/``event``/``status`` are safe from the loop, never block and never
    raise; :meth:`start` opens the server (a clear UserError if the port is taken), and
    :meth:`close` stops the thread and the server.
    """

    def __init__(
        self,
        address: LiveAddress,
        *,
        control_rate_hz: float,
        cycle_rate_hz: float = DEFAULT_CYCLE_RATE_HZ,
        queue_size: int = DEFAULT_QUEUE_SIZE,
        name: str = "semiactive",
        decoded: Any = None,
    ) -> None:
        if not cycle_rate_hz > 0.0:
            raise UserError(f"--live-rate {cycle_rate_hz:g}: must be > 0 Hz")
        self.address = address
        self.name = name
        self.decoded = decoded
        """:class:`~semiactive.daemon.decoded.DecodedSignals`: the ``/can/decoded/*``
        channels (``logging.decoded``), or None."""
        self.every_n_cycles = max(1, round(control_rate_hz / cycle_rate_hz))
        """Cycles per sent cycle record (decimation to ``cycle_rate_hz``)."""
        self._queue: queue.Queue[Any] = queue.Queue(maxsize=queue_size)
        self._cycle_count = 0
        self.queued = 0
        self.dropped = 0
        """Records not queued because the queue was full."""
        self.sent = 0
        """Messages handed to the server (it may still drop them for a lagging client)."""
        self.errors = 0
        self._server: Any = None
        self._shim: Any = None
        self._context: Any = None
        self._channels: dict[str, Any] = {}
        self._thread: threading.Thread | None = None
        self.port: int | None = None

    # ---- lifecycle ------------------------------------------------------------------------

    def start(self) -> str:
        """Start the server and the sender thread; returns the ``ws://`` URL."""
        import foxglove

        from semiactive.daemon.live_shim import SubprotocolShim
        from semiactive.recording import schemas

        ctx = self._context = foxglove.Context()  # kept: its channels close with it
        try:
            # the SDK's server on a loopback port of its own, behind the shim that serves
            # both subprotocols on the address asked for (live_shim)
            self._server = foxglove.start_server(
                name=self.name,
                host="127.0.0.1",
                port=0,
                context=ctx,
                message_backlog_size=CLIENT_BACKLOG,
            )
        except Exception as exc:  # the SDK raises its own error for a bad host etc.
            raise UserError(f"--live {self.address}: cannot serve: {exc}") from None
        try:
            self._shim = SubprotocolShim(
                self.address.host, self.address.port, int(self._server.port)
            )
        except OSError as exc:  # a taken port, a host that is not this machine's
            self._server.stop()
            self._server = None
            raise UserError(f"--live {self.address}: cannot serve: {exc.strerror or exc}") from None
        for topic, cls in schemas.MESSAGES.items():
            schema = foxglove.Schema(
                name=cls.DESCRIPTOR.full_name,
                encoding="protobuf",
                data=schemas.schema_data(cls),
            )
            self._channels[topic] = foxglove.Channel(
                topic, schema=schema, message_encoding="protobuf", context=ctx
            )
        if self.decoded is not None:
            for ch in self.decoded.channels.values():
                schema = foxglove.Schema(
                    name=ch.schema_name, encoding="protobuf", data=ch.schema_data
                )
                self._channels[ch.topic] = foxglove.Channel(
                    ch.topic, schema=schema, message_encoding="protobuf", context=ctx
                )
        self.port = self._shim.port
        self._thread = threading.Thread(target=self._run, name="semiactive-live", daemon=True)
        self._thread.start()
        return f"ws://{self.address.host}:{self.port}"

    def close(self, timeout: float = 2.0) -> None:
        """Stop the sender thread (what is still queued is dropped) and the server."""
        if self._thread is not None:
            with self._queue.mutex:
                left = len(self._queue.queue)
                self._queue.queue.clear()
                self._queue.not_full.notify_all()
            self.dropped += left
            with contextlib.suppress(queue.Full):  # just emptied: it fits
                self._queue.put_nowait(_STOP)
            self._thread.join(timeout)
            self._thread = None
        if self._shim is not None:
            self._shim.close()
            self._shim = None
        if self._server is not None:
            try:
                self._server.stop()
            except Exception as exc:  # stopping is best effort at exit
                log.debug("live view: server stop: %s", exc)
            self._server = None

    # ---- producer side (the loop; never blocks) --------------------------------------------

    def _put(self, item: tuple[Any, ...]) -> None:
        try:
            self._queue.put_nowait(item)
            self.queued += 1
        except queue.Full:
            self.dropped += 1

    def _subscribed(self, topic: str) -> bool:
        ch = self._channels.get(topic)
        return ch is not None and bool(ch.has_sinks())

    def frame(self, direction: str, msg: Any, log_time_ns: int) -> None:
        """A received (``rx``) or sent (``tx``) ``can.Message`` (only while subscribed)."""
        topic = "/can/rx" if direction == "rx" else "/can/tx"
        if self._subscribed(topic):
            self._put(("frame", topic, msg, log_time_ns))
        dec = self.decoded
        if dec is not None:
            decoded_topic = dec.topic_for(msg.arbitration_id, msg.is_extended_id)
            if decoded_topic is not None and self._subscribed(decoded_topic):
                self._put(("decoded", msg, log_time_ns))

    def cycle(self, record: Any, log_time_ns: int) -> None:
        """A :class:`~semiactive.recording.CycleRecord`; one in ``every_n_cycles`` is sent."""
        n = self._cycle_count
        self._cycle_count = n + 1
        if n % self.every_n_cycles == 0 and self._subscribed("/control/cycle"):
            self._put(("cycle", record, log_time_ns))

    def event(self, kind: str, message: str, log_time_ns: int, **fields: Any) -> None:
        """Every event (mode transitions, faults, reloads)."""
        self._put(("event", kind, message, fields, log_time_ns))

    def status(self, status: Mapping[str, Any], log_time_ns: int) -> None:
        """The daemon's counters (as on ``/status`` in the log)."""
        self._put(("status", dict(status), log_time_ns))

    # ---- sender thread --------------------------------------------------------------------

    def _encode(self, item: tuple[Any, ...]) -> tuple[str, bytes, int] | None:
        from semiactive.recording import schemas

        kind = item[0]
        if kind == "frame":
            _, topic, msg, t = item
            remote = bool(msg.is_remote_frame)
            frame = schemas.CanFrame(
                timestamp=float(msg.timestamp),
                id=int(msg.arbitration_id),
                extended=bool(msg.is_extended_id),
                remote=remote,
                error=bool(msg.is_error_frame),
                fd=bool(msg.is_fd),
                bitrate_switch=bool(msg.bitrate_switch),
                error_state_indicator=bool(msg.error_state_indicator),
                dlc=int(msg.dlc),
                data=b"" if remote else bytes(msg.data),
            )
            return topic, frame.SerializeToString(), t
        if kind == "decoded":
            got = self.decoded.encode(item[1])
            return None if got is None else (got[0], got[1], item[2])  # None: does not decode
        if kind == "cycle":
            return "/control/cycle", schemas.encode_cycle(item[1]), item[2]
        if kind == "event":
            _, k, message, fields, t = item
            return "/events", schemas.encode_event(k, message, fields), t
        return "/status", schemas.encode_status(item[1]), item[2]

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            if item is _STOP:
                return
            try:
                encoded = self._encode(item)
                if encoded is None:
                    continue
                topic, data, t = encoded
                self._channels[topic].log(data, log_time=t)
                self.sent += 1
            except Exception as exc:  # a bad record must not end the live view
                self.errors += 1
                if self.errors <= 3:
                    log.warning("live view: cannot send a %s record: %s", item[0], exc)

    def stats(self) -> dict[str, int]:
        return {
            "queued": self.queued,
            "sent": self.sent,
            "dropped": self.dropped,
            "errors": self.errors,
            "every_n_cycles": self.every_n_cycles,
        }
