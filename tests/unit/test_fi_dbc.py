"""The CAN matrix itself: loads cleanly, every range fits its bits, nothing overlaps, the
bus load stays <= 50 % at 1 Mbit/s, and bad DBCs give a clear UserError."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from fractions import Fraction
from pathlib import Path

import cantools
import pytest

from semiactive.cli import main
from semiactive.errors import UserError
from semiactive.firmware_interface.busload import (
    classic_frame_bits,
    database_bus_load,
    fd_frame_time,
    fd_payload_length,
)
from semiactive.firmware_interface.codec import builtin_dbc_path, load_database
from semiactive.firmware_interface.frames import SAMPLE_TYPES

ROOT = Path(__file__).resolve().parents[2]
DBC = ROOT / "dbc" / "semiactive.dbc"
NODES = {"IMU", "TRAVEL", "SPEED", "WHEELLOAD", "CONTROLLER", "AMPLIFIER", "HIL"}


@pytest.fixture(scope="module")
def dbc() -> cantools.database.Database:
    return cantools.database.load_file(str(DBC), strict=True)


def test_builtin_is_the_repo_dbc() -> None:
    assert builtin_dbc_path().resolve() == DBC.resolve()


def test_cantools_dump_has_no_warnings() -> None:
    exe = Path(sys.executable).parent / "cantools"
    res = subprocess.run(
        [str(exe), "dump", str(DBC)], capture_output=True, text=True, timeout=60, check=False
    )
    assert res.returncode == 0, res.stderr
    assert res.stderr == ""
    assert "DAMPER_COMMAND" in res.stdout


def test_every_range_fits_bits_and_scaling(dbc: cantools.database.Database) -> None:
    for m in dbc.messages:
        for s in m.signals:
            lo_raw = -(2 ** (s.length - 1)) if s.is_signed else 0
            hi_raw = 2 ** (s.length - 1) - 1 if s.is_signed else 2**s.length - 1
            assert s.minimum is not None and s.maximum is not None, s.name
            assert s.minimum <= s.maximum, s.name
            # exact decimal arithmetic: a 64-bit range (the SecOC MAC) does not fit a float
            lo, hi, off, scale = (
                Fraction(str(x)) for x in (s.minimum, s.maximum, s.offset, s.scale)
            )
            raw_min = (lo - off) / scale
            raw_max = (hi - off) / scale
            assert lo_raw <= math.floor(raw_min), (m.name, s.name, raw_min, lo_raw)
            assert math.ceil(raw_max) <= hi_raw, (m.name, s.name, raw_max, hi_raw)


def test_no_two_signals_overlap_and_all_fit_the_dlc(dbc: cantools.database.Database) -> None:
    for m in dbc.messages:
        owner: dict[int, str] = {}
        for s in m.signals:
            assert s.byte_order == "little_endian"
            for bit in range(s.start, s.start + s.length):
                assert bit < 8 * m.length, (m.name, s.name, bit)
                assert bit not in owner, (m.name, s.name, owner.get(bit))
                owner[bit] = s.name


def test_messages_have_cycle_time_nodes_units(dbc: cantools.database.Database) -> None:
    assert {n.name for n in dbc.nodes} == NODES
    for m in dbc.messages:
        assert m.cycle_time and m.cycle_time > 0, m.name
        assert m.senders and set(m.senders) <= NODES, m.name
        assert not m.is_extended_frame
        # CAN FD only for the SecOC variants (docs/security.md)
        assert m.is_fd == bool(m.dbc.attributes.get("SecOCAuthenticPdu")), m.name
        for s in m.signals:
            assert s.receivers and set(s.receivers) <= NODES, s.name
            assert s.comment, s.name


def test_physics_resolution(dbc: cantools.database.Database) -> None:
    travel = dbc.get_signal_by_name if hasattr(dbc, "get_signal_by_name") else None
    del travel
    t = dbc.get_message_by_name("TRAVEL").get_signal_by_name("TRV_TravelFL")
    assert t.unit == "m" and t.scale <= 1e-4 and t.minimum <= -0.15 and t.maximum >= 0.15
    a = dbc.get_message_by_name("IMU").get_signal_by_name("IMU_HeaveAccel")
    assert a.unit == "m/s^2" and a.minimum <= -50 and a.maximum >= 50
    d = dbc.get_message_by_name("DAMPER_COMMAND").get_signal_by_name("CMD_DutyFL")
    assert d.minimum == 0 and d.maximum == 1 and d.scale * 4.2 <= 0.005  # <= 5 mA per LSB


def test_safety_frames_carry_counter_and_crc() -> None:
    db = load_database()
    for name in ("IMU", "TRAVEL", "DAMPER_COMMAND", "AMPLIFIER_STATUS"):
        e2e = db.spec_by_name(name).compiled.e2e
        assert e2e is not None, name
    ids = [s.compiled.e2e.data_id for s in db.specs if s.compiled.e2e is not None]
    assert len(set(ids)) == len(ids)
    assert {s.binding.sample_type for s in db.specs} == set(SAMPLE_TYPES)


# -- bus load ---------------------------------------------------------------------------------


def test_classic_frame_bits_known_values() -> None:
    # 8 bytes: 34 + 64 stuffable bits, 24 stuff bits, 13 fixed -> 135 (Davis et al. 2007)
    assert classic_frame_bits(8) == 135
    assert classic_frame_bits(0) == 55
    assert classic_frame_bits(8, extended=True) == 160
    with pytest.raises(ValueError):
        classic_frame_bits(9)


def test_three_eight_byte_frames_at_1khz_are_about_40_percent() -> None:
    rows = [(f"M{i}", i, 8, 1.0, ("X",), False) for i in range(3)]
    from semiactive.firmware_interface.busload import bus_load

    assert bus_load(rows, 1_000_000).total_pct == pytest.approx(40.5)


def test_fd_model_is_faster_than_classic() -> None:
    assert fd_payload_length(9) == 12 and fd_payload_length(33) == 48
    t_fd = fd_frame_time(8, 1_000_000, 5_000_000)
    assert t_fd < classic_frame_bits(8) / 1_000_000
    assert fd_frame_time(8, 1_000_000, 1_000_000) > 0


def test_busload_within_half_the_bus_at_1mbit() -> None:
    db = load_database()
    load = database_bus_load(db.dbc, 1_000_000)
    assert load.total_pct <= 50.0
    assert load.vehicle_pct < load.total_pct
    one_khz = [m for m in load.messages if m.cycle_ms == 1]
    assert {m.name for m in one_khz} == {"SYNC", "DAMPER_COMMAND", "IMU", "TRAVEL"}
    assert sum(m.load_pct for m in load.messages) == pytest.approx(load.total_pct)


def test_busload_cli_table(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["dbc", "busload"]) == 0
    out = capsys.readouterr().out
    assert "DAMPER_COMMAND" in out and "total" in out and "vehicle" in out
    total_line = next(line for line in out.splitlines() if line.startswith("total"))
    assert float(total_line.split()[-1].rstrip("%")) <= 50.0


def test_busload_cli_json_matches_module(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["dbc", "busload", "--json", "--bitrate", "500000"]) == 0
    data = json.loads(capsys.readouterr().out)
    expected = database_bus_load(load_database().dbc, 500_000)
    assert data["bitrate"] == 500_000 and data["fd"] is False
    assert data["total_pct"] == pytest.approx(expected.total_pct)
    assert data["total_pct"] == pytest.approx(
        2 * database_bus_load(load_database().dbc, 1_000_000).total_pct
    )
    assert len(data["messages"]) == 9


def test_busload_cli_fd_and_limit(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["dbc", "busload", "--fd", "--json"]) == 0
    fd = json.loads(capsys.readouterr().out)
    assert fd["fd"] is True and fd["data_bitrate"] == 5_000_000 and fd["total_pct"] < 49
    assert main(["dbc", "busload", "--limit", "10"]) == 1
    assert "over the limit" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv, message",
    [
        (["dbc", "busload", "--bitrate", "0"], "--bitrate must be > 0"),
        (["dbc", "busload", "--fd", "--data-bitrate", "1000"], "--data-bitrate"),
        (["dbc", "busload", "--dbc", "/no/such.dbc"], "DBC file not found"),
        (["dbc", "check", "--dbc", "builtin:nope"], "unknown built-in DBC"),
    ],
)
def test_cli_bad_input_is_a_clean_error(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_dump_and_check_cli(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["dbc", "check"]) == 0
    out = capsys.readouterr().out
    assert "OK (9 messages" in out and "SecOC variants of DAMPER_COMMAND, IMU" in out
    assert main(["dbc", "dump", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    names = {s["signal"] for s in data["signals"]}
    assert "IMU_HeaveAccel" in names and len(data["messages"]) == 9
    assert [x["name"] for x in data["secured"]] == ["DAMPER_COMMAND_SECURED", "IMU_SECURED"]
    assert data["secured"][1]["authenticates"] == "IMU" and data["secured"][1]["id"] == 0x38
    assert main(["dbc", "dump"]) == 0
    out = capsys.readouterr().out
    assert "TRV_TravelRR" in out
    assert "IMU_SECURED id 0x038, CAN FD 20 bytes: IMU + 16-bit freshness" in out


# -- bad DBCs ---------------------------------------------------------------------------------


def _variant(tmp_path: Path, old: str, new: str) -> Path:
    text = DBC.read_text()
    assert old in text, old
    p = tmp_path / "variant.dbc"
    p.write_text(text.replace(old, new))
    return p


@pytest.mark.parametrize(
    "old, new, message",
    [
        ("BO_ 49 TRAVEL: 8 TRAVEL", "BO_ 49 TRAVELX: 8 TRAVEL", "message TRAVEL missing"),
        (
            " SG_ IMU_PitchRate : 42|14@1- (0.0005,0) [-4|4]",
            " SG_ IMU_Pitch : 42|14@1- (0.0005,0) [-4|4]",
            "IMU_PitchRate missing",
        ),
        (
            " SG_ TRV_TravelFL : 12|12@1- (0.0001,0) [-0.15|0.15]",
            " SG_ TRV_TravelFL : 12|12@1- (0.0001,0) [-0.25|0.25]",
            "does not fit 12 signed bits",
        ),
        (
            " SG_ SYNC_Cycle : 0|8@1+ (1,0)",
            " SG_ SYNC_Cycle : 7|8@0+ (1,0)",
            "only little-endian",
        ),
        ('BA_ "VFrameFormat" BO_ 48 0;', 'BA_ "VFrameFormat" BO_ 48 14;', "classic frame"),
        ('BA_ "E2EDataId" BO_ 49 6705;', 'BA_ "E2EDataId" BO_ 49 6704;', "share E2EDataId"),
        ('BA_ "E2EDataId" BO_ 49 6705;', "", "TRAVEL: needs an E2EDataId"),
        (
            " SG_ CS_Overruns : 48|16@1+ (1,0) [0|65535]",
            " SG_ CS_Overruns : 40|16@1+ (1,0) [0|65535]",
            "overlapping",
        ),
        ("BO_ 272 VEHICLE_SPEED: 2 SPEED", "BO_ 2147484000 VEHICLE_SPEED: 2 SPEED", "11-bit"),
        ("BU_: IMU", "BU_ IMU", "not a usable DBC"),
        ("BO_ 49 TRAVEL: 8 TRAVEL", "BO_ 48 TRAVEL: 8 TRAVEL", "frame ID 0x30 used twice"),
    ],
)
def test_bad_dbc_is_a_user_error(tmp_path: Path, old: str, new: str, message: str) -> None:
    with pytest.raises(UserError) as exc:
        load_database(str(_variant(tmp_path, old, new)))
    assert "variant.dbc" in str(exc.value)
    assert message in str(exc.value)


def test_extra_signal_is_rejected(tmp_path: Path) -> None:
    p = _variant(
        tmp_path,
        ' SG_ SPD_Speed : 0|16@1- (0.01,0) [-30|100] "m/s" CONTROLLER,HIL',
        ' SG_ SPD_Speed : 0|16@1- (0.01,0) [-30|100] "m/s" CONTROLLER,HIL\n'
        ' SG_ SPD_Extra : 16|8@1+ (1,0) [0|255] "" HIL',
    )
    p.write_text(
        p.read_text().replace("BO_ 272 VEHICLE_SPEED: 2 SPEED", "BO_ 272 VEHICLE_SPEED: 3 SPEED")
    )
    with pytest.raises(UserError, match="SPD_Extra unknown to the codec"):
        load_database(str(p))


def test_directory_and_empty_file_are_user_errors(tmp_path: Path) -> None:
    with pytest.raises(UserError, match="is a directory"):
        load_database(str(tmp_path))
    (tmp_path / "empty.dbc").write_text("")
    with pytest.raises(UserError, match="not a usable DBC"):
        load_database(str(tmp_path / "empty.dbc"))


def test_a_path_is_taken_as_it_is(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # a config's relative dbc: is resolved by Config.resolve_ref (tests/unit/test_config_refs.py)
    (tmp_path / "m.dbc").write_text(DBC.read_text())
    monkeypatch.chdir(tmp_path)
    assert load_database("m.dbc").path == Path("m.dbc")


def test_codec_bench_runs_and_reports_json() -> None:
    # a smoke test of the script's output format; the figures themselves are not asserted
    res = subprocess.run(
        [
            sys.executable,
            str(ROOT / "bench" / "codec.py"),
            "--json",
            "--cycles",
            "3",
            "--repeats",
            "1",
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["target_us"] == 20.0
    for section in ("results", "best", "cpu"):
        assert set(out[section]) == {
            "cycle_us",
            "lockstep_cycle_us",
            "full_set_us",
            "cantools_cycle_us",
            "cantools_full_set_us",
            "secoc_cycle_us",
            "imu_receive_us",
            "imu_receive_secoc_us",
            "command_encode_us",
            "command_encode_secoc_us",
            "secoc_sign_us",
            "secoc_verify_us",
        }
        assert all(v > 0 for v in out[section].values())
    sec = out["secoc"]
    assert sec["secured"] == ["IMU", "DAMPER_COMMAND"] and sec["cycle_budget_us"] == 1000.0
    assert sec["secoc_cycle_budget_pct"] == pytest.approx(sec["secoc_cycle_cpu_us"] / 10.0)


def test_a_matrix_without_the_later_log_down_signal_still_loads_and_codes(
    tmp_path: Path,
) -> None:
    """CS_LogDown (issue 25) came after drives were recorded with their DBC: an older matrix
    loads, sends the status without it and reads it back as 0; the shipped one carries it."""
    from semiactive.firmware_interface.codec import FrameEncoder, FrameReceiver
    from semiactive.firmware_interface.frames import ControllerMode, ControllerStatus

    text = builtin_dbc_path().read_text()
    old = tmp_path / "old.dbc"
    old.write_text("\n".join(line for line in text.splitlines() if "CS_LogDown" not in line))
    status = ControllerStatus(ControllerMode.ACTIVE, (0.5, 0.5, 0.5, 0.5), 3, 7, log_down=True)
    for path, expect in ((old, False), (builtin_dbc_path(), True)):
        db = load_database(str(path))
        msg = FrameEncoder(db).encode(status)
        back = FrameReceiver(db, accept={ControllerStatus}).receive(msg, 0.0)
        assert isinstance(back, ControllerStatus)
        assert back.log_down is expect and back.overruns == 3 and back.heartbeat == 7
        decoded = cantools.database.load_file(str(path)).decode_message(
            msg.arbitration_id, msg.data
        )
        assert decoded.get("CS_LogDown", 0) == int(expect)
