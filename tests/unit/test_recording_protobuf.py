"""Format 2: Protobuf channels that decode without this package, the schema covers CycleRecord,
the committed generated code matches the .proto, RTR frames round-trip, format 1 still reads."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
import types
import typing
from fractions import Fraction
from pathlib import Path
from typing import Any

import can
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from semiactive.recording import (
    FORMAT_VERSION,
    OUTPUT_FIELDS,
    CornerOutputs,
    CycleRecord,
    McapRecorder,
    RecordedFrame,
    RecordingError,
    inspect,
    iter_mcap_json,
    read_cycles,
    read_events,
    read_frames,
    read_metadata,
    read_status,
    schemas,
)
from semiactive.recording import semiactive_log_pb2 as pb

DATA = Path(__file__).resolve().parents[1] / "data"
PROTO = Path(schemas.__file__).with_name("semiactive_log.proto")


def f32(x: float) -> float:
    return float(np.float32(x))


def _record(k: int, *, outputs: bool = True) -> CycleRecord:
    est: tuple[float | None, float | None, float | None, float | None] = (
        0.1 * k + 0.013,
        None,
        -2.5e-3 * k,
        1e5 / (k + 1),
    )
    return CycleRecord(
        cycle=k,
        t=k * 1e-3 + 3600.0,
        mode="ACTIVE" if k % 2 else "DEGRADED",
        failsafe=(False, True, False, k % 3 == 0),
        heave_accel=0.123 * k if k % 5 else None,
        roll_rate=-0.002,
        pitch_rate=None,
        travel_in=(0.0012, -0.0034, 0.0, 0.02),
        current=(0.1 * k, 1.0 / 3.0, 4.2, 0.0),
        duty=(0.123456789012, 0.5, 1.0, 0.0),
        sent=k % 7 != 0,
        lateness_us=12.5 if k % 2 else None,
        missed=k % 4,
        sync_cycle=k if k % 3 else None,
        exec_us=180.25,
        outputs=CornerOutputs(*([est] * len(OUTPUT_FIELDS))) if outputs else None,
    )


_DOUBLE = {"t", "current", "duty"}


def _expected(rec: CycleRecord) -> dict[str, Any]:
    """as_json with the float32 fields rounded to float32 (what format 2 keeps)."""
    out: dict[str, Any] = {}
    for k, v in rec.as_json().items():
        if isinstance(v, tuple):
            v = list(v)
        if k in _DOUBLE or isinstance(v, bool | int | str) or v is None:
            out[k] = v
        elif isinstance(v, float):
            out[k] = f32(v)
        else:
            out[k] = [x if isinstance(x, bool) or x is None else f32(x) for x in v]
    return out


def test_cycle_records_round_trip_with_the_chosen_float_widths(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    rec = McapRecorder(path, {"vehicle": "test"})
    written = [_record(k, outputs=k % 4 != 1) for k in range(40)]
    for k, r in enumerate(written):
        rec.cycle(r, log_time_ns=k * 1_000_000)
    rec.close()
    cycles = list(read_cycles(path))
    assert [c.pop("log_time_ns") for c in cycles] == [k * 1_000_000 for k in range(40)]
    assert cycles == [_expected(r) for r in written]
    # the commands and the time are float64: bit-identical
    assert cycles[7]["duty"][0] == 0.123456789012 and cycles[7]["t"] == 7e-3 + 3600.0
    # absent outputs stay absent; a non-finite estimate reads back as None (format 1's null)
    assert "alpha" not in cycles[1] and cycles[2]["alpha"][1] is None
    assert read_metadata(path)["format_version"] == FORMAT_VERSION == "2"
    # the struct encoder (no library fallback) writes the library's bytes
    assert (
        schemas._encode_cycle_record(written[3])
        == schemas.cycle_message(written[3]).SerializeToString()
    )
    # and back to a CycleRecord
    msg = pb.ControlCycle.FromString(schemas.encode_cycle(written[3]))
    assert schemas.cycle_record(msg).as_json() == {
        k: tuple(v) if isinstance(v, list) else v for k, v in _expected(written[3]).items()
    }


def test_a_partial_mapping_is_a_cycle_record_and_an_unknown_key_is_refused(
    tmp_path: Path,
) -> None:
    path = tmp_path / "run.mcap"
    rec = McapRecorder(path)
    rec.cycle({"cycle": 3, "current": [1.0, 2.0, 3.0, 4.0], "alpha": [0.5] * 4}, 1)
    with pytest.raises(ValueError, match="not fields of a cycle record: curent"):
        rec.cycle({"cycle": 4, "curent": [1.0]}, 2)
    rec.close()
    [c] = read_cycles(path)
    assert c["cycle"] == 3 and c["current"] == [1.0, 2.0, 3.0, 4.0] and c["alpha"] == [0.5] * 4


def test_channels_decode_without_semiactive_as_foxglove_would(tmp_path: Path) -> None:
    """Each channel's schema is a FileDescriptorSet: decoded here with mcap-protobuf-support's
    decoder from the file alone (the message classes are rebuilt from the schema)."""
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    path = tmp_path / "run.mcap"
    rec = McapRecorder(path)
    rec.frame("rx", 1.5, 0x30, b"\x01\x02\x03", log_time_ns=1)
    rec.cycle(_record(9), log_time_ns=2)
    rec.event("mode", "WAIT_SENSORS -> ACTIVE", 3, old="WAIT_SENSORS", new="ACTIVE")
    rec.status({"mode": "ACTIVE", "cycles": 10, "rejections": {"IMU:crc": 2}}, 4)
    rec.close()
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None
        schema_names = {s.name: s.encoding for s in summary.schemas.values()}
        assert schema_names == {
            "semiactive.CanFrame": "protobuf",
            "semiactive.ControlCycle": "protobuf",
            "semiactive.Event": "protobuf",
            "semiactive.Status": "protobuf",
        }
        topics = {c.topic for c in summary.channels.values()}
        assert topics == {"/can/rx", "/can/tx", "/control/cycle", "/events", "/status"}
        got = {ch.topic: msg for _, ch, _, msg in reader.iter_decoded_messages()}
    assert got["/can/rx"].id == 0x30 and got["/can/rx"].data == b"\x01\x02\x03"
    assert got["/control/cycle"].outputs.alpha[0] == pytest.approx(0.913, rel=1e-6)
    assert got["/control/cycle"].duty[0] == 0.123456789012
    assert json.loads(got["/events"].fields_json) == {"old": "WAIT_SENSORS", "new": "ACTIVE"}
    assert dict(got["/status"].rejections) == {"IMU:crc": 2}
    [ev] = read_events(path)
    assert ev == {
        "kind": "mode",
        "message": "WAIT_SENSORS -> ACTIVE",
        "old": "WAIT_SENSORS",
        "new": "ACTIVE",
        "log_time_ns": 3,
    }
    [st] = read_status(path)
    assert st["cycles"] == 10 and st["rejections"] == {"IMU:crc": 2} and st["mode"] == "ACTIVE"


def _optional(hint: Any) -> bool:
    return typing.get_origin(hint) in (typing.Union, types.UnionType) and type(None) in (
        typing.get_args(hint)
    )


def test_the_proto_covers_every_field_of_cycle_record() -> None:
    """CycleRecord is the source of truth: each field is in ControlCycle (per-corner tuples
    repeated, optional values with presence), each CornerOutputs field repeated."""
    cycle_fields = pb.ControlCycle.DESCRIPTOR.fields_by_name
    hints = typing.get_type_hints(CycleRecord)
    for f in dataclasses.fields(CycleRecord):
        assert f.name in cycle_fields, f"ControlCycle lacks {f.name}"
        fd = cycle_fields[f.name]
        hint = hints[f.name]
        if _optional(hint):
            (hint,) = [a for a in typing.get_args(hint) if a is not type(None)]
        is_tuple = typing.get_origin(hint) is tuple
        assert fd.is_repeated == is_tuple, f.name
        if f.name != "outputs":
            assert fd.has_presence == _optional(hints[f.name]), f.name
    out_fields = pb.CornerOutputs.DESCRIPTOR.fields_by_name
    for name in OUTPUT_FIELDS:
        assert name in out_fields and out_fields[name].is_repeated, name
    assert set(cycle_fields) == {f.name for f in dataclasses.fields(CycleRecord)}
    assert set(out_fields) == set(OUTPUT_FIELDS)


def test_the_committed_generated_module_matches_the_proto(tmp_path: Path) -> None:
    """protoc (grpcio-tools) compiles the shipped .proto to the descriptor the committed
    semiactive_log_pb2 holds; the committed .pyi stub names every field."""
    pytest.importorskip("grpc_tools")
    from google.protobuf import descriptor_pb2

    out = tmp_path / "set.pb"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "grpc_tools.protoc",
            f"-I{PROTO.parent}",
            f"--descriptor_set_out={out}",
            str(PROTO),
        ],
        check=True,
    )
    fresh = descriptor_pb2.FileDescriptorSet.FromString(out.read_bytes()).file[0]

    def strip_json_names(messages: Any) -> None:  # protoc adds them; generated code omits them
        for m in messages:
            for fd in m.field:
                fd.ClearField("json_name")
            strip_json_names(m.nested_type)

    strip_json_names(fresh.message_type)
    committed = descriptor_pb2.FileDescriptorProto.FromString(pb.DESCRIPTOR.serialized_pb)
    assert committed == fresh, "semiactive_log_pb2.py is stale: run `make protos`"
    stub = PROTO.with_name("semiactive_log_pb2.pyi").read_text()
    for message in fresh.message_type:
        assert f"class {message.name}(" in stub
        for fd in message.field:
            assert f"{fd.name}:" in stub, f"{message.name}.{fd.name} missing in the .pyi"


def test_remote_error_and_fd_frames_keep_their_flags(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    rec = McapRecorder(path)
    rtr = can.Message(arbitration_id=0x123, is_remote_frame=True, dlc=8, timestamp=1.0)
    err = can.Message(arbitration_id=0x20000004, is_error_frame=True, dlc=8, timestamp=2.0)
    ext_fd = can.Message(
        arbitration_id=0x1ABCDE01,
        is_extended_id=True,
        is_fd=True,
        bitrate_switch=True,
        error_state_indicator=True,
        data=bytes(range(12)),
        timestamp=3.0,
    )
    for m in (rtr, err, ext_fd):
        rec.message("rx", m, log_time_ns=int(m.timestamp * 1e9))
    rec.close()
    frames = list(read_frames(path))
    assert [f.arbitration_id for f in frames] == [0x123, 0x1ABCDE01]  # error frames skipped
    r, x = frames
    assert r.is_remote and r.data == b"" and r.dlc == 8 and r.length == 8
    assert r == RecordedFrame(
        timestamp=1.0,
        arbitration_id=0x123,
        data=b"",
        is_extended=True,  # can.Message's default
        is_remote=True,
        dlc=8,
        direction="rx",
    )
    assert hash(r) == hash(dataclasses.replace(r))
    assert x.is_extended and x.is_fd and x.bitrate_switch and x.error_state_indicator
    assert x.data == bytes(range(12)) and x.dlc is None and not x.is_remote
    [e] = [f for f in read_frames(path, include_error_frames=True) if f.is_error]
    assert e.arbitration_id == 0x20000004 and e.timestamp == 2.0


def test_remote_frames_from_a_candump_log_are_kept(tmp_path: Path) -> None:
    f = tmp_path / "run.log"
    f.write_text("(1.000000) vcan0 123#R8\n(1.001000) vcan0 124#0102\n")
    r, d = read_frames(f)
    assert r.is_remote and r.length == 8 and r.data == b""
    assert not d.is_remote and d.data == b"\x01\x02"


def test_the_json_log_of_format_1_still_reads_as_main_read_it() -> None:
    """tests/data/json_log_v1.mcap: a HIL lockstep log written by main's (format 1) writer;
    .expected.json: what main's reader read from it."""
    path = DATA / "json_log_v1.mcap"
    exp = json.loads((DATA / "json_log_v1.expected.json").read_text())
    assert read_metadata(path) == exp["metadata"] and exp["metadata"]["format_version"] == "1"
    frames = list(read_frames(path))
    assert sum(f.direction == "rx" for f in frames) == exp["n_frames_rx"]
    assert sum(f.direction == "tx" for f in frames) == exp["n_frames_tx"]
    keys = ("timestamp", "arbitration_id", "data", "is_extended", "is_fd", "direction")
    got = [
        {k: (getattr(f, k).hex() if k == "data" else getattr(f, k)) for k in keys}
        for f in frames[:3] + frames[-2:]
    ]
    assert got == exp["first_frames"]
    cycles = list(read_cycles(path))
    assert len(cycles) == exp["n_cycles"]
    assert [cycles[0], cycles[len(cycles) // 2], cycles[-1]] == exp["cycles"]
    assert list(read_events(path)) == exp["events"]
    info = inspect(path)
    assert info.format_version == "1" and info.summary_present and not info.truncated
    assert info.channels["/control/cycle"] == exp["n_cycles"]


def test_format_1_is_still_written_on_request(tmp_path: Path) -> None:
    path = tmp_path / "old.mcap"
    rec = McapRecorder(path, encoding="json")
    rec.cycle(_record(3), 1)
    rec.frame("tx", 0.5, 0x20, b"\xaa")
    rec.close()
    [c] = read_cycles(path)
    assert c == {**json.loads(json.dumps(_record(3).as_json())), "log_time_ns": 1}
    assert read_metadata(path)["format_version"] == "1"
    with pytest.raises(ValueError, match="unknown log encoding"):
        McapRecorder(tmp_path / "x.mcap", encoding="xml")  # type: ignore[arg-type]


def test_not_an_mcap_is_one_clear_error(tmp_path: Path) -> None:
    f = tmp_path / "x.mcap"
    f.write_bytes(b"PK\x03\x04" + b"\0" * 100)
    with pytest.raises(RecordingError, match=r"x\.mcap: not an MCAP file"):
        inspect(f)
    with pytest.raises(RecordingError, match="not an MCAP file"):
        list(read_cycles(f))
    with pytest.raises(RecordingError, match="file not found"):
        inspect(tmp_path / "none.mcap")
    with pytest.raises(RecordingError, match="is a directory"):
        inspect(tmp_path)


_floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
_opt = st.one_of(st.none(), _floats)
_four = st.tuples(_floats, _floats, _floats, _floats)
_est = st.tuples(_opt, _opt, _opt, _opt)
_uint = st.integers(0, 2**63)


@st.composite
def cycle_records(draw: st.DrawFn) -> CycleRecord:
    outputs = draw(st.one_of(st.none(), st.builds(CornerOutputs, *([_est] * len(OUTPUT_FIELDS)))))
    return CycleRecord(
        cycle=draw(_uint),
        t=draw(_floats),
        mode=draw(st.text(max_size=300)),
        failsafe=draw(st.tuples(*([st.booleans()] * 4))),
        heave_accel=draw(_opt),
        roll_rate=draw(_opt),
        pitch_rate=draw(_opt),
        travel_in=draw(_four),
        current=draw(_four),
        duty=draw(_four),
        sent=draw(st.booleans()),
        lateness_us=draw(_opt),
        missed=draw(st.integers(0, 2**32 - 1)),
        sync_cycle=draw(st.one_of(st.none(), _uint)),
        exec_us=draw(_floats),
        outputs=outputs,
    )


@settings(max_examples=300, deadline=None)
@given(record=cycle_records())
def test_the_struct_encoder_writes_what_the_protobuf_library_writes(record: CycleRecord) -> None:
    """encode_cycle packs CycleRecords itself (for speed): the message it writes is the one the
    library builds, for any values (NaN, inf, out of float32 range, long modes, big ints)."""
    fast = schemas.encode_cycle(record)
    library = schemas.cycle_message(record).SerializeToString()
    assert pb.ControlCycle.FromString(fast).SerializeToString() == library


# ---- the readers' fast paths return what the library path returns ---------------------------


def _library_cycle_dict(data: bytes) -> dict[str, Any] | type[Exception]:
    try:
        return schemas.cycle_dict(pb.ControlCycle.FromString(data))
    except Exception as exc:  # the library's DecodeError on bytes that are not a message
        return type(exc)


def _fast_cycle_dict(data: bytes) -> dict[str, Any] | type[Exception]:
    try:
        return schemas.decode_cycle_dict(data)
    except Exception as exc:
        return type(exc)


def _same(a: Any, b: Any) -> bool:
    """Equal values, keys in the same order, NaN equal to NaN and -0.0 not equal to 0.0."""
    return repr(a) == repr(b)


@settings(max_examples=400, deadline=None)
@given(
    record=cycle_records(), flip=st.none() | st.tuples(st.integers(0, 10_000), st.integers(1, 255))
)
def test_the_fast_cycle_decoder_returns_what_the_library_path_returns(
    record: CycleRecord, flip: tuple[int, int] | None
) -> None:
    """decode_cycle_dict reads the writer's layout with struct (and falls back to the library
    for anything else): the same dict as ControlCycle.FromString + cycle_dict for any record
    (NaN, inf, -0.0, None, extremes, long modes), also with one byte of it changed."""
    data = schemas.encode_cycle(record)
    if flip is not None:
        at, mask = flip
        damaged = bytearray(data)
        damaged[at % len(damaged)] ^= mask
        data = bytes(damaged)
    assert _same(_fast_cycle_dict(data), _library_cycle_dict(data))


@settings(max_examples=300, deadline=None)
@given(
    fields=st.fixed_dictionaries(
        {},
        optional={
            "cycle": st.integers(0, 2**64 - 1),
            "t": st.floats(width=64),
            "mode": st.text(max_size=3),
            "failsafe": st.lists(st.booleans(), max_size=5),
            "heave_accel": st.floats(width=32),
            "travel_in": st.lists(st.floats(width=32), max_size=5),
            "current": st.lists(st.floats(width=64), min_size=3, max_size=5),
            "duty": st.lists(st.floats(width=64), min_size=4, max_size=4),
            "sent": st.booleans(),
            "missed": st.integers(0, 2**32 - 1),
            "sync_cycle": st.integers(0, 2**64 - 1),
            "exec_us": st.floats(width=32),
            "alpha": st.lists(st.floats(width=32), min_size=3, max_size=5),
            "tire_force": st.lists(st.floats(width=32), min_size=4, max_size=4),
        },
    ),
    tail=st.binary(max_size=8),
)
def test_the_fast_cycle_decoder_on_messages_the_writer_does_not_make(
    fields: dict[str, Any], tail: bytes
) -> None:
    """Partial messages (fields absent, other lengths) as the library writes them, with
    arbitrary bytes appended (unknown fields, damage): the fast path never returns anything
    but what the library path returns (or raises what it raises)."""
    data = schemas.cycle_message(fields).SerializeToString() + tail
    assert _same(_fast_cycle_dict(data), _library_cycle_dict(data))


def test_the_fast_cycle_decoder_takes_the_struct_path_for_what_the_daemon_writes() -> None:
    """The fast path is not silently the fallback: the daemon's records decode without the
    library (a ControlCycle that raises on parsing proves it is not called)."""
    records = [_record(k, outputs=k % 4 != 0) for k in range(40)]
    for r in records:
        assert schemas._fast_cycle_dict(schemas.encode_cycle(r)) is not None


@settings(max_examples=300, deadline=None)
@given(
    ts=st.one_of(
        st.floats(width=64),
        st.sampled_from([0.0, -0.0, 1e-300, 5e-324, 1e-10, 1.8e10, 1.9e10, 0.050565929123233]),
    ),
    us=st.integers(1, 17_000_000_000_000_000),
)
def test_the_bus_timestamp_in_publish_time_reads_back_as_the_same_float(ts: float, us: int) -> None:
    """timestamp_ns gives the ns whose correctly rounded / 1e9 is the same float64, or None
    (then the frame carries the field); SocketCAN's microsecond timestamps always fit, and so
    does any float64 from 1e7 s on (its step is over 2 ns there: wall-clock time)."""
    ns = schemas.timestamp_ns(ts)
    if ns is not None:
        assert schemas.timestamp_from_ns(ns).hex() == ts.hex()
        assert 0 < ns < 2**64
    elif 1e7 <= ts < 1.8e10:
        pytest.fail(f"{ts!r} should fit in publish_time")
    socketcan = us / 1e6  # struct timeval: whole microseconds
    ns = schemas.timestamp_ns(socketcan)
    assert ns is not None  # the nanosecond nearest the float's exact value
    assert abs(Fraction(ns, 10**9) - Fraction(socketcan)) <= Fraction(1, 2 * 10**9)
    assert schemas.timestamp_from_ns(ns).hex() == socketcan.hex()


def test_frames_carry_the_bus_timestamp_in_publish_time_and_read_back_exactly(
    tmp_path: Path,
) -> None:
    """A frame's bus timestamp is the MCAP publish_time (not a field: smaller logs) when it
    reads back as the same float; otherwise the field. Every reader returns it bit for bit."""
    from mcap.reader import make_reader

    stamps = [1.7e9 + 0.000123, 12.345678, 0.0, -0.0, -1.5, 1e-12, 2e10, math.inf, math.nan]
    path = tmp_path / "run.mcap"
    rec = McapRecorder(path)
    for i, ts in enumerate(stamps):
        rec.frame("rx", ts, 0x100 + i, bytes([i]), log_time_ns=1_000 + i)
    rec.close()
    got = [f.timestamp for f in read_frames(path)]
    assert [t.hex() for t in got] == [t.hex() for t in stamps]
    as_json = [p["timestamp"] for _, _, p in iter_mcap_json(path, ["/can/rx"])]
    assert [t.hex() for t in as_json] == [t.hex() for t in stamps]
    with path.open("rb") as f:
        msgs = [(m.publish_time, m.log_time, m.data) for _, _, m in make_reader(f).iter_messages()]
    has_field = [pb.CanFrame.FromString(d).HasField("timestamp") for _, _, d in msgs]
    assert has_field == [False, False, True, True, True, True, True, True, True]
    # the float nearest 1.7e9 s + 123 us is 24 ns after it (float64 steps of 238 ns there)
    assert msgs[0][0] == 1_700_000_000_000_123_024 and msgs[1][0] == 12_345_678_000
    assert [m[1] for m in msgs] == [1_000 + i for i in range(len(stamps))]  # log time kept


def _library_frame_fields(data: bytes) -> Any:
    try:
        m = pb.CanFrame.FromString(data)
    except Exception as exc:
        return type(exc)
    ts = m.timestamp if m.HasField("timestamp") else None
    flags = (m.extended, m.remote, m.error, m.fd, m.bitrate_switch, m.error_state_indicator)
    return (ts, m.id, *flags, m.dlc, m.data)


def _fast_frame_fields(data: bytes) -> Any:
    try:
        return schemas.frame_fields(data)
    except Exception as exc:
        return type(exc)


@settings(max_examples=400, deadline=None)
@given(
    frame=st.fixed_dictionaries(
        {},
        optional={
            "timestamp": st.floats(width=64),
            "id": st.integers(0, 2**32 - 1),
            "extended": st.booleans(),
            "remote": st.booleans(),
            "error": st.booleans(),
            "fd": st.booleans(),
            "bitrate_switch": st.booleans(),
            "error_state_indicator": st.booleans(),
            "dlc": st.integers(0, 2**32 - 1),
            "data": st.binary(max_size=200),
        },
    ),
    tail=st.binary(max_size=6),
    flip=st.none() | st.tuples(st.integers(0, 300), st.integers(1, 255)),
)
def test_the_fast_frame_decoder_returns_what_the_library_returns(
    frame: dict[str, Any], tail: bytes, flip: tuple[int, int] | None
) -> None:
    """frame_fields reads the writer's CanFrame layout byte by byte (the library otherwise):
    the same fields as the library for any frame (timestamp present or not, NaN, -0.0, big
    ids and lengths, FD payloads), with bytes appended or one byte changed."""
    data = pb.CanFrame(**frame).SerializeToString() + tail
    if flip is not None and data:
        damaged = bytearray(data)
        damaged[flip[0] % len(damaged)] ^= flip[1]
        data = bytes(damaged)
    assert _same(_fast_frame_fields(data), _library_frame_fields(data))


def test_the_fast_frame_decoder_takes_its_path_for_what_the_recorder_writes(
    tmp_path: Path,
) -> None:
    path = tmp_path / "run.mcap"
    rec = McapRecorder(path)
    rec.frame("rx", 1.7e9 + 0.5, 0x7FF, bytes(8), dlc=8, log_time_ns=1)
    rec.frame("tx", 12.0, 0x18FF0001, bytes(64), is_extended=True, is_fd=True, log_time_ns=2)
    rec.frame("rx", 13.0, 0x123, b"", is_remote=True, dlc=8, log_time_ns=3)
    rec.close()
    from semiactive.recording.scan import McapScan

    payloads = [m[3] for m in McapScan(path, topics=frozenset({"/can/rx", "/can/tx"})).messages()]
    assert len(payloads) == 3
    assert all(schemas._fast_frame_fields(d) is not None for d in payloads)


def test_frames_read_are_ordinary_frozen_recorded_frames(tmp_path: Path) -> None:
    """The reader builds frames through a twin class (then __class__ = RecordedFrame): they
    are RecordedFrames like any other: frozen, equal and hashed as constructed ones."""
    path = tmp_path / "run.mcap"
    rec = McapRecorder(path)
    rec.frame("tx", 1.7e9 + 0.25, 0x100, b"\x01\x02", log_time_ns=5)
    rec.close()
    [fr] = read_frames(path)
    assert type(fr) is RecordedFrame
    made = RecordedFrame(
        timestamp=1.7e9 + 0.25, arbitration_id=0x100, data=b"\x01\x02", direction="tx"
    )
    assert fr == made and hash(fr) == hash(made) and {fr: 1}[made] == 1
    with pytest.raises(dataclasses.FrozenInstanceError):
        fr.arbitration_id = 5  # type: ignore[misc]
    assert dataclasses.replace(fr, dlc=8).dlc == 8 and dataclasses.asdict(fr)["direction"] == "tx"


def test_the_readers_fall_back_to_the_library_for_other_layouts(tmp_path: Path) -> None:
    """A partial cycle (no failsafe array) and a frame with a 200-byte payload are not in the
    fast layouts: read_cycles / read_frames decode them with the library, same values."""
    path = tmp_path / "run.mcap"
    rec = McapRecorder(path)
    rec.cycle({"cycle": 3, "mode": "INIT", "alpha": [0.5, math.nan]}, log_time_ns=7)
    rec.frame("rx", 2.5, 0x7FF, bytes(range(200)), log_time_ns=8)  # data length >= 0x80
    rec.close()
    from semiactive.recording.scan import McapScan

    raw = [m[3] for m in McapScan(path).messages()]
    assert schemas._fast_cycle_dict(raw[0]) is None and schemas._fast_frame_fields(raw[1]) is None
    [cyc] = read_cycles(path)
    expected = {**schemas.cycle_dict(pb.ControlCycle.FromString(raw[0])), "log_time_ns": 7}
    assert _same(cyc, expected) and cyc["alpha"] == [0.5, None]
    [fr] = read_frames(path)
    assert fr.data == bytes(range(200)) and fr.timestamp == 2.5 and fr.arbitration_id == 0x7FF


def test_iter_mcap_json_gives_cycles_without_log_time_ns(tmp_path: Path) -> None:
    """iter_mcap_json yields the log time beside the payload (read_cycles adds it as a key):
    its cycle payloads are the records as written, in both formats."""
    for encoding in ("protobuf", "json"):
        path = tmp_path / f"{encoding}.mcap"
        rec = McapRecorder(path, encoding=encoding)
        rec.cycle(_record(3), log_time_ns=9)
        rec.close()
        [(topic, t_ns, payload)] = iter_mcap_json(path, ["/control/cycle"])
        assert (topic, t_ns) == ("/control/cycle", 9) and "log_time_ns" not in payload
        assert [c["log_time_ns"] for c in read_cycles(path)] == [9]


def test_an_event_without_fields_has_an_empty_json_object(tmp_path: Path) -> None:
    """``fields_json`` is ``{}``, never "": every event's field parses with json.loads (issue
    22 item 4: a `waiting` event had "")."""
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    path = tmp_path / "run.mcap"
    rec = McapRecorder(path)
    rec.event("waiting", "waiting for sensors", 1)
    rec.event("mode", "a -> b", 2, old="a")
    rec.close()
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        texts = [msg.fields_json for _, _, _, msg in reader.iter_decoded_messages()]
    assert texts == ["{}", '{"old":"a"}']
    assert [json.loads(t) for t in texts] == [{}, {"old": "a"}]
    assert [e["kind"] for e in read_events(path)] == ["waiting", "mode"]


def test_every_chunk_has_the_message_indexes_foxglove_needs(tmp_path: Path) -> None:
    """Foxglove's indexed reader (@mcap/core McapIndexedReader) refuses a chunk index without
    message indexes (issue 22 item 1): every chunk lists each of its channels' messages, and
    the statistics count every message (the interop tier reads the file with the real client).
    """
    from mcap.reader import make_reader

    path = tmp_path / "run.mcap"
    rec = McapRecorder(path, chunk_size=4096)  # several chunks
    n = 0
    for i in range(400):
        rec.frame("rx", 1.0 + i * 1e-3, 0x30, bytes([i % 256]) * 8, log_time_ns=10 + i * 1000)
        rec.frame("tx", 0.0, 0x40, b"\x00" * 8, log_time_ns=11 + i * 1000)
        n += 2
        if i % 50 == 0:
            rec.event("waiting", "w", 12 + i * 1000)
            n += 1
    rec.close()
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert len(summary.chunk_indexes) > 3
        indexed = 0
        for ci in summary.chunk_indexes:
            assert ci.message_index_length > 0 and ci.message_index_offsets
            for offset in ci.message_index_offsets.values():
                fh.seek(offset)
                head = fh.read(15)
                assert head[0] == 0x07  # a MessageIndex record
                entries_len = int.from_bytes(head[11:15], "little")
                indexed += entries_len // 16
        assert indexed == n == summary.statistics.message_count
        counts = {
            summary.channels[c].topic: k
            for c, k in summary.statistics.channel_message_counts.items()
        }
        assert counts == {"/can/rx": 400, "/can/tx": 400, "/events": 8}
    assert sum(1 for _ in read_frames(path)) == 800
