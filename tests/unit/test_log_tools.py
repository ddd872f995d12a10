"""``semiactive log info|cat``: what a recording holds, its records; bad inputs write nothing."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from semiactive.cli import main
from semiactive.logtools.commands import log_info
from semiactive.recording import McapRecorder, read_cycles, read_events, read_frames

ROOT = Path(__file__).resolve().parents[2]
LOG = ROOT / "tests" / "data" / "replay_lockstep.mcap"
DASH_D = """\
(1765770000.000100) vcan0 030#0102030405060708
DROPCOUNT: dropped 3 CAN frames on 'vcan0' socket (total drops 3)
(1765770000.001100) vcan0 030#0102030405060709
(1765770000.002100) vcan0 020#AA T
"""


def test_info_of_a_hil_recording() -> None:
    info = log_info(LOG)
    assert info["complete"] and not info["truncated"] and info["bytes_lost"] == 0
    cycles = list(read_cycles(LOG))
    assert info["cycles"] == len(cycles) == 800
    assert info["channels"]["/can/rx"] == len(list(read_frames(LOG, directions=["rx"])))
    assert info["channels"]["/events"] == len(list(read_events(LOG)))
    # modes: share of cycles, counted from the cycle records
    failsafe = sum(1 for c in cycles if c["mode"] == "FAILSAFE")
    assert info["modes"]["FAILSAFE"]["cycles"] == failsafe > 0
    assert sum(m["cycles"] for m in info["modes"].values()) == 800
    assert [t["new"] for t in info["transitions"]] == [
        "WAIT_SENSORS",
        "ACTIVE",
        "FAILSAFE",
        "ACTIVE",
    ]
    assert any(f.startswith("FAILSAFE: IMU") for f in info["faults"])
    assert info["replayable"] and info["recorded_by"]["trigger"] == "sync"
    # log time is the wall clock (a lockstep run goes faster than real time), control time is
    # the daemon's: 800 cycles of 1 ms
    assert 0.0 < info["duration_s"] < 60.0
    assert info["control_time_s"] == pytest.approx(0.799)


def _chunked_log(path: Path, cycles: int = 2000) -> None:
    """A recording in small chunks (so a cut keeps some whole ones), with modes and events."""
    rec = McapRecorder(path, {"vehicle": "test", "trigger": "timer"}, chunk_size=4096)
    for i in range(cycles):
        t_ns = 1_765_770_000_000_000_000 + i * 1_000_000
        rec.frame("rx", t_ns * 1e-9, 0x030, bytes([i % 256]) * 7, log_time_ns=t_ns)
        mode = "FAILSAFE" if 500 <= i < 600 else "ACTIVE"
        rec.cycle({"cycle": i, "t": i * 1e-3, "mode": mode, "missed": i % 2}, t_ns + 1000)
        if i in (500, 600):
            old, new = ("ACTIVE", "FAILSAFE") if i == 500 else ("FAILSAFE", "ACTIVE")
            rec.event("mode", f"mode {old} -> {new}", t_ns, old=old, new=new, reason="test")
    rec.close()


def test_info_of_a_truncated_recording_says_what_is_lost(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    whole = tmp_path / "whole.mcap"
    _chunked_log(whole)
    full = log_info(whole)
    assert full["cycles"] == 2000 and full["drops"]["missed_deadlines"] == 1000
    assert full["modes"]["FAILSAFE"]["cycles"] == 100
    assert full["faults"] == {"FAILSAFE: test": 1}
    cut = tmp_path / "cut.mcap"
    data = whole.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    assert main(["log", "info", str(cut)]) == 0
    out = capsys.readouterr().out
    assert "TRUNCATED" in out and "bytes readable" in out
    info = log_info(cut)
    assert info["truncated"] and 0 < info["bytes_readable"] < len(data) // 2
    assert info["bytes_lost"] == len(data) // 2 - info["bytes_readable"]
    assert 0 < info["cycles"] < 2000


def test_info_of_a_candump_dash_d_log(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "d.log"
    f.write_text(DASH_D)
    info = log_info(f)
    assert info["frames"] == {"rx": 2, "tx": 1}
    assert info["skipped"] == {"lines": 1, "dropcount_lines": 1, "frames_dropped": 3}
    assert info["duration_s"] == pytest.approx(0.002, abs=1e-6)
    assert main(["log", "info", str(f), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["ids"] == {"0x020": 1, "0x030": 2}


def test_cat(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["log", "cat", str(LOG), "--channel", "/can/tx", "--limit", "2"]) == 0
    lines = capsys.readouterr().out.splitlines()
    tx = list(read_frames(LOG, directions=["tx"]))[:2]
    assert lines == [
        f"({f.timestamp:.6f}) tx {f.arbitration_id:03X}#{f.data.hex().upper()}" for f in tx
    ]
    assert main(["log", "cat", str(LOG), "--channel", "/control/cycle", "--json"]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [r["cycle"] for r in rows] == list(range(800))
    assert rows[100]["duty"] == next(c for c in read_cycles(LOG) if c["cycle"] == 100)["duty"]
    assert main(["log", "cat", str(LOG), "--channel", "/events", "--channel", "/can/rx"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert "mode INIT -> WAIT_SENSORS" in out[0]
    assert len(out) == len(list(read_events(LOG))) + len(list(read_frames(LOG, directions=["rx"])))


def test_bad_inputs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    whole = tmp_path / "whole.mcap"
    _chunked_log(whole)
    cut = tmp_path / "cut.mcap"
    data = whole.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    not_mcap = tmp_path / "x.mcap"
    not_mcap.write_bytes(b"hello, not an mcap file at all")
    empty = tmp_path / "e.mcap"
    rec = McapRecorder(empty, {})
    rec.close()
    cases = [
        (["log", "cat", str(LOG), "--channel", "/nope"], "no channel /nope"),
        (["log", "cat", str(cut), "--channel", "/events"], "--allow-truncated"),
        (["log", "cat", str(LOG), "--channel", "/events", "--limit", "-1"], "--limit"),
        (["log", "cat", str(tmp_path / "none.mcap"), "--channel", "/events"], "file not found"),
        (["log", "info", str(tmp_path / "none.mcap")], "file not found"),
        (["log", "info", str(not_mcap)], "x.mcap"),
        (["log", "info", str(tmp_path / "none.log")], "file not found"),
    ]
    for argv, message in cases:
        assert main(argv) == 2, argv
        cap = capsys.readouterr()
        assert message in cap.err and len(cap.err.strip().splitlines()) == 1, cap.err
        assert cap.out == ""  # nothing printed before the error
    assert main(["log", "cat", str(cut), "--channel", "/control/cycle", "--allow-truncated"]) == 0
    assert "cycle 0 t=0.0000 ACTIVE" in capsys.readouterr().out
    assert main(["log", "info", str(empty)]) == 0
    assert "0 cycles" in capsys.readouterr().out
