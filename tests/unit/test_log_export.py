"""``semiactive log export``: write -> read gives the same frames, for every format."""

from __future__ import annotations

from pathlib import Path

import pytest

from semiactive.cli import main
from semiactive.logtools.export import FORMATS, export_file
from semiactive.recording import McapRecorder, RecordedFrame, read_frames

ROOT = Path(__file__).resolve().parents[2]
HIL_LOG = ROOT / "tests" / "data" / "replay_lockstep.mcap"

KEEPS_FD = {"candump", "asc", "blf"}
KEEPS_DIRECTION = {"candump", "asc", "blf"}
"""python-can's CSV has no FD flag and no direction column."""


def _synthetic(path: Path) -> None:
    rec = McapRecorder(path, {"bus": "socketcan:vcan3"}, chunk_size=2048)
    for i in range(200):
        t = 1765770000.0 + i * 1e-3
        rec.frame("rx", t, 0x030, bytes([i % 256, 1, 2, 3, 4, 5, 6]))
        rec.frame("rx", t + 1e-4, 0x1ABCDE0 + i % 5, bytes([i % 7] * (i % 9)), is_extended=True)
        rec.frame("tx", t + 2e-4, 0x020, bytes(range(8)))
        if i % 10 == 0:
            rec.frame("rx", t + 3e-4, 0x123, bytes(range(16)), is_fd=True)
    rec.close()


def _key(fr: RecordedFrame, fmt: str) -> tuple[object, ...]:
    return (
        fr.arbitration_id,
        fr.data,
        fr.is_extended,
        fr.is_fd if fmt in KEEPS_FD else None,
        fr.direction if fmt in KEEPS_DIRECTION else None,
    )


@pytest.mark.parametrize("fmt", sorted(FORMATS))
@pytest.mark.parametrize("source", ["synthetic", "hil"])
def test_round_trip(tmp_path: Path, fmt: str, source: str) -> None:
    src = tmp_path / "run.mcap"
    if source == "synthetic":
        _synthetic(src)
    else:
        src = HIL_LOG
    out, n = export_file(src, fmt, tmp_path / f"out{FORMATS[fmt]}")
    written = list(read_frames(src))
    back = list(read_frames(out))
    assert n == len(written) == len(back) > 0
    assert [_key(f, fmt) for f in back] == [_key(f, fmt) for f in written]
    # times: relative to the first frame (ASC keeps only those), to the format's microsecond;
    # a sent frame without a timestamp of its own carries the one of the frame before it
    expected, last = [], 0.0
    for f in written:
        last = max(last, f.timestamp if f.timestamp > 0 else last)
        expected.append(last)
    t0, b0 = expected[0], back[0].timestamp
    for want, got in zip(expected, back, strict=True):
        assert got.timestamp - b0 == pytest.approx(want - t0, abs=2e-6)


def test_cli_candump_export_default_name_and_channel(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    src = tmp_path / "drive.mcap"
    _synthetic(src)
    assert main(["log", "export", str(src), "--format", "candump"]) == 0
    out = tmp_path / "drive.log"
    first = out.read_text().splitlines()[0]
    assert first.startswith("(1765770000.000000) vcan3 030#00010203040506 R")
    assert "-> " + str(out) in capsys.readouterr().err


def test_bad_inputs_write_nothing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = tmp_path / "drive.mcap"
    _synthetic(src)
    existing = tmp_path / "drive.blf"
    existing.write_bytes(b"keep")
    cut = tmp_path / "cut.mcap"
    data = src.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    cases = [
        (["log", "export", str(src), "--format", "blf"], "exists (--force"),
        (["log", "export", str(tmp_path / "none.mcap"), "--format", "csv"], "file not found"),
        (["log", "export", str(cut), "--format", "csv"], "cut.mcap"),
        (["log", "export", str(src), "--format", "csv", "--out", str(tmp_path)], "directory"),
        (["log", "export", str(src), "--format", "csv", "--out", str(src)], "input file"),
        (
            ["log", "export", str(src), "--format", "csv", "--out", str(tmp_path / "x" / "a.csv")],
            "does not exist",
        ),
    ]
    before = sorted(p.name for p in tmp_path.iterdir())
    for argv, message in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert message in err and len(err.strip().splitlines()) == 1, err
    assert sorted(p.name for p in tmp_path.iterdir()) == before
    assert existing.read_bytes() == b"keep"
    # --force replaces; --allow-truncated exports what the cut file holds
    assert main(["log", "export", str(src), "--format", "blf", "--force"]) == 0
    assert len(list(read_frames(existing))) == len(list(read_frames(src)))
    assert main(["log", "export", str(cut), "--format", "csv", "--allow-truncated"]) == 0
    assert 0 < len(list(read_frames(tmp_path / "cut.csv"))) < len(list(read_frames(src)))


DASH_D = """\
(1765770000.000100) vcan0 101#0102030405060708
DROPCOUNT: dropped 3 CAN frames on 'vcan0' socket (total drops 3)
(1765770000.000200) vcan0 1ABCDEF0#AABB
(1765770000.000300) vcan0 102#R4
(1765770000.000400) vcan0 103##1DEADBEEF00112233445566778899AABB
(1765770000.000500) vcan0 104#11 T
"""


@pytest.mark.parametrize("fmt", ["asc", "blf"])
def test_a_candump_dash_d_log_converts(tmp_path: Path, fmt: str) -> None:
    # candump -d text (DROPCOUNT lines) to Vector formats: remote, FD (BRS) and tx frames kept
    src = tmp_path / "d.log"
    src.write_text(DASH_D)
    out, n = export_file(src, fmt)
    assert out == tmp_path / f"d.{fmt}" and n == 5
    back = list(read_frames(out))
    assert [f.arbitration_id for f in back] == [0x101, 0x1ABCDEF0, 0x102, 0x103, 0x104]
    assert back[2].is_remote and back[2].length == 4
    assert back[3].is_fd and back[3].bitrate_switch and len(back[3].data) == 16
    assert [f.direction for f in back] == ["rx", "rx", "rx", "rx", "tx"]
