"""``semiactive log export``: write -> read gives the same frames, for every format."""

from __future__ import annotations

from pathlib import Path

import pytest

from semiactive.cli import main
from semiactive.logtools.export import FORMATS, default_channel, export_file, interface_name_ok
from semiactive.recording import (
    McapRecorder,
    RecordedFrame,
    read_frames,
    read_frames_with_log_time,
)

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
    # each frame at its own time: the bus timestamp, or a sent frame's MCAP log time
    timed = [
        (f.timestamp if f.timestamp > 0 else log_ns / 1e9, f)
        for f, log_ns in read_frames_with_log_time(src)
    ]
    timed.sort(key=lambda p: p[0])  # written in time order (stable: the log's order on ties)
    assert [_key(f, fmt) for f in back] == [_key(f, fmt) for _, f in timed]
    t0, b0 = timed[0][0], back[0].timestamp
    for (want, _), got in zip(timed, back, strict=True):
        assert got.timestamp - b0 == pytest.approx(want - t0, abs=1.001e-6)


@pytest.mark.parametrize("fmt", ["candump", "blf", "csv"])
def test_sent_frames_keep_their_own_log_time(tmp_path: Path, fmt: str) -> None:
    """A timer-triggered daemon logs its sent frames with bus timestamp 0 and their own MCAP
    log time; with no received frame first they were all exported at 0.000000, elsewhere at
    the time of the last received frame (issue 22 item 3)."""
    src = tmp_path / "timer.mcap"
    rec = McapRecorder(src, {"bus": "socketcan:can0"})
    t0_ns = 1_765_770_000_123_456_789
    want = []
    for i in range(50):
        t = t0_ns + i * 1_000_317  # a sent command every ~1 ms, first
        rec.frame("tx", 0.0, 0x020, bytes(8), log_time_ns=t)
        want.append(t / 1e9)
        if i % 10 == 9:  # now and then a received frame, stamped by the kernel before
            bus = (t + 400_000) / 1e9
            rec.frame("rx", bus, 0x030, bytes(7), log_time_ns=t + 500_000)
            want.append(bus)
    rec.close()
    out, n = export_file(src, fmt, tmp_path / f"out{FORMATS[fmt]}")
    back = [f.timestamp for f in read_frames(out)]
    assert n == len(back) == len(want) == 55
    assert back == pytest.approx(sorted(want), abs=1.001e-6)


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


def test_hil_logs_export_interface_names_canplayer_takes(tmp_path: Path) -> None:
    """canplayer refuses a log interface name of 16 characters or more (IFNAMSIZ, can-utils
    canplayer.c): a HIL (virtual bus) recording exports as can0, a SocketCAN one keeps its
    interface, and --can-channel takes only names canplayer takes (issue 22 item 6)."""
    for bus, want in [
        ("virtual:hil-1234567-98765432101234", "can0"),
        ("socketcan:vcan0", "vcan0"),
        ("socketcan:a-sixteen-chars-x", "can0"),
        ("", "can0"),
    ]:
        assert default_channel(bus) == want, bus
    for name, ok in [
        ("can0", True),
        ("x" * 15, True),
        ("x" * 16, False),
        ("", False),
        ("can 0", False),
        ("a/b", False),
        ("a:b", False),
        ("..", False),
    ]:
        assert interface_name_ok(name) is ok, name
    src = tmp_path / "hil.mcap"
    rec = McapRecorder(src, {"bus": "virtual:hil-1234567-98765432101234"})
    rec.frame("rx", 1765770000.5, 0x030, bytes(7))
    rec.close()
    assert main(["log", "export", str(src), "--format", "candump"]) == 0
    line = (tmp_path / "hil.log").read_text().split()
    assert line[1] == "can0" and interface_name_ok(line[1])
    bad = tmp_path / "bad.log"
    assert (
        main(
            [
                "log",
                "export",
                str(src),
                "--format",
                "candump",
                "--out",
                str(bad),
                "--can-channel",
                "a-name-of-16-chr",
            ]
        )
        == 2
    )
    assert not bad.exists()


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
        (
            ["log", "export", str(src), "--format", "csv", "--out", str(src)],
            "refusing to overwrite an input",
        ),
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
