"""The daemon's logs and live view read by the tools' own clients (issue 22): Foxglove's MCAP
reader, the Python mcap + mcap-protobuf-support route, python-can's log readers, canplayer's
rules and the @foxglove/ws-protocol WebSocket client. None of them is written here."""

from __future__ import annotations

import itertools
import json
import re
import shutil
import socket
import subprocess
import threading
from collections import Counter
from pathlib import Path
from typing import Any

import can
import pytest
from interopkit import DECODED, HERE, ROOT, run_node, semiactive

from semiactive.logtools.export import FORMATS, IFNAMSIZ
from semiactive.recording import inspect, read_cycles, read_frames_with_log_time

pytestmark = pytest.mark.interop

KINDS = ["lockstep", "realtime"]
US = 1e-6


def _summary_counts(path: Path) -> dict[str, int]:
    """Messages per channel, as this package's own reader of the log counts them."""
    info = inspect(path)
    assert not info.truncated and not info.undecodable, info.describe()
    return {t: n for t, n in info.channels.items() if n}


@pytest.mark.parametrize("kind", KINDS)
def test_foxglove_indexed_reader_decodes_every_message(
    node_dir: Path, drive_logs: dict[str, Path], kind: str
) -> None:
    """@mcap/core McapIndexedReader (the Foxglove app's reader of an indexed file) + each
    channel's Protobuf schema through protobufjs: every message, 0 errors, the counts of the
    file's statistics record and of the log."""
    log = drive_logs[kind]
    got = json.loads(run_node(node_dir, "read_mcap.mjs", str(log)))
    assert got["errors"] == 0, got["first_error"]
    assert got["fields_json_bad"] == 0  # every /events fields_json parses as a JSON object
    want = _summary_counts(log)
    assert got["messages"] == want
    assert got["statistics"] == want
    decoded = {f"/can/decoded/{m}" for m in DECODED}
    assert set(want) == {"/can/rx", "/can/tx", "/control/cycle", "/events", "/status"} | decoded
    cycle = got["sample"]["/control/cycle"]
    assert len(cycle["current"]) == 4 and "mode" in cycle
    amp = got["sample"]["/can/decoded/AMPLIFIER_STATUS"]
    assert set(amp) >= {"AMP_CurrentFL", "AMP_Counter", "AMP_CRC"}  # zeros too: presence


@pytest.mark.parametrize("kind", KINDS)
def test_python_mcap_protobuf_route_decodes_every_message(
    drive_logs: dict[str, Path], kind: str
) -> None:
    """The README's Python route: ``mcap``'s reader with mcap-protobuf-support's decoder."""
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    log = drive_logs[kind]
    counts: Counter[str] = Counter()
    with open(log, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        for _schema, channel, _message, decoded in reader.iter_decoded_messages():
            assert decoded is not None
            if channel.topic == "/events":
                assert isinstance(json.loads(decoded.fields_json), dict)
            counts[channel.topic] += 1
        stats = {
            summary.channels[c].topic: n
            for c, n in summary.statistics.channel_message_counts.items()
            if n
        }
    assert dict(counts) == stats == _summary_counts(log)


def _own_times(log: Path) -> list[tuple[float, int, str]]:
    """(time [s], id, direction) of every frame at its own time (bus timestamp, or a sent
    frame's MCAP log time), in time order."""
    rows = []
    for fr, log_ns in read_frames_with_log_time(log):
        assert log_ns is not None
        t = fr.timestamp if fr.timestamp > 0 else log_ns / 1e9
        rows.append((t, fr.arbitration_id, fr.direction))
    rows.sort(key=lambda r: r[0])
    return rows


@pytest.mark.parametrize("fmt", ["candump", "asc", "blf", "csv"])
@pytest.mark.parametrize("kind", KINDS)
def test_exports_read_back_by_python_can_at_each_frames_time(
    tmp_path: Path, drive_logs: dict[str, Path], kind: str, fmt: str
) -> None:
    """``semiactive log export`` read by python-can's own readers (``can.LogReader``): every
    frame, each within 1 us of its recorded time (ASC keeps times relative to its start)."""
    log = drive_logs[kind]
    out = tmp_path / f"drive{FORMATS[fmt]}"
    proc = semiactive("log", "export", str(log), "--format", fmt, "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    want = _own_times(log)
    back = [m for m in can.LogReader(str(out)) if not m.is_error_frame]
    assert len(back) == len(want) > 1000
    assert [m.arbitration_id for m in back] == [w[1] for w in want]
    if fmt != "csv":  # python-can's CSV has no direction column
        assert ["rx" if m.is_rx else "tx" for m in back] == [w[2] for w in want]
    relative = fmt == "asc"
    t0, b0 = (want[0][0], back[0].timestamp) if relative else (0.0, 0.0)
    worst = max(abs((m.timestamp - b0) - (w[0] - t0)) for m, w in zip(back, want, strict=True))
    print(f"{kind} {fmt}: {len(back)} frames, worst time error {worst * 1e6:.3f} us")
    assert worst <= US * (2.0 if relative else 1.0) + 1e-9, f"{worst * 1e6:.3f} us"


CANPLAYER_LINE = re.compile(r"^\((\d+)\.(\d{6}|\d{9})\) (\S+) (\S+)(?: ([RT]))?$")
"""What canplayer parses (can-utils canplayer.c): ``(sec.usec) IFACE FRAME`` with 6 or 9
decimals (``sscanf("(%llu.%llu) %21s %6299s")``), anything after the frame ignored."""


def _can_socket_works() -> bool:
    try:
        socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()
    except (OSError, AttributeError):
        return False
    return True


@pytest.mark.parametrize("kind", KINDS)
def test_candump_export_follows_canplayers_rules(
    tmp_path: Path, drive_logs: dict[str, Path], kind: str
) -> None:
    """Every line of a candump export is one canplayer replays: its timestamp format and an
    interface name shorter than IFNAMSIZ (16; canplayer stops at the first longer one). Where
    canplayer is installed and this kernel has SocketCAN, canplayer itself prints the file
    (``stdout=IFACE``: no interface needed, but canplayer always opens a CAN socket)."""
    out = tmp_path / "drive.log"
    proc = semiactive(
        "log", "export", str(drive_logs[kind]), "--format", "candump", "--out", str(out)
    )
    assert proc.returncode == 0, proc.stderr
    lines = out.read_text().splitlines()
    ifaces = set()
    for line in lines:
        m = CANPLAYER_LINE.match(line)
        assert m is not None, line
        ifaces.add(m.group(3))
    assert ifaces == {"can0"}  # a virtual-bus (HIL) recording: no interface name of its own
    assert all(0 < len(i) < IFNAMSIZ for i in ifaces)
    canplayer = shutil.which("canplayer")
    if canplayer is None or not _can_socket_works():
        return  # the rule above is what canplayer checks; nothing more to run here
    played = subprocess.run(
        [canplayer, "-t", "-I", str(out), "stdout=can0"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert played.returncode == 0, played.stderr
    assert played.stdout.splitlines() == lines


def test_the_live_view_read_by_the_ws_protocol_client(node_dir: Path, tmp_path: Path) -> None:
    """@foxglove/ws-protocol's FoxgloveClient (subprotocol foxglove.websocket.v1) subscribes to
    every channel of ``run --live`` and decodes every message with the advertised schemas."""
    from semiactive.config import builtin_config_path, load_config
    from semiactive.daemon.decoded import DecodedSignals
    from semiactive.daemon.live import LiveAddress, LiveView
    from semiactive.firmware_interface.codec import load_database
    from semiactive.hil.inprocess import run_virtual
    from semiactive.hil_sim.node_cli import shortened
    from semiactive.hil_sim.scenario import load_scenario

    decoded = DecodedSignals(load_database(), DECODED)
    live = LiveView(
        LiveAddress("127.0.0.1", 0),
        control_rate_hz=1000.0,
        cycle_rate_hz=100.0,
        decoded=decoded,
    )
    topics = {"/can/rx", "/can/tx", "/control/cycle", "/events", "/status", *decoded.channels}
    procs: list[subprocess.Popen[str]] = []
    subscribed = threading.Event()
    lines: list[str] = []

    def client() -> None:
        import os
        import time

        while live.port is None:
            time.sleep(0.01)
        proc = subprocess.Popen(
            [
                "node",
                str(HERE / "live_client.mjs"),
                f"ws://127.0.0.1:{live.port}",
                "120",
                str(len(topics)),
            ],
            env={**os.environ, "INTEROP_NODE_DIR": str(node_dir)},
            stdout=subprocess.PIPE,
            text=True,
        )
        procs.append(proc)
        assert proc.stdout is not None
        for line in proc.stdout:
            lines.append(line)
            if line.startswith("SUBSCRIBED"):
                subscribed.set()
        subscribed.set()

    th = threading.Thread(target=client, daemon=True)
    th.start()
    cfg = load_config(builtin_config_path())
    scenario = shortened(load_scenario(ROOT / "scenarios" / "faults" / "dropout.yaml"), 1.0)
    run = run_virtual(
        cfg, scenario, "adaptive", tmp_path / "hil", lockstep=True, live=live,
        progress=lambda _text: subscribed.wait(120),
    )  # fmt: skip
    th.join(120)
    assert procs and procs[0].wait(30) == 0
    got: dict[str, Any] = json.loads(lines[-1])
    assert got["subprotocol"] == "foxglove.websocket.v1"
    assert got["errors"] == 0, got["first_error"]
    assert set(got["channels"]) == topics and set(got["messages"]) == topics
    speed = got["sample"]["/can/decoded/VEHICLE_SPEED"]["SPD_Speed"]
    assert speed == pytest.approx(10.0, abs=0.01)  # the scenario's speed [m/s]
    cycles = got["cycles"]
    assert len(cycles) > 20 and all(c % 10 == 0 for c in cycles)
    assert all(b - a == 10 for a, b in itertools.pairwise(cycles))
    logged = {c["cycle"] for c in read_cycles(run.log_files[0])}
    assert set(cycles) <= logged
    assert got["messages"]["/can/rx"] > 5 * len(cycles)
    assert run.daemon["live"]["dropped"] == 0


@pytest.mark.parametrize("kind", KINDS)
def test_python_can_tools_take_a_drive_log(
    tmp_path: Path, drive_logs: dict[str, Path], kind: str
) -> None:
    """``python -m can.logconvert drive.mcap drive.blf`` through the installed entry points
    (semiactive.logtools.pycan): every frame (error frames too), each at its own time."""
    import sys
    from importlib.metadata import entry_points

    eps = {ep.name for ep in entry_points(group="can.io.message_reader")}
    assert ".mcap" in eps, "the package's entry points are not installed: pip install -e ."
    log = drive_logs[kind]
    out = tmp_path / "drive.blf"
    proc = subprocess.run(
        [sys.executable, "-m", "can.logconvert", str(log), str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    back = list(can.LogReader(str(out)))
    want = []
    for fr, log_ns in read_frames_with_log_time(log, include_error_frames=True):
        assert log_ns is not None
        want.append((fr.timestamp if fr.timestamp > 0 else log_ns / 1e9, fr.arbitration_id))
    want.sort(key=lambda w: w[0])
    assert [m.arbitration_id for m in back] == [w[1] for w in want]
    worst = max(abs(m.timestamp - w[0]) for m, w in zip(back, want, strict=True))
    assert worst <= US, f"{worst * 1e6:.3f} us"


def test_can_player_replays_a_drive_log(drive_logs: dict[str, Path]) -> None:
    """``python -m can.player`` (python-can's replay in recorded time) takes a drive log
    through the entry points: every frame sent, in time order (-v prints each)."""
    import sys

    log = drive_logs["realtime"]
    proc = subprocess.run(
        [sys.executable, "-m", "can.player", "-i", "virtual", "-c", "interop", "-v", str(log)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    printed = [line for line in proc.stdout.splitlines() if line.startswith("Timestamp:")]
    frames = list(read_frames_with_log_time(log, include_error_frames=True))
    assert len(printed) == len(frames) > 1000
    times = [float(line.split()[1]) for line in printed]
    assert times == sorted(times)
