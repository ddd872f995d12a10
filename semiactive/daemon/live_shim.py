"""The live view's front door: both Foxglove WebSocket subprotocols on one port.

foxglove-sdk 0.30's server answers only the subprotocol ``foxglove.sdk.v1`` (and has no option
for another): a client that asks for ``foxglove.websocket.v1`` (the ``@foxglove/ws-protocol``
npm client and the tools built on it) gets HTTP 400. The messages of the two are the same
protocol (the SDK's is the renamed ws-protocol; the interop tier checks the real client), so
this shim accepts TCP connections on the live view's address, rewrites the one handshake
header (``Sec-WebSocket-Protocol: foxglove.websocket.v1`` to ``foxglove.sdk.v1`` on the way in,
back on the way out; the handshake's accept key does not depend on it) and then copies bytes
both ways between the client and the SDK's server on a loopback port of its own. It never
parses a WebSocket frame: per client two threads copying up to 64 KiB per system call.

Back-pressure stays the SDK's: a client that stops reading blocks only its copying thread,
the SDK's socket to the shim fills, and the SDK drops that client's oldest messages (its
per-client backlog). Nothing here is on the control loop.
"""

from __future__ import annotations

import contextlib
import logging
import socket
import threading

log = logging.getLogger("semiactive.daemon")

SDK_SUBPROTOCOL = b"foxglove.sdk.v1"
LEGACY_SUBPROTOCOL = b"foxglove.websocket.v1"
SUBPROTOCOLS = (SDK_SUBPROTOCOL.decode(), LEGACY_SUBPROTOCOL.decode())
"""What the live view serves."""
MAX_HANDSHAKE = 16 * 1024
"""Bytes of HTTP handshake read before giving up on a connection."""
_CHUNK = 64 * 1024
_HANDSHAKE_TIMEOUT_S = 10.0


def _read_head(sock: socket.socket) -> tuple[bytes, bytes] | None:
    """The HTTP head (through the blank line) and what came after it; None on EOF/oversize."""
    buf = b""
    while b"\r\n\r\n" not in buf:
        if len(buf) > MAX_HANDSHAKE:
            return None
        data = sock.recv(4096)
        if not data:
            return None
        buf += data
    end = buf.index(b"\r\n\r\n") + 4
    return buf[:end], buf[end:]


def _protocol_header(head: bytes) -> tuple[int, int, list[bytes]] | None:
    """Where the Sec-WebSocket-Protocol value is in ``head`` and its tokens."""
    lower = head.lower()
    key = b"\r\nsec-websocket-protocol:"
    i = lower.find(key)
    if i < 0:
        return None
    start = i + len(key)
    end = head.index(b"\r\n", start)
    tokens = [t.strip() for t in head[start:end].split(b",")]
    return start, end, tokens


def rewrite_request(head: bytes) -> tuple[bytes, bool]:
    """The client's handshake with ``foxglove.websocket.v1`` asked as ``foxglove.sdk.v1`` (when
    the client does not offer the latter itself); and whether it was rewritten."""
    found = _protocol_header(head)
    if found is None:
        return head, False
    start, end, tokens = found
    if SDK_SUBPROTOCOL in tokens or LEGACY_SUBPROTOCOL not in tokens:
        return head, False
    new = [SDK_SUBPROTOCOL if t == LEGACY_SUBPROTOCOL else t for t in tokens]
    return head[:start] + b" " + b", ".join(new) + head[end:], True


def rewrite_response(head: bytes) -> bytes:
    """The SDK's answer with the subprotocol the client asked for."""
    found = _protocol_header(head)
    if found is None:
        return head
    start, end, tokens = found
    if tokens != [SDK_SUBPROTOCOL]:
        return head
    return head[:start] + b" " + LEGACY_SUBPROTOCOL + head[end:]


def _copy(src: socket.socket, dst: socket.socket) -> None:
    try:
        while True:
            data = src.recv(_CHUNK)
            if not data:
                break
            dst.sendall(data)
    except OSError:
        pass
    finally:
        for s in (src, dst):
            with contextlib.suppress(OSError):
                s.shutdown(socket.SHUT_RDWR)


class SubprotocolShim:
    """Listens on ``host:port`` and forwards every connection to ``127.0.0.1:upstream_port``,
    with the subprotocol rewrite above. :meth:`close` stops accepting and drops the clients."""

    def __init__(self, host: str, port: int, upstream_port: int) -> None:
        self.upstream = ("127.0.0.1", upstream_port)
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        self._listener = socket.socket(family, socket.SOCK_STREAM)
        self._listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self._listener.bind((host, port))
            self._listener.listen(16)
        except OSError:
            self._listener.close()
            raise
        self.port: int = self._listener.getsockname()[1]
        self._sockets: set[socket.socket] = set()
        self._lock = threading.Lock()
        self._closed = False
        self.legacy_clients = 0
        """Connections that asked for ``foxglove.websocket.v1``."""
        self._thread = threading.Thread(target=self._accept, name="semiactive-live-shim")
        self._thread.daemon = True
        self._thread.start()

    def _accept(self) -> None:
        while True:
            try:
                client, _ = self._listener.accept()
            except OSError:
                return  # closed
            threading.Thread(
                target=self._serve, args=(client,), name="semiactive-live-conn", daemon=True
            ).start()

    def _track(self, *socks: socket.socket) -> bool:
        with self._lock:
            if self._closed:
                return False
            self._sockets.update(socks)
            return True

    def _serve(self, client: socket.socket) -> None:
        upstream: socket.socket | None = None
        try:
            client.settimeout(_HANDSHAKE_TIMEOUT_S)
            got = _read_head(client)
            if got is None:
                client.close()
                return
            head, rest = got
            head, legacy = rewrite_request(head)
            upstream = socket.create_connection(self.upstream, timeout=_HANDSHAKE_TIMEOUT_S)
            if not self._track(client, upstream):
                raise OSError("shim closed")
            upstream.sendall(head + rest)
            answer = _read_head(upstream)
            if answer is None:
                raise OSError("no answer from the live view's server")
            reply, more = answer
            if legacy:
                reply = rewrite_response(reply)
                self.legacy_clients += 1
            client.sendall(reply + more)
            client.settimeout(None)
            upstream.settimeout(None)
        except OSError as exc:
            log.debug("live view: a connection failed in its handshake: %s", exc)
            for s in (client, upstream):
                if s is not None:
                    with contextlib.suppress(OSError):
                        s.close()
            return
        back = threading.Thread(
            target=_copy, args=(upstream, client), name="semiactive-live-out", daemon=True
        )
        back.start()
        _copy(client, upstream)
        back.join()
        with self._lock:
            self._sockets.discard(client)
            self._sockets.discard(upstream)
        for s in (client, upstream):
            with contextlib.suppress(OSError):
                s.close()

    def close(self) -> None:
        with self._lock:
            self._closed = True
            socks = list(self._sockets)
        with contextlib.suppress(OSError):
            self._listener.shutdown(socket.SHUT_RDWR)
        self._listener.close()
        for s in socks:
            with contextlib.suppress(OSError):
                s.shutdown(socket.SHUT_RDWR)
        self._thread.join(2.0)
