"""``semiactive dbc decode``: candump text in, signals and the counter/CRC verdict out."""

from __future__ import annotations

import io
import json
from pathlib import Path

import pytest

from semiactive.cli import main
from semiactive.firmware_interface.codec import FrameEncoder, load_database
from semiactive.firmware_interface.decode import run_decode
from semiactive.firmware_interface.frames import ImuSample


def _imu_lines(n: int) -> list[str]:
    enc = FrameEncoder(load_database())
    lines = []
    for i in range(n):
        msg = enc.encode(ImuSample(0.5 * i, 0.01, -0.02), timestamp=100.0 + i * 0.002)
        lines.append(
            f"({msg.timestamp:.6f}) vcan0 {msg.arbitration_id:03X}#{msg.data.hex().upper()}"
        )
    return lines


def test_signals_and_verdicts() -> None:
    lines = _imu_lines(4)
    bad_crc = lines[1][:-2] + f"{int(lines[1][-2:], 16) ^ 0x01:02X}"
    text = "\n".join(
        [
            lines[0],
            "DROPCOUNT: dropped 7 CAN frames on 'vcan0' socket (total drops 7)",
            bad_crc,  # payload changed: the CRC no longer matches
            lines[2],
            lines[2],  # the same frame again: counter repeat
            "(100.01) vcan0 7FF#00",  # not in the matrix
        ]
    )
    out = io.StringIO()
    verdicts, reader = run_decode(io.StringIO(text), load_database(), out, as_json=True)
    rows = [json.loads(line) for line in out.getvalue().splitlines()]
    assert [r["verdict"] for r in rows] == ["ok", "crc", "ok", "counter_repeat", "unknown_id"]
    assert rows[0]["name"] == "IMU" and rows[0]["signals"]["IMU_HeaveAccel"] == 0.0
    assert rows[2]["signals"]["IMU_HeaveAccel"] == pytest.approx(1.0, abs=0.01)
    assert rows[4]["name"] is None
    assert verdicts["ok"] == 2 and reader.dropped_frames == 7 and reader.skipped_lines == 1


def test_cli_reads_stdin_and_files(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    lines = _imu_lines(3)
    monkeypatch.setattr("sys.stdin", io.StringIO("\n".join(lines) + "\n"))
    assert main(["dbc", "decode"]) == 0
    cap = capsys.readouterr()
    assert cap.out.count("IMU(") == 3 and "IMU_HeaveAccel: 1 m/s^2" in cap.out
    assert cap.out.count(") [ok]") == 3
    assert "3 frames (3 ok)" in cap.err
    # the screen format of plain candump, one line per frame
    f = tmp_path / "screen.txt"
    data = lines[0].split("#")[1]
    f.write_text("  vcan0  030   [7]  " + " ".join(data[i : i + 2] for i in range(0, 14, 2)) + "\n")
    assert main(["dbc", "decode", str(f), "--single-line"]) == 0
    out = capsys.readouterr().out.strip()
    assert out.startswith("vcan0  030   [7]") and out.endswith("[ok]") and "IMU(" in out


def test_bad_inputs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text = tmp_path / "notes.txt"
    text.write_text("just some notes\n")
    for argv, message in [
        (["dbc", "decode", str(tmp_path / "none.log")], "file not found"),
        (["dbc", "decode", str(tmp_path)], "is a directory"),
        (["dbc", "decode", str(text)], "no candump frame"),
        (["dbc", "decode", str(text), "--dbc", str(tmp_path / "x.dbc")], "DBC file not found"),
    ]:
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert message in err and len(err.strip().splitlines()) == 1, err


def test_the_text_output_gives_every_frame_its_verdict() -> None:
    """Error frames, unknown and extended ids and remote frames end in their verdict like any
    other frame, as --json has it (issue 22 item 5: they printed none)."""
    text = "\n".join(
        [
            "(100.000000) vcan0 20000080#0000000000000000",  # error frame, class 0x80
            "(100.001000) vcan0 7FF#00",  # not in the matrix
            "(100.002000) vcan0 1ABCDE00#0102",  # extended id
            "(100.003000) vcan0 030#R",  # remote frame of IMU
        ]
    )
    for single_line in (False, True):
        out = io.StringIO()
        run_decode(io.StringIO(text), load_database(), out, single_line=single_line)
        lines = out.getvalue().splitlines()
        assert lines == [
            "(100.000000) vcan0 20000080#0000000000000000 :: error frame (error class 0x80) "
            "[error_frame]",
            "(100.001000) vcan0 7FF#00 :: Unknown frame id 2047 (0x7ff) [unknown_id]",
            "(100.002000) vcan0 1ABCDE00#0102 :: Unknown frame id 448585216 (0x1abcde00, "
            "extended) [extended_id]",
            "(100.003000) vcan0 030#R :: IMU: remote frame (0 bytes requested) [remote_frame]",
        ]
