"""python-can plugin (issue 22 item 7): ``can.LogReader`` / ``can.Logger`` take ``.mcap`` through
python-can's entry points, so ``can.logconvert`` and ``can.player`` work on drive logs.

The entry points exist once the package is installed from this checkout; where the installed
metadata is older, the tests hand python-can the ones pyproject.toml declares (the same lookup
python-can does, ``read_entry_points``)."""

from __future__ import annotations

import sys
import tomllib
from pathlib import Path

import can
import can.io.logger
import can.io.player
import pytest
from can.io.generic import MessageReader, MessageWriter

from semiactive.logtools.pycan import McapReader, McapWriter
from semiactive.recording import McapRecorder, read_frames

ROOT = Path(__file__).resolve().parents[2]
GROUPS = {"can.io.message_reader": McapReader, "can.io.message_writer": McapWriter}


def _declared() -> dict[str, dict[str, str]]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    return {g: dict(project["entry-points"][g]) for g in GROUPS}


def test_pyproject_declares_the_plugins() -> None:
    from can._entry_points import _EntryPoint

    for group, cls in GROUPS.items():
        eps = _declared()[group]
        assert list(eps) == [".mcap"]
        module, _, attr = eps[".mcap"].partition(":")
        assert _EntryPoint(".mcap", module, attr).load() is cls
    assert issubclass(McapReader, MessageReader) and issubclass(McapWriter, MessageWriter)


@pytest.fixture(autouse=True)
def entry_points(monkeypatch: pytest.MonkeyPatch) -> None:
    """python-can's entry point lookup, with pyproject's declarations where the installed
    metadata lacks them."""
    from can._entry_points import _EntryPoint, read_entry_points

    declared = _declared()

    def lookup(group: str) -> list[_EntryPoint]:
        found = read_entry_points(group)
        if group in declared and not any(ep.key == ".mcap" for ep in found):
            for key, value in declared[group].items():
                module, _, attr = value.partition(":")
                found.append(_EntryPoint(key, module, attr))
        return found

    monkeypatch.setattr(can.io.player, "read_entry_points", lookup)
    monkeypatch.setattr(can.io.logger, "read_entry_points", lookup)
    monkeypatch.delitem(can.io.player.MESSAGE_READERS, ".mcap", raising=False)
    monkeypatch.delitem(can.io.logger.MESSAGE_WRITERS, ".mcap", raising=False)


def _drive(path: Path) -> list[tuple[float, int]]:
    """A small recording: sent frames without a bus timestamp (their log time is theirs),
    received ones with flags; returns (time, id) in time order."""
    rec = McapRecorder(path, {"bus": "socketcan:vcan0"})
    want = []
    for i in range(20):
        t_ns = 1_765_770_000_000_000_000 + i * 1_000_000
        rec.frame("tx", 0.0, 0x020, bytes(8), log_time_ns=t_ns)
        want.append((t_ns / 1e9, 0x020))
        bus = (t_ns + 300_000) / 1e9
        rec.frame("rx", bus, 0x1ABCDE0, b"\x01\x02", is_extended=True, log_time_ns=t_ns + 400_000)
        want.append((bus, 0x1ABCDE0))
    rec.frame("rx", 1_765_770_000.5, 0x123, bytes(16), is_fd=True, bitrate_switch=True)
    want.append((1_765_770_000.5, 0x123))
    rec.frame("rx", 1_765_770_000.6, 0x030, b"", is_remote=True, dlc=7)
    want.append((1_765_770_000.6, 0x030))
    rec.close()
    return sorted(want)


def test_log_reader_reads_a_drive_log(tmp_path: Path) -> None:
    src = tmp_path / "drive.mcap"
    want = _drive(src)
    with can.LogReader(str(src)) as reader:
        assert isinstance(reader, McapReader)
        msgs = list(reader)
    assert [m.arbitration_id for m in msgs] == [w[1] for w in want]
    assert [m.timestamp for m in msgs] == pytest.approx([w[0] for w in want], abs=1e-9)
    assert {m.channel for m in msgs} == {"vcan0"}
    assert [m.is_rx for m in msgs[:2]] == [False, True] and msgs[1].is_extended_id
    fd = next(m for m in msgs if m.arbitration_id == 0x123)
    assert fd.is_fd and fd.bitrate_switch and len(fd.data) == 16
    rtr = next(m for m in msgs if m.arbitration_id == 0x030)
    assert rtr.is_remote_frame and rtr.dlc == 7


def test_logger_writes_a_recording_the_readers_read(tmp_path: Path) -> None:
    out = tmp_path / "out.mcap"
    sent = [
        can.Message(timestamp=100.0 + i * 1e-3, arbitration_id=0x30 + i % 3, data=bytes([i] * 8),
                    is_rx=i % 2 == 0)
        for i in range(30)
    ]  # fmt: skip
    with can.Logger(str(out)) as logger:
        assert isinstance(logger, McapWriter)
        for m in sent:
            logger(m)
        assert logger.file_size() >= 0
    frames = list(read_frames(out))
    assert [(f.timestamp, f.arbitration_id, f.data) for f in frames] == [
        (m.timestamp, m.arbitration_id, bytes(m.data)) for m in sent
    ]
    assert [f.direction for f in frames] == ["rx" if m.is_rx else "tx" for m in sent]
    back = list(can.LogReader(str(out)))
    assert [m.timestamp for m in back] == [m.timestamp for m in sent]


def test_logconvert_turns_a_drive_log_into_asc_and_back(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from can import logconvert

    src = tmp_path / "drive.mcap"
    want = _drive(src)
    for a, b in ((src, tmp_path / "drive.blf"), (tmp_path / "drive.blf", tmp_path / "again.mcap")):
        monkeypatch.setattr(sys, "argv", ["can.logconvert", str(a), str(b)])
        logconvert.main()
    back = list(can.LogReader(str(tmp_path / "again.mcap")))
    assert [m.arbitration_id for m in back] == [w[1] for w in want]
    assert [m.timestamp for m in back] == pytest.approx([w[0] for w in want], abs=1e-6)


def test_a_file_object_is_refused_clearly(tmp_path: Path) -> None:
    with pytest.raises(TypeError, match="takes a file name"):
        McapReader(open(__file__, "rb"))  # noqa: SIM115
