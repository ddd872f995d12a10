"""The daemon's MCAP log: queue + writer thread, rotation, drops counted, write failure survived."""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path
from typing import Any

import can
import pytest

from semiactive.config import LoggingConfig
from semiactive.daemon.logwriter import RunLog
from semiactive.errors import UserError
from semiactive.recording import read_cycles, read_events, read_frames, read_metadata


def _msg(i: int) -> can.Message:
    return can.Message(arbitration_id=0x100 + (i % 4), data=bytes([i % 256] * 8), timestamp=i)


def test_frames_cycles_and_events_land_in_one_file(tmp_path: Path) -> None:
    log = RunLog(LoggingConfig(directory=str(tmp_path)), {"vehicle": "test"}, run_name="run")
    log.start()
    for i in range(50):
        log.frame("rx" if i % 2 else "tx", _msg(i), i * 1000)
        log.cycle({"cycle": i, "current": [1.0, 2.0, 3.0, 4.0]}, i * 1000)
    log.event("mode", "mode INIT -> WAIT_SENSORS: test", 7, old="INIT", new="WAIT_SENSORS")
    log.close()
    assert log.files == [tmp_path / "run-0001.mcap"]
    frames = list(read_frames(log.files[0]))
    assert len(frames) == 50
    assert sum(f.direction == "tx" for f in frames) == 25
    assert frames[3].data == bytes([3] * 8)
    assert [c["cycle"] for c in read_cycles(log.files[0])] == list(range(50))
    [event] = read_events(log.files[0])
    assert event["kind"] == "mode" and event["new"] == "WAIT_SENSORS"
    assert read_metadata(log.files[0])["vehicle"] == "test"
    assert (log.written, log.dropped, log.failed) == (101, 0, None)


def test_rotation_by_size_splits_the_run_without_losing_records(tmp_path: Path) -> None:
    cfg = LoggingConfig(directory=str(tmp_path), rotate_bytes=20_000)
    log = RunLog(cfg, {}, run_name="run")
    log.start()
    n = 6000
    for i in range(n):
        log.frame("rx", _msg(i))
    log.close()
    assert len(log.files) >= 2
    assert [p.name for p in log.files][:2] == ["run-0001.mcap", "run-0002.mcap"]
    total = sum(len(list(read_frames(p))) for p in log.files)
    assert total == n and log.dropped == 0
    assert [read_metadata(p)["part"] for p in log.files] == [
        str(i + 1) for i in range(len(log.files))
    ]


def test_a_full_queue_drops_and_counts_instead_of_blocking(tmp_path: Path) -> None:
    cfg = LoggingConfig(directory=str(tmp_path), queue_size=10)
    log = RunLog(cfg, {}, run_name="run")
    gate = threading.Event()
    original = log._write

    def slow_write(item: tuple[Any, ...]) -> None:
        gate.wait(10)  # the writer is stuck (slow disk) until the producer is done
        original(item)

    log._write = slow_write  # type: ignore[method-assign]
    log.start()
    for i in range(100):
        log.frame("tx", _msg(i))  # must return at once even though nothing is written
    gate.set()
    log.close()
    written = len(list(read_frames(log.files[0])))
    assert log.dropped > 0
    assert written + log.dropped == 100


def test_a_write_error_stops_logging_with_one_message(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    log = RunLog(LoggingConfig(directory=str(tmp_path)), {}, run_name="run")
    log.start()
    log.frame("rx", _msg(0))

    def disk_full(item: tuple[Any, ...]) -> None:
        raise OSError(28, "No space left on device")

    log._write = disk_full  # type: ignore[method-assign]
    with caplog.at_level("ERROR", logger="semiactive.daemon"):
        for i in range(20):
            log.frame("rx", _msg(i))
        log.close()
    assert log.failed is not None and "No space left on device" in log.failed
    errors = [r for r in caplog.records if "logging stopped" in r.getMessage()]
    assert len(errors) == 1
    assert log.dropped >= 19  # after the failure everything is counted, nothing raised


def test_an_unwritable_directory_is_a_clear_error(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    log = RunLog(LoggingConfig(directory=str(blocker / "logs")), {})
    with pytest.raises(UserError, match="cannot write logs to"):
        log.start()


def test_writer_thread_priority_outcome_is_reported(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    log = RunLog(LoggingConfig(directory=str(tmp_path)), {}, run_name="run")
    assert log.set_fifo_priority(10) == "not applied (writer not started)"
    log.start()
    seen: list[tuple[int, int]] = []

    def refuse(tid: int, policy: int, param: object) -> None:
        seen.append((tid, policy))
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr("os.sched_setscheduler", refuse)
    assert log.set_fifo_priority(10) == "not applied (not permitted)"
    log.close()
    # It addressed the writer thread itself, not the process.
    assert log._thread is not None and seen == [(log._thread.native_id, os.SCHED_FIFO)]


def test_close_bounds_the_backlog_and_counts_what_it_drops(tmp_path: Path) -> None:
    # A writer that manages ~1000 records/s (a slow CPU) with 20 000 queued at stop: close()
    # must return after ~close_timeout, with a complete file and the rest counted as dropped.
    cfg = LoggingConfig(directory=str(tmp_path), queue_size=50_000, close_timeout=0.3)
    log = RunLog(cfg, {}, run_name="run")
    gate = threading.Event()
    original = log._write

    def slow_write(item: tuple[Any, ...]) -> None:
        gate.wait(10)
        time.sleep(0.001)
        original(item)

    log._write = slow_write  # type: ignore[method-assign]
    log.start()
    n = 20_000
    for i in range(n):
        log.frame("rx", _msg(i))
    log.event("stop", "failsafe command sent")  # queued last: still written
    gate.set()
    t0 = time.monotonic()
    log.close()
    took = time.monotonic() - t0
    assert took < 0.3 + 1.0, took
    assert log.close_seconds is not None and log.close_seconds == pytest.approx(took, abs=0.05)
    written = len(list(read_frames(log.files[0])))  # a complete file, footer and all
    assert 0 < written < n
    assert log.dropped_at_close > 0
    assert written + log.dropped == n and log.dropped == log.dropped_at_close
    assert log.stats()["dropped_at_close"] == log.dropped_at_close
    events = list(read_events(log.files[0]))
    assert [e["kind"] for e in events] == ["stop", "log"]
    assert events[1]["dropped_at_close"] == log.dropped_at_close


def test_close_with_a_full_queue_still_finishes(tmp_path: Path) -> None:
    # the sentinel does not fit into a full queue: the writer stops at the deadline anyway
    cfg = LoggingConfig(directory=str(tmp_path), queue_size=100, close_timeout=0.2)
    log = RunLog(cfg, {}, run_name="run")
    gate = threading.Event()
    original = log._write

    def slow_write(item: tuple[Any, ...]) -> None:
        gate.wait(10)
        time.sleep(0.01)
        original(item)

    log._write = slow_write  # type: ignore[method-assign]
    log.start()
    for i in range(300):
        log.frame("rx", _msg(i))
    assert log._queue.full()
    gate.set()
    t0 = time.monotonic()
    log.close()
    assert time.monotonic() - t0 < 1.5
    written = len(list(read_frames(log.files[0])))
    assert written + log.dropped == 300 and log.dropped_at_close > 0


def test_close_writes_a_small_backlog_completely(tmp_path: Path) -> None:
    log = RunLog(LoggingConfig(directory=str(tmp_path)), {}, run_name="run")
    log.start()
    for i in range(2000):
        log.frame("rx", _msg(i))
    log.close()
    assert len(list(read_frames(log.files[0]))) == 2000
    assert (log.dropped, log.dropped_at_close) == (0, 0)
