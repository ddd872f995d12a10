"""candump text: every line shape candump writes, DROPCOUNT lines (candump -d) skipped/counted."""

from __future__ import annotations

import io
from pathlib import Path

import can
import pytest

from semiactive.candump import CandumpReader, parse_line
from semiactive.recording import read_frames

DASH_D_LOG = """\
(1765770000.000100) vcan0 101#0102030405060708
DROPCOUNT: dropped 3 CAN frames on 'vcan0' socket (total drops 3)
(1765770000.000200) vcan0 1ABCDEF0#AABB
(1765770000.000300) vcan0 102#R
DROPCOUNT: dropped 2 CAN frames on 'vcan0' socket (total drops 5)
(1765770000.000400) vcan0 103##1DEADBEEF00112233445566778899AABB
(1765770000.000500) vcan0 104#11 T
"""


def test_python_can_fails_on_dropcount_lines(tmp_path: Path) -> None:
    # why the project has its own reader: python-can's stops at the first DROPCOUNT line
    f = tmp_path / "d.log"
    f.write_text(DASH_D_LOG)
    with pytest.raises(ValueError, match="too many values to unpack"):
        list(can.CanutilsLogReader(str(f)))


def test_dropcount_lines_are_skipped_and_counted() -> None:
    reader = CandumpReader(io.StringIO(DASH_D_LOG))
    msgs = list(reader)
    assert [m.arbitration_id for m in msgs] == [0x101, 0x1ABCDEF0, 0x102, 0x103, 0x104]
    assert reader.skipped_lines == 2 and reader.dropcount_lines == 2
    assert reader.dropped_frames == 5
    assert "2 DROPCOUNT lines: 5 frames dropped" in reader.describe_skipped()
    std, ext, rtr, fd, tx = msgs
    assert std.data == bytes(range(1, 9)) and not std.is_extended_id
    assert ext.is_extended_id and ext.data == b"\xaa\xbb"
    assert rtr.is_remote_frame
    assert fd.is_fd and fd.bitrate_switch and len(fd.data) == 16
    assert not tx.is_rx and tx.data == b"\x11"


def test_read_frames_reads_a_dash_d_log(tmp_path: Path) -> None:
    f = tmp_path / "d.log"
    f.write_text(DASH_D_LOG)
    frames = list(read_frames(f))
    assert [fr.arbitration_id for fr in frames] == [0x101, 0x1ABCDEF0, 0x102, 0x103, 0x104]
    assert [fr.direction for fr in frames] == ["rx", "rx", "rx", "rx", "tx"]
    assert frames[2].is_remote and frames[3].is_fd
    assert frames[0].timestamp == pytest.approx(1765770000.0001)
    assert len(list(read_frames(f, directions=["tx"]))) == 1


@pytest.mark.parametrize(
    ("line", "can_id", "data"),
    [
        ("  vcan0  123   [4]  DE AD BE EF", 0x123, b"\xde\xad\xbe\xef"),
        ("(1765770000.123456)  vcan0  12345678   [2]  01 02", 0x12345678, b"\x01\x02"),
        ("  vcan0  123   [2]  41 42   'AB'", 0x123, b"AB"),
        ("  vcan0  123   [0]", 0x123, b""),
    ],
)
def test_screen_format(line: str, can_id: int, data: bytes) -> None:
    msg = parse_line(line)
    assert msg is not None and msg.arbitration_id == can_id and bytes(msg.data) == data


@pytest.mark.parametrize(
    "line",
    [
        "DROPCOUNT: dropped 1 CAN frame on 'vcan0' socket (total drops 1)",
        "(1.0) vcan0 123#ABC",  # odd number of hex digits
        "(1.0) vcan0 123#0011223344556677889",  # odd
        "(1.0) vcan0 123#001122334455667788",  # 9 bytes on classic CAN
        "  vcan0  123   [4]  DE AD",  # fewer bytes than the DLC
        "hello world",
    ],
)
def test_not_frames(line: str) -> None:
    assert parse_line(line) is None
