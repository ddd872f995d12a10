"""Damaged logs (issue 14 item 10): a SIGKILLed writer's file is read up to what was written,
inspect() says how much was lost, and no truncation or bit flip makes a reader raise anything
but a RecordingError naming the file (with allow_truncated: nothing, a prefix is returned)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from semiactive.recording import (
    CornerOutputs,
    CycleRecord,
    McapRecorder,
    RecordingError,
    inspect,
    read_cycles,
    read_events,
    read_frames,
    read_metadata,
)

DATA = Path(__file__).resolve().parents[1] / "data"


def _cycle(k: int) -> CycleRecord:
    four = (0.01 * k, -0.02, None, 3.0)
    return CycleRecord(
        cycle=k,
        t=k * 1e-3,
        mode="ACTIVE",
        failsafe=(False,) * 4,
        heave_accel=0.1 * (k % 7),
        roll_rate=0.0,
        pitch_rate=0.01,
        travel_in=(0.001, 0.002, 0.003, 0.004),
        current=(0.5, 1.0, 1.5, 2.0 + k * 1e-4),
        duty=(0.1, 0.2, 0.3, 0.4),
        sent=True,
        lateness_us=None,
        missed=0,
        sync_cycle=k,
        exec_us=150.0,
        outputs=CornerOutputs(*([four] * 12)),
    )


def _write(path: Path, n: int, encoding: str = "protobuf", chunk_size: int = 4096) -> None:
    rec = McapRecorder(path, {"vehicle": "test"}, chunk_size=chunk_size, encoding=encoding)  # type: ignore[arg-type]
    rec.event("mode", "INIT -> ACTIVE", 0, old="INIT", new="ACTIVE")
    for k in range(n):
        rec.frame("rx", k * 1e-3, 0x30 + k % 3, bytes([k % 256]) * 7, log_time_ns=k * 10**6)
        rec.cycle(_cycle(k), k * 10**6 + 1)
    rec.event("stop", "stopping", n * 10**6)
    rec.close()


@pytest.fixture(scope="module")
def good_logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, bytes]:
    d = tmp_path_factory.mktemp("logs")
    out = {}
    for enc in ("protobuf", "json"):
        p = d / f"{enc}.mcap"
        _write(p, 300, enc)
        out[enc] = p.read_bytes()
    out["v1-fixture"] = (DATA / "json_log_v1.mcap").read_bytes()
    return out


def test_inspect_a_complete_file(tmp_path: Path) -> None:
    p = tmp_path / "run.mcap"
    _write(p, 200)
    info = inspect(p)
    assert info.format_version == "2" and info.summary_present and not info.truncated
    assert info.bytes_readable == info.bytes_total == p.stat().st_size and info.bytes_lost == 0
    assert info.channels == {
        "/can/rx": 200,
        "/can/tx": 0,
        "/control/cycle": 200,
        "/events": 2,
        "/status": 0,
    }
    assert (info.start_ns, info.end_ns) == (0, 200 * 10**6)
    assert info.metadata["vehicle"] == "test" and info.damage is None
    assert "complete" in info.describe()


_KILLED_WRITER = textwrap.dedent(
    """
    import sys, can
    from semiactive.recording import McapRecorder
    rec = McapRecorder(sys.argv[1], {"vehicle": "killed"}, chunk_size=8192)
    k = 0
    while True:  # until SIGKILL: no summary, no footer, the last chunk half-built
        rec.frame("rx", k * 1e-3, 0x31, bytes([k % 256]) * 8, log_time_ns=k)
        rec.cycle({"cycle": k, "t": k * 1e-3, "mode": "ACTIVE"}, k)
        k += 1
        if k % 500 == 0:
            rec._file.flush()
            print(k, flush=True)
    """
)


def test_a_sigkilled_writer_leaves_a_file_that_inspect_and_the_readers_recover(
    tmp_path: Path,
) -> None:
    """The writer is really SIGKILLed mid-run: mcap's own summary reader raises on the file;
    inspect() recovers it and says how much is lost; the readers raise a clear error, or
    (allow_truncated) yield every complete record."""
    from mcap.reader import make_reader

    path = tmp_path / "killed.mcap"
    proc = subprocess.Popen(
        [sys.executable, "-c", _KILLED_WRITER, str(path)], stdout=subprocess.PIPE, text=True
    )
    assert proc.stdout is not None
    for line in proc.stdout:
        if int(line) >= 3000:
            break
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    with open(path, "rb") as fh, pytest.raises(Exception):  # noqa: B017 - what issue 14 saw
        make_reader(fh).get_summary()
    info = inspect(path)
    assert not info.summary_present and info.truncated
    assert 0 < info.bytes_readable <= info.bytes_total == path.stat().st_size
    assert info.metadata["vehicle"] == "killed" and info.format_version == "2"
    assert info.damage is not None and "truncated" in info.damage
    n = info.channels["/control/cycle"]
    assert n >= 2500 and info.channels["/can/rx"] in (n, n + 1)
    with pytest.raises(RecordingError, match=r"killed\.mcap: truncated MCAP .*allow_truncated"):
        list(read_cycles(path))
    cycles = list(read_cycles(path, allow_truncated=True))
    assert [c["cycle"] for c in cycles] == list(range(n))
    assert len(list(read_frames(path, allow_truncated=True))) == info.channels["/can/rx"]
    assert read_metadata(path)["vehicle"] == "killed"


def test_inspect_an_empty_or_magic_only_file_says_so(tmp_path: Path) -> None:
    for content in (b"", b"\x89MCA", b"\x89MCAP0\r\n"):
        p = tmp_path / "k.mcap"
        p.write_bytes(content)
        info = inspect(p)
        assert info.truncated and not info.summary_present and info.channels == {}
        assert info.bytes_total == len(content) and info.damage


def test_a_flipped_chunk_opcode_does_not_drop_the_chunk_silently(tmp_path: Path) -> None:
    """A chunk whose opcode is damaged into another record kind (message index, a user
    opcode) must stop the read there, not skip the chunk and read on."""
    p = tmp_path / "run.mcap"
    _write(p, 300)
    data = p.read_bytes()
    from semiactive.recording.scan import OP_CHUNK, McapScan

    offsets = _record_offsets(data)
    chunks = [o for o, op in offsets if op == OP_CHUNK]
    assert len(chunks) >= 3
    full = [c["cycle"] for c in read_cycles(p)]
    for new_op in (0x07, 0x86, 0x0E, 0x02):
        bad = bytearray(data)
        bad[chunks[1]] = new_op
        q = tmp_path / f"bad{new_op:x}.mcap"
        q.write_bytes(bytes(bad))
        got = [c["cycle"] for c in read_cycles(q, allow_truncated=True)]
        assert got == full[: len(got)] and len(got) < len(full)
        with pytest.raises(RecordingError, match=r"(corrupted|truncated) MCAP"):
            list(read_cycles(q))
        scan = McapScan(q)
        list(scan.messages())
        assert scan.readable_end == chunks[1]


def _record_offsets(data: bytes) -> list[tuple[int, int]]:
    import struct

    pos, out = 8, []
    while pos + 9 <= len(data):
        op, length = struct.unpack_from("<BQ", data, pos)
        out.append((pos, op))
        if op == 0x02:
            break
        pos += 9 + length
    return out


def _all(path: Path, allow: bool) -> dict[str, Any]:
    return {
        "frames": [
            (f.timestamp, f.arbitration_id, f.data)
            for f in read_frames(path, allow_truncated=allow)
        ],
        "cycles": list(read_cycles(path, allow_truncated=allow)),
        "events": list(read_events(path, allow_truncated=allow)),
    }


def _is_prefix(part: list[Any], whole: list[Any]) -> bool:
    return part == whole[: len(part)]


def _check_damaged(path: Path, full: dict[str, Any]) -> None:
    """The fuzz property for one damaged file."""
    for reader in (read_frames, read_cycles, read_events):
        try:
            list(reader(path))  # type: ignore[operator]
        except RecordingError as exc:
            text = str(exc)
            assert path.name in text and "\n" not in text
    try:
        read_metadata(path)
        info = inspect(path)
    except RecordingError as exc:
        # the magic bytes were hit, or the metadata record (its CRC-32 or format_version,
        # issue 25 item 10: the config a replay would run is not trusted)
        text = str(exc)
        assert "not an MCAP file" in text or "metadata record" in text or "format_version" in text
        assert "\n" not in text
        if "not an MCAP file" in text:
            return
        info = inspect(path)
        assert info.truncated and info.damage is not None
        return
    assert 0 <= info.bytes_readable <= info.bytes_total
    got = _all(path, True)
    for key, records in got.items():
        assert _is_prefix(records, full[key]), key
    assert info.channels.get("/control/cycle", 0) >= len(got["cycles"])


_FUZZ = settings(
    max_examples=150,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


@pytest.mark.parametrize("kind", ["protobuf", "json", "v1-fixture"])
@_FUZZ
@given(data=st.data())
def test_fuzz_truncated_files(
    kind: str, data: st.DataObject, good_logs: dict[str, bytes], tmp_path: Path
) -> None:
    blob = good_logs[kind]
    cut = data.draw(st.integers(0, len(blob) - 1), label="cut")
    path = tmp_path / f"{kind}.mcap"
    path.write_bytes(blob)
    full = _all(path, False)
    path.write_bytes(blob[:cut])
    if cut == 0:
        with pytest.raises(RecordingError, match="empty file"):
            list(read_frames(path))
        assert inspect(path).truncated
        return
    _check_damaged(path, full)
    info = inspect(path)
    assert info.truncated and not info.summary_present and info.bytes_total == cut


@pytest.mark.parametrize("kind", ["protobuf", "json", "v1-fixture"])
@_FUZZ
@given(data=st.data())
def test_fuzz_bit_flipped_files(
    kind: str, data: st.DataObject, good_logs: dict[str, bytes], tmp_path: Path
) -> None:
    blob = bytearray(good_logs[kind])
    path = tmp_path / f"{kind}.mcap"
    path.write_bytes(bytes(blob))
    full = _all(path, False)
    flips = data.draw(
        st.lists(
            st.tuples(st.integers(0, len(blob) - 1), st.integers(0, 7)), min_size=1, max_size=3
        ),
        label="flips",
    )
    for at, bit in flips:
        blob[at] ^= 1 << bit
    path.write_bytes(bytes(blob))
    _check_damaged(path, full)


def test_readers_report_the_damage_and_where(tmp_path: Path) -> None:
    p = tmp_path / "run.mcap"
    _write(p, 300)
    data = bytearray(p.read_bytes())
    chunks = [o for o, op in _record_offsets(bytes(data)) if op == 0x06]
    data[chunks[2] + 60] ^= 0x10  # inside the compressed records of the third chunk
    p.write_bytes(bytes(data))
    with pytest.raises(
        RecordingError, match=rf"run\.mcap: corrupted MCAP \(.* at byte {chunks[2]} of"
    ):
        list(read_frames(p))
    info = inspect(p)
    assert info.truncated and info.bytes_readable == chunks[2] and info.summary_present is False
    assert info.damage is not None and f"at byte {chunks[2]}" in info.damage
