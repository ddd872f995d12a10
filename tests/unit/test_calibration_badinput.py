"""Bad input to ``semiactive calibrate fit``: one clear error each, non-zero exit, no output file;
corrupted frames in a good log are rejected and counted; a bad fit is refused unless --force."""

from __future__ import annotations

import contextlib
import io
import json
import math
from collections.abc import Callable
from pathlib import Path

import pytest
import yaml
from test_calibration_simlog import SMALL_PLAN, run_cli, write_sim_log

from semiactive.cli import main
from semiactive.config import builtin_config_path
from semiactive.firmware_interface.codec import FrameEncoder, load_database
from semiactive.firmware_interface.frames import (
    AmplifierStatus,
    ImuSample,
    TravelSample,
    WheelLoadSample,
)
from semiactive.recording import McapRecorder, read_frames

CONFIG = str(builtin_config_path())


def _fit(logs: list[Path], out: Path, *extra: str) -> tuple[int, str, str]:
    return run_cli(
        ["calibrate", "fit", *map(str, logs), "--config", CONFIG, "-o", str(out), *extra]
    )


def synthetic_log(
    path: Path,
    seconds: float = 6.0,
    *,
    current: float = 0.0,
    kinds: tuple[type, ...] = (ImuSample, TravelSample, WheelLoadSample, AmplifierStatus),
    mangle: Callable[[int, bytes], bytes] | None = None,
    moving: bool = False,
) -> Path:
    """A quiet car at a constant current, frames at the DBC rates (no physics needed);
    ``moving``: the travel swings +-10 mm at 1 Hz from the start (no quiet start)."""
    db = load_database()
    enc = FrameEncoder(db)
    rec = McapRecorder(path)
    samples = {
        ImuSample: (0.001, ImuSample(0.0, 0.0, 0.0)),
        TravelSample: (0.001, TravelSample((0.0, 0.0, 0.0, 0.0))),
        WheelLoadSample: (0.01, WheelLoadSample((5444.0,) * 4)),
        AmplifierStatus: (0.01, AmplifierStatus((current,) * 4)),
    }
    n = round(seconds / 0.001)
    for k in range(n):
        t = k * 0.001
        if moving:
            x = 0.01 * math.sin(2 * math.pi * t)
            samples[TravelSample] = (0.001, TravelSample((x, x, x, x)))
        for kind in kinds:
            period, sample = samples[kind]
            if k % round(period / 0.001) == 0:
                fid, data = enc.encode_payload(sample)
                if mangle is not None:
                    data = mangle(fid, data)
                rec.frame("rx", t, fid, data)
    rec.close()
    return path


def test_empty_file(tmp_path: Path) -> None:
    log = tmp_path / "run.mcap"
    log.write_bytes(b"")
    out = tmp_path / "damper.yaml"
    rc, _, err = _fit([log], out)
    assert rc == 2 and "run.mcap: empty file" in err
    assert not out.exists()


def test_log_without_frames(tmp_path: Path) -> None:
    log = tmp_path / "run.mcap"
    McapRecorder(log).close()
    out = tmp_path / "damper.yaml"
    rc, _, err = _fit([log], out)
    assert rc == 2 and "contains no received CAN frames" in err
    assert not out.exists()


def test_log_without_the_needed_signals(tmp_path: Path) -> None:
    log = synthetic_log(tmp_path / "run.mcap", kinds=(ImuSample, TravelSample))
    out = tmp_path / "damper.yaml"
    rc, _, err = _fit([log], out)
    assert rc == 2
    assert "lacks signals the calibration needs" in err
    assert "wheel_load (WHEEL_LOAD)" in err and "amplifier (AMPLIFIER_STATUS)" in err
    assert "imu" not in err.split("no valid")[1].split("frames in")[0]
    assert not out.exists()


def test_truncated_mcap(tmp_path: Path) -> None:
    good = synthetic_log(tmp_path / "good.mcap", 3.0)
    log = tmp_path / "cut.mcap"
    data = good.read_bytes()
    log.write_bytes(data[: len(data) // 2])
    out = tmp_path / "damper.yaml"
    rc, _, err = _fit([log], out)
    assert rc == 2 and "cut.mcap: truncated MCAP" in err
    assert err.count("\n") == 1  # one line, no traceback
    assert not out.exists()


def test_corrupted_mcap(tmp_path: Path) -> None:
    good = synthetic_log(tmp_path / "good.mcap", 3.0)
    data = bytearray(good.read_bytes())
    data[1000:1064] = bytes(64)  # wipe bytes inside the first (compressed, CRC'd) chunk
    log = tmp_path / "bad.mcap"
    log.write_bytes(bytes(data))
    out = tmp_path / "damper.yaml"
    rc, _, err = _fit([log], out)
    assert rc == 2 and "bad.mcap: corrupted MCAP" in err
    assert not out.exists()


def test_not_an_mcap(tmp_path: Path) -> None:
    log = tmp_path / "run.mcap"
    log.write_text("this is not a recording\n" * 10)
    out = tmp_path / "damper.yaml"
    rc, _, err = _fit([log], out)
    assert rc == 2 and "run.mcap: not an MCAP file" in err
    assert not out.exists()


def test_dbc_that_matches_no_frame_id(tmp_path: Path) -> None:
    log = tmp_path / "foreign.mcap"
    rec = McapRecorder(log)
    for k in range(500):
        rec.frame("rx", k * 0.001, 0x7A0 + k % 3, bytes(8))
    rec.close()
    out = tmp_path / "damper.yaml"
    rc, _, err = _fit([log], out)
    assert rc == 2 and "the DBC does not match this log" in err
    assert "0x7A0" in err
    assert not out.exists()


def test_dbc_with_other_frame_lengths(tmp_path: Path) -> None:
    log = synthetic_log(tmp_path / "run.mcap", 3.0, mangle=lambda fid, d: d + b"\x00")
    out = tmp_path / "damper.yaml"
    rc, _, err = _fit([log], out)
    assert rc == 2 and "another length than the DBC says" in err
    assert not out.exists()


def test_log_recorded_with_another_dbc_ids(tmp_path: Path) -> None:
    db = load_database()
    imu_id = db.spec_by_name("IMU").frame_id
    # the IMU on another ID: the other streams decode, the IMU is "unknown"
    log = synthetic_log(
        tmp_path / "run.mcap",
        3.0,
        kinds=(TravelSample, WheelLoadSample, AmplifierStatus),
    )
    rec_frames = list(read_frames(log))
    moved = tmp_path / "moved.mcap"
    rec = McapRecorder(moved)
    enc = FrameEncoder(db)
    for fr in rec_frames:
        rec.frame("rx", fr.timestamp, fr.arbitration_id, fr.data)
        if fr.arbitration_id == db.spec_by_name("TRAVEL").frame_id:
            _, data = enc.encode_payload(ImuSample(0.0, 0.0, 0.0))
            rec.frame("rx", fr.timestamp, imu_id + 0x500, data)
    rec.close()
    out = tmp_path / "damper.yaml"
    rc, _, err = _fit([moved], out)
    assert rc == 2 and "no valid imu (IMU) frames" in err
    assert f"0x{imu_id + 0x500:03X}" in err and "recorded with this DBC" in err
    assert not out.exists()


def test_missing_zero_current_step(tmp_path: Path) -> None:
    log = synthetic_log(tmp_path / "run.mcap", 5.0, current=2.1)
    out = tmp_path / "damper.yaml"
    rc, _, err = _fit([log], out)
    assert rc == 2 and "the map needs a 0 A step" in err
    assert not out.exists()


def test_static_load_from_a_quiet_start_that_is_not_there(tmp_path: Path) -> None:
    log = synthetic_log(tmp_path / "run.mcap", 4.0, moving=True)
    out = tmp_path / "damper.yaml"
    rc, _, err = _fit([log], out, "--static-load", "quiet")
    assert rc == 2 and "no quiet start" in err and "--static-load config" in err
    assert not out.exists()


def test_unknown_corner(tmp_path: Path) -> None:
    log = synthetic_log(tmp_path / "run.mcap", 1.0)
    out = tmp_path / "damper.yaml"
    rc, _, err = _fit([log], out, "--corners", "fl,xx")
    assert rc == 2 and "unknown corner 'xx'" in err
    assert not out.exists()


def test_missing_output_directory_is_reported_before_reading(tmp_path: Path) -> None:
    out = tmp_path / "no" / "such" / "damper.yaml"
    rc, _, err = _fit([tmp_path / "whatever.mcap"], out)
    assert rc == 2 and "does not exist" in err
    assert not out.exists()


def test_missing_log(tmp_path: Path) -> None:
    out = tmp_path / "damper.yaml"
    rc, _, err = _fit([tmp_path / "nope.mcap"], out)
    assert rc == 2 and "nope.mcap: file not found" in err
    assert not out.exists()


@pytest.fixture(scope="module")
def sim_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    log, _ = write_sim_log(tmp_path_factory.mktemp("sim") / "run.mcap", SMALL_PLAN)
    return log


def test_truncated_mcap_is_read_up_to_its_last_chunk_when_allowed(
    tmp_path: Path, sim_log: Path
) -> None:
    from mcap.reader import make_reader

    with open(sim_log, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    last = max(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    data = sim_log.read_bytes()
    log = tmp_path / "cut.mcap"
    log.write_bytes(data[: last.chunk_start_offset + last.chunk_length // 2])  # killed writer
    out = tmp_path / "damper.yaml"
    assert _fit([log], out)[0] == 2 and not out.exists()
    rc, stdout, err = _fit([log], out, "--allow-truncated", "--force", "--json")
    assert rc == 0, err
    (entry,) = json.loads(stdout)["inputs"]
    full = sum(1 for _ in read_frames(sim_log))
    assert 0.5 * full < entry["frames"]["frames"] < full


def test_corrupted_frames_are_rejected_and_counted(tmp_path: Path, sim_log: Path) -> None:
    db = load_database()
    imu_id = db.spec_by_name("IMU").frame_id
    log = tmp_path / "some-bad-crcs.mcap"
    rec = McapRecorder(log)
    flipped = 0
    for k, fr in enumerate(read_frames(sim_log)):
        data = fr.data
        if fr.arbitration_id == imu_id and k % 97 == 0:
            data = bytes([data[0] ^ 0x5A]) + data[1:]  # the CRC byte no longer matches
            flipped += 1
        rec.frame("rx", fr.timestamp, fr.arbitration_id, data)
    rec.close()
    out = tmp_path / "damper.yaml"
    rc, stdout, err = _fit([log], out, "--json", "--force")
    assert rc == 0, err
    (entry,) = json.loads(stdout)["inputs"]
    assert entry["frames"]["rejected"] == {"IMU:crc": flipped}
    assert entry["samples"]["imu"] == entry["frames"]["decoded"]["IMU"]


def test_bad_fit_is_refused_and_nothing_written(tmp_path: Path, sim_log: Path) -> None:
    out = tmp_path / "damper.yaml"
    # 4 s steps of soft and harsh pitching: too few extrema for these demands
    rc, stdout, err = _fit([sim_log], out, "--min-extrema", "500", "--json")
    assert rc == 3
    assert "fit refused, nothing written" in err and "too few extrema" in err
    assert "--force" in err
    summary = json.loads(stdout)
    assert summary["ok"] is False and summary["written"] is False
    assert not out.exists()


def test_force_writes_the_refused_fit_with_its_warnings(tmp_path: Path, sim_log: Path) -> None:
    out = tmp_path / "damper.yaml"
    rc, _, err = _fit([sim_log], out, "--min-extrema", "500", "--min-coverage", "5", "--force")
    assert rc == 0, err
    doc = yaml.safe_load(out.read_text())
    warnings = doc["warnings"]
    assert any("too few extrema" in w for w in warnings)
    assert any("too little velocity coverage" in w for w in warnings)
    assert not list(tmp_path.glob(".damper.yaml.*"))  # no temp file left behind


def test_refusal_keeps_an_existing_map(tmp_path: Path, sim_log: Path) -> None:
    out = tmp_path / "damper.yaml"
    out.write_text("previous map\n")
    rc, _, _ = _fit([sim_log], out, "--min-extrema", "500")
    assert rc == 3
    assert out.read_text() == "previous map\n"


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_bar_on_a_terminal_only(tmp_path: Path) -> None:
    log = synthetic_log(tmp_path / "run.mcap", 3.0)
    args = ["calibrate", "fit", str(log), "--config", CONFIG, "-o", str(tmp_path / "d.yaml")]
    err = _Tty()
    with contextlib.redirect_stderr(err):
        main(args)
    assert "reading run.mcap" in err.getvalue()
    err = _Tty()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        main([*args, "--json"])
    assert "reading" not in err.getvalue()
    _, _, plain = run_cli(args)  # captured stderr is not a terminal
    assert "reading" not in plain
