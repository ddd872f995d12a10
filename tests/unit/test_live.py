"""``semiactive run --live``: the log's channels over the Foxglove WebSocket protocol, off the loop.

The client here speaks the protocol itself (the ``websockets`` package, subprotocol
``foxglove.sdk.v1`` of foxglove-sdk 0.30, or ``foxglove.websocket.v1`` through the live view's
shim; tests/interop runs the real ``@foxglove/ws-protocol`` client): it reads the advertised
channels, subscribes, and decodes each message with the Protobuf schema the server advertised
(a ``FileDescriptorSet``), not with this package's classes. Everything stays on 127.0.0.1.
"""

from __future__ import annotations

import asyncio
import base64
import itertools
import json
import socket
import struct
import subprocess
import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import websockets

from semiactive.config import builtin_config_path, load_config
from semiactive.daemon.live import LiveAddress, LiveView, parse_address
from semiactive.errors import UserError
from semiactive.hil.inprocess import run_virtual
from semiactive.hil_sim.node_cli import shortened
from semiactive.hil_sim.scenario import load_scenario
from semiactive.recording import read_cycles, read_events

ROOT = Path(__file__).resolve().parents[2]
SUBPROTOCOL = "foxglove.sdk.v1"
WAIT_S = 60.0
"""Upper bound for waits on the other side (never reached when things work)."""


def _message_classes(channels: list[dict[str, Any]]) -> dict[int, Any]:
    """Channel id -> message class built from the advertised FileDescriptorSet."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    classes = {}
    for ch in channels:
        assert ch["encoding"] == "protobuf" and ch["schemaEncoding"] == "protobuf"
        fds = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(ch["schema"]))
        pool = descriptor_pool.DescriptorPool()
        for f in fds.file:
            pool.Add(f)
        desc = pool.FindMessageTypeByName(ch["schemaName"])
        classes[ch["id"]] = message_factory.GetMessageClass(desc)
    return classes


@dataclass
class Client:
    """A Foxglove WebSocket client in its own thread: subscribe to every channel, then decode
    (``stall_after`` messages: stop reading but keep the connection; ``abort_after``: drop the
    connection without a close handshake)."""

    port: Callable[[], int | None]
    subprotocol: str = SUBPROTOCOL
    channels_expected: int = 5
    stall_after: int | None = None
    abort_after: int | None = None
    subscribed: threading.Event = field(default_factory=threading.Event)
    done: threading.Event = field(default_factory=threading.Event)
    messages: dict[str, list[Any]] = field(default_factory=dict)
    received: int = 0
    error: BaseException | None = None

    def start(self) -> threading.Thread:
        th = threading.Thread(target=self._thread, daemon=True)
        th.start()
        return th

    def _thread(self) -> None:
        try:
            asyncio.run(self._main())
        except BaseException as exc:
            self.error = exc
        finally:
            self.subscribed.set()  # never leave the run waiting

    async def _main(self) -> None:
        loop = asyncio.get_running_loop()
        deadline = loop.time() + WAIT_S
        while self.port() is None:
            assert loop.time() < deadline, "the live server did not start"
            await asyncio.sleep(0.01)
        port = self.port()
        assert port is not None
        url = f"ws://127.0.0.1:{port}"
        # a small receive buffer: a client that stops reading stalls the server's sends at once
        # (not after megabytes of loopback buffering)
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        sock.setblocking(False)
        await loop.sock_connect(sock, ("127.0.0.1", port))
        async with websockets.connect(
            url, subprotocols=[self.subprotocol], max_queue=1, sock=sock
        ) as ws:
            assert ws.subprotocol == self.subprotocol
            channels: list[dict[str, Any]] = []
            while len(channels) < self.channels_expected:
                msg = json.loads(await asyncio.wait_for(ws.recv(), WAIT_S))
                if msg["op"] == "advertise":
                    channels += msg["channels"]
            topics = {c["id"]: c["topic"] for c in channels}
            classes = _message_classes(channels)
            subs = [{"id": i, "channelId": cid} for i, cid in enumerate(topics)]
            await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
            by_sub = {s["id"]: s["channelId"] for s in subs}
            self.subscribed.set()
            while not self.done.is_set():
                if self.stall_after is not None and self.received >= self.stall_after:
                    await asyncio.sleep(0.05)  # a client that stopped reading
                    continue
                if self.abort_after is not None and self.received >= self.abort_after:
                    ws.transport.abort()  # vanished: no close handshake
                    return
                try:
                    data = await asyncio.wait_for(ws.recv(), 0.2)
                except TimeoutError:
                    continue
                except websockets.ConnectionClosed:
                    return  # the daemon stopped: the server closes every connection
                if not isinstance(data, bytes) or data[0] != 1:
                    continue
                _, sub, _t = struct.unpack_from("<BIQ", data)
                cid = by_sub[sub]
                msg = classes[cid].FromString(data[13:])
                self.messages.setdefault(topics[cid], []).append(msg)
                self.received += 1


def _hil(
    tmp_path: Path,
    live: LiveView,
    seconds: float,
    gate: Callable[[], None],
    scenario_file: str = "faults/dropout.yaml",
) -> tuple[Any, list[Path]]:
    """A lockstep HIL run of the first ``seconds`` of a scenario with ``live``; ``gate`` is
    called from the node's progress callback (every 0.5 s simulated) and may hold the run."""
    cfg = load_config(builtin_config_path())
    scenario = shortened(load_scenario(ROOT / "scenarios" / scenario_file), seconds)
    assert scenario.total_duration == seconds
    run = run_virtual(
        cfg, scenario, "adaptive", tmp_path / "hil", lockstep=True, live=live,
        progress=lambda _text: gate(),
    )  # fmt: skip
    return run, run.log_files


def test_parse_address() -> None:
    assert parse_address("127.0.0.1:8765") == LiveAddress("127.0.0.1", 8765)
    assert parse_address(":9000") == LiveAddress("127.0.0.1", 9000)
    assert parse_address("localhost") == LiveAddress("localhost", 8765)
    assert parse_address("[::1]:8000") == LiveAddress("::1", 8000)
    for bad, message in [("host:http", "not a number"), ("h:70000", "not in 0..65535")]:
        with pytest.raises(UserError, match=message):
            parse_address(bad)


@pytest.mark.parametrize("subprotocol", ["foxglove.sdk.v1", "foxglove.websocket.v1"])
def test_a_client_subscribes_and_decodes_every_channel(tmp_path: Path, subprotocol: str) -> None:
    """Both subprotocols are served (foxglove-sdk answers only the first; the second is what
    @foxglove/ws-protocol clients ask for: daemon/live_shim.py)."""
    live = LiveView(LiveAddress("127.0.0.1", 0), control_rate_hz=1000.0, cycle_rate_hz=100.0)
    client = Client(port=lambda: live.port, subprotocol=subprotocol)
    th = client.start()
    run, logs = _hil(tmp_path, live, 1.0, lambda: client.subscribed.wait(WAIT_S))
    client.done.set()
    th.join(WAIT_S)
    assert client.error is None, repr(client.error)
    got = client.messages
    assert run.daemon["live"]["dropped"] == 0 and run.daemon["live"]["sent"] > 0
    # /control/cycle: decimated to 100 Hz (every 10th cycle at 1 kHz), the logged values
    cycles = got["/control/cycle"]
    numbers = [c.cycle for c in cycles]
    assert len(numbers) > 20 and all(n % 10 == 0 for n in numbers)
    assert all(b - a == 10 for a, b in itertools.pairwise(numbers))
    logged = {c["cycle"]: c for c in read_cycles(logs[0])}
    for c in cycles:
        assert list(c.duty) == logged[c.cycle]["duty"]
        assert c.mode == logged[c.cycle]["mode"]
    # every frame received and sent while subscribed, decoded: the IMU at 1 kHz, the commands
    rx_ids = {f.id for f in got["/can/rx"]}
    assert 0x030 in rx_ids and len(got["/can/rx"]) > 5 * len(cycles)
    assert {f.id for f in got["/can/tx"]} >= {0x020}
    # /status: the run's counters at the status frame period, as in the log
    counts = [st.cycles for st in got["/status"]]
    assert len(counts) > 5 and counts == sorted(counts)
    # /events: every one after subscribing, the IMU dropout's failsafe among them
    texts = [e.message for e in got["/events"]]
    assert any("FAILSAFE" in t for t in texts)
    assert set(texts) <= {e["message"] for e in read_events(logs[0])}


@pytest.mark.parametrize("mode", ["stalled", "vanished"])
def test_a_stalled_or_vanished_client_never_delays_a_cycle(tmp_path: Path, mode: str) -> None:
    # the node waits for each cycle's command (lockstep, 1 s reply timeout): a cycle delayed by
    # the live view shows as a reply timeout or as cycles missing; counted, not timed
    live = LiveView(LiveAddress("127.0.0.1", 0), control_rate_hz=1000.0, cycle_rate_hz=1000.0)
    kw = {"stall_after": 1} if mode == "stalled" else {"abort_after": 50}
    client = Client(port=lambda: live.port, **kw)  # type: ignore[arg-type]
    th = client.start()
    seconds = 4.0
    run, _ = _hil(tmp_path, live, seconds, lambda: client.subscribed.wait(WAIT_S), "rough.yaml")
    client.done.set()
    th.join(WAIT_S)
    assert client.error is None, repr(client.error)
    periods = round(seconds * 1000)
    assert run.node["periods"] == periods
    assert run.node["reply_timeouts"] == 0
    assert run.daemon["cycles"] == periods
    if mode == "stalled":
        # the live view kept sending what the client never read (the server drops for it)
        assert run.daemon["live"]["sent"] > 10 * max(client.received, 1)
    else:
        # gone: nobody subscribes, so frames and cycles are no longer even queued
        assert client.received == 50
        assert run.daemon["live"]["queued"] < periods


def test_a_taken_port_is_a_clear_error() -> None:
    first = LiveView(LiveAddress("127.0.0.1", 0), control_rate_hz=1000.0)
    first.start()
    try:
        second = LiveView(LiveAddress("127.0.0.1", first.port or 0), control_rate_hz=1000.0)
        with pytest.raises(UserError, match=r"--live 127\.0\.0\.1:\d+: cannot serve"):
            second.start()
    finally:
        first.close()


def test_the_daemon_imports_the_live_view_only_with_live() -> None:
    # what `semiactive run` without --live imports: the parser, the daemon, a Daemon built
    code = (
        "import sys, semiactive.cli as c; c.build_parser(); import semiactive.daemon.cli;"
        "from semiactive.config import builtin_config_path, load_config;"
        "from semiactive.daemon.daemon import Daemon;"
        "Daemon(load_config(builtin_config_path()), record=False);"
        "print([m for m in ('semiactive.daemon.live', 'foxglove', 'websockets') "
        "if m in sys.modules])"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], check=True, capture_output=True, text=True
    ).stdout
    assert out.strip() == "[]"


def test_run_live_bad_inputs_write_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from semiactive.cli import main

    taken = LiveView(LiveAddress("127.0.0.1", 0), control_rate_hz=1000.0)
    taken.start()
    logs = tmp_path / "logs"
    base = ["run", "--config", str(ROOT / "config" / "sts.yaml"), "--bus", "virtual:live-bad"]
    base += ["--log-dir", str(logs), "--duration", "0.2"]
    try:
        for live, message in [
            ("127.0.0.1:http", "port 'http' is not a number"),
            (f"127.0.0.1:{taken.port}", "cannot serve"),
        ]:
            assert main([*base, "--live", live]) == 2
            err = capsys.readouterr().err.strip().splitlines()
            assert message in err[-1], err
            assert not logs.exists()
        with pytest.raises(SystemExit) as exc:  # argparse's own one-line error
            main([*base, "--live", "127.0.0.1:0", "--live-rate", "0"])
        assert exc.value.code == 2
        assert "--live-rate: must be a positive number" in capsys.readouterr().err
        assert not logs.exists()
    finally:
        taken.close()


def test_the_shim_rewrites_only_the_subprotocol_header() -> None:
    from semiactive.daemon.live_shim import rewrite_request, rewrite_response

    req = (
        b"GET / HTTP/1.1\r\nHost: x\r\nSec-WebSocket-Key: abc\r\n"
        b"Sec-WebSocket-Protocol: foxglove.websocket.v1\r\n\r\n"
    )
    new, legacy = rewrite_request(req)
    assert legacy and new == req.replace(b"foxglove.websocket.v1", b"foxglove.sdk.v1")
    both = req.replace(b"foxglove.websocket.v1", b"foxglove.websocket.v1, foxglove.sdk.v1")
    assert rewrite_request(both) == (both, False)  # the SDK picks its own
    assert rewrite_request(b"GET / HTTP/1.1\r\n\r\n") == (b"GET / HTTP/1.1\r\n\r\n", False)
    resp = b"HTTP/1.1 101 Switching Protocols\r\nsec-websocket-protocol: foxglove.sdk.v1\r\n\r\n"
    assert rewrite_response(resp) == resp.replace(b"foxglove.sdk.v1", b"foxglove.websocket.v1")


def test_decoded_channels_are_served_with_their_generated_schemas(tmp_path: Path) -> None:
    """``logging.decoded``'s /can/decoded/* channels live: advertised with the schema generated
    from the DBC, every frame of those messages decoded by the client from that schema."""
    from semiactive.daemon.decoded import DecodedSignals
    from semiactive.firmware_interface.codec import load_database

    decoded = DecodedSignals(load_database(), ["WHEEL_LOAD", "VEHICLE_SPEED"])
    live = LiveView(
        LiveAddress("127.0.0.1", 0), control_rate_hz=1000.0, cycle_rate_hz=100.0, decoded=decoded
    )
    client = Client(port=lambda: live.port, channels_expected=7)
    th = client.start()
    run, _logs = _hil(tmp_path, live, 1.0, lambda: client.subscribed.wait(WAIT_S))
    client.done.set()
    th.join(WAIT_S)
    assert client.error is None, repr(client.error)
    loads = client.messages["/can/decoded/WHEEL_LOAD"]
    speeds = client.messages["/can/decoded/VEHICLE_SPEED"]
    assert len(loads) > 20 and len(speeds) > 10
    assert all(1000.0 < m.WL_LoadFL < 20000.0 for m in loads)  # N, a car's corner
    assert {round(m.SPD_Speed, 2) for m in speeds} == {10.0}  # m/s, the scenario's speed
    assert run.daemon["live"]["dropped"] == 0
