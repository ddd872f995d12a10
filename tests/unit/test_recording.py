"""The recording format: what is written is read back whole; bad files give one clear error."""

from __future__ import annotations

from pathlib import Path

import can
import pytest

from semiactive.recording import (
    McapRecorder,
    RecordingError,
    read_cycles,
    read_events,
    read_frames,
    read_metadata,
)


def _write(path: Path, n: int = 2000) -> None:
    rec = McapRecorder(path, {"vehicle": "test"}, chunk_size=4096)
    for i in range(n):
        rec.frame("rx", i * 1e-3, 0x100 + i % 3, bytes([i % 256]) * 8)
        rec.message("tx", can.Message(arbitration_id=0x200, data=b"\x01\x02", timestamp=i * 1e-3))
        rec.cycle({"cycle": i, "mode": "ACTIVE"}, log_time_ns=i * 1_000_000)
    rec.event("mode", "WAIT_SENSORS -> ACTIVE", log_time_ns=5, reason="sensors valid")
    rec.close()
    rec.close()  # idempotent


def test_round_trip(tmp_path: Path) -> None:
    f = tmp_path / "run.mcap"
    _write(f)
    frames = list(read_frames(f))
    assert len(frames) == 4000
    rx = [fr for fr in frames if fr.direction == "rx"]
    assert rx[5].arbitration_id == 0x102 and rx[5].data == bytes([5]) * 8
    assert rx[5].timestamp == pytest.approx(5e-3)
    assert len(list(read_frames(f, directions=["tx"]))) == 2000
    cycles = list(read_cycles(f))
    assert [c["cycle"] for c in cycles] == list(range(2000))
    assert cycles[3]["log_time_ns"] == 3_000_000
    (event,) = read_events(f)
    assert event["reason"] == "sensors valid"
    assert read_metadata(f)["vehicle"] == "test"


def test_truncated_file_is_an_error_unless_allowed(tmp_path: Path) -> None:
    f = tmp_path / "run.mcap"
    _write(f)
    data = f.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(RecordingError, match=r"cut\.mcap: truncated MCAP"):
        list(read_frames(cut))
    partial = list(read_frames(cut, allow_truncated=True))
    assert 0 < len(partial) < 4000
    # what is read is a prefix of what was written, nothing garbled
    assert [fr.timestamp for fr in partial] == [
        fr.timestamp for fr in list(read_frames(f))[: len(partial)]
    ]


@pytest.mark.parametrize(
    ("content", "message"),
    [(b"", "empty file"), (b"not an mcap at all" * 10, "not an MCAP file")],
)
def test_bad_files(tmp_path: Path, content: bytes, message: str) -> None:
    f = tmp_path / "bad.mcap"
    f.write_bytes(content)
    with pytest.raises(RecordingError, match=message):
        list(read_frames(f))


def test_corrupted_chunk(tmp_path: Path) -> None:
    f = tmp_path / "run.mcap"
    _write(f)
    data = bytearray(f.read_bytes())
    mid = len(data) // 3
    data[mid : mid + 64] = b"\xff" * 64
    f.write_bytes(bytes(data))
    with pytest.raises(RecordingError, match=r"run\.mcap: (corrupted|truncated) MCAP"):
        list(read_frames(f))


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(RecordingError, match="file not found"):
        list(read_frames(tmp_path / "none.mcap"))


def test_candump_log(tmp_path: Path) -> None:
    f = tmp_path / "run.log"
    with can.Logger(str(f)) as log:  # type: ignore[attr-defined]
        for i in range(10):
            log(can.Message(arbitration_id=0x123, data=bytes([i]), timestamp=1.0 + i * 0.01))
    frames = list(read_frames(f))
    assert [fr.data for fr in frames] == [bytes([i]) for i in range(10)]
    assert frames[0].arbitration_id == 0x123


def test_corrupted_candump_log(tmp_path: Path) -> None:
    f = tmp_path / "bad.log"
    f.write_text("(1.0) vcan0 123#zz\n")
    with pytest.raises(RecordingError, match=r"bad\.log"):
        list(read_frames(f))
