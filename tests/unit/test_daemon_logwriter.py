"""The daemon's MCAP log: queue + writer thread, rotation, drops counted, write failure survived."""

from __future__ import annotations

import fcntl
import os
import stat
import threading
import time
from pathlib import Path
from typing import Any

import can
import pytest

from semiactive.config import LoggingConfig
from semiactive.daemon.logwriter import RunLog, apply_retention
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


# ---- names: exclusive create, never overwrite (issue 14 item 8) ----------------------------


def ROOMY(directory: Path) -> int:
    """A disk with room to spare: the free-space rule of the retention never fires."""
    return 1 << 50


T_SAME_SECOND = 1_797_300_000.25
"""A fixed wall-clock time [s since the epoch]: two daemons started in the same second."""


def _fill(log: RunLog, tag: int, n: int) -> None:
    for i in range(n):
        log.frame("tx", can.Message(arbitration_id=0x200 + tag, data=bytes([tag] * 8)), i)
        log.cycle({"cycle": tag * 1_000_000 + i}, i)  # the run's tag in its cycle numbers
    log.event("stop", f"run {tag} stopping", n)


def test_two_runs_in_the_same_second_get_two_files_and_keep_every_record(tmp_path: Path) -> None:
    cfg = LoggingConfig(directory=str(tmp_path))
    a = RunLog(cfg, {"daemon": "a"}, wall_clock=lambda: T_SAME_SECOND, disk_free=ROOMY)
    b = RunLog(cfg, {"daemon": "b"}, wall_clock=lambda: T_SAME_SECOND + 0.5, disk_free=ROOMY)
    a.start()
    b.start()  # both open at the same time, like two daemons started together
    _fill(a, 1, 3000)
    _fill(b, 2, 2000)
    a.close()
    b.close()
    [fa], [fb] = a.files, b.files
    assert fa != fb
    assert fa.name == "semiactive-20261215T020000Z-0001.mcap"
    assert fb.name == "semiactive-20261215T020000Z_2-0001.mcap"
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([fa.name, fb.name])
    for log, path, tag, n in ((a, fa, 1, 3000), (b, fb, 2, 2000)):
        frames = list(read_frames(path))  # complete, summary and all
        assert len(frames) == n and {f.data for f in frames} == {bytes([tag] * 8)}
        assert [c["cycle"] for c in read_cycles(path)] == [tag * 1_000_000 + i for i in range(n)]
        assert [e["message"] for e in read_events(path)] == [f"run {tag} stopping"]
        assert read_metadata(path)["run"] == path.name.removesuffix("-0001.mcap")
        assert log.dropped == 0


def test_a_given_run_name_that_is_taken_gets_a_suffix(tmp_path: Path) -> None:
    cfg = LoggingConfig(directory=str(tmp_path))
    a, b = RunLog(cfg, {}, run_name="run"), RunLog(cfg, {}, run_name="run")
    a.start()
    b.start()
    _fill(a, 1, 500)
    _fill(b, 2, 700)
    a.close()
    b.close()
    assert [p.name for p in a.files + b.files] == ["run-0001.mcap", "run_2-0001.mcap"]
    assert len(list(read_frames(a.files[0]))) == 500
    assert len(list(read_frames(b.files[0]))) == 700


def test_rotation_never_overwrites_a_file_that_appeared_meanwhile(tmp_path: Path) -> None:
    cfg = LoggingConfig(directory=str(tmp_path), rotate_bytes=20_000)
    log = RunLog(cfg, {}, run_name="run")
    log.start()
    foreign = tmp_path / "run-0002.mcap"
    foreign.write_bytes(b"another daemon's part 2")  # created after our start
    for i in range(4000):
        log.frame("rx", _msg(i))
    log.close()
    assert foreign.read_bytes() == b"another daemon's part 2"
    assert [p.name for p in log.files[:2]] == ["run-0001.mcap", "run_2-0002.mcap"]
    assert sum(len(list(read_frames(p))) for p in log.files) == 4000
    assert read_metadata(log.files[1])["run"] == "run_2"


def test_a_stale_part_of_an_older_run_with_the_same_name_is_left_alone(tmp_path: Path) -> None:
    # a vehicle PC without RTC may restart at the same time; retention removed part 1
    stale = tmp_path / "semiactive-20261215T020000Z-0002.mcap"
    stale.write_bytes(b"old part 2")
    log = RunLog(
        LoggingConfig(directory=str(tmp_path)),
        {},
        wall_clock=lambda: T_SAME_SECOND,
        disk_free=ROOMY,
    )
    log.start()
    log.close()
    assert log.files[0].name == "semiactive-20261215T020000Z_2-0001.mcap"
    assert stale.read_bytes() == b"old part 2"


def test_log_files_are_created_0644_under_umask_022(tmp_path: Path) -> None:
    old = os.umask(0o022)
    try:
        log = RunLog(LoggingConfig(directory=str(tmp_path)), {}, run_name="run")
        log.start()
        log.close()
    finally:
        os.umask(old)
    assert stat.S_IMODE(log.files[0].stat().st_mode) == 0o644


# ---- retention (issue 14 item 9) ---------------------------------------------------------

NOW = time.time()
"""The fake wall clock of the retention tests: the real time when the tests start, so the files
a run writes now have mtimes that agree with it; the old files get mtimes before it."""
HOUR = 3600.0


def _old_log(directory: Path, name: str, size: int, age_s: float) -> Path:
    p = directory / name
    p.write_bytes(b"\0" * size)
    os.utime(p, (NOW - age_s, NOW - age_s))
    return p


def _name(k: int) -> str:
    return f"semiactive-20261201T{k:02d}0000Z-0001.mcap"


def test_retention_deletes_the_oldest_closed_files_until_within_the_budget(
    tmp_path: Path,
) -> None:
    files = [_old_log(tmp_path, _name(k), 1000, (10 - k) * HOUR) for k in range(10)]
    deleted, problems = apply_retention(tmp_path, max_bytes=4500, max_age_s=None, now_s=NOW)
    assert problems == []
    assert [d.path for d in deleted] == files[:6]  # oldest first
    assert all(d.reason == "size" and d.size_bytes == 1000 for d in deleted)
    assert sorted(tmp_path.iterdir()) == files[6:]


def test_retention_by_age(tmp_path: Path) -> None:
    old = _old_log(tmp_path, _name(1), 10, 40 * 24 * HOUR)
    young = _old_log(tmp_path, _name(2), 10, 2 * 24 * HOUR)
    deleted, _ = apply_retention(tmp_path, max_bytes=None, max_age_s=30 * 24 * HOUR, now_s=NOW)
    assert [(d.path, d.reason) for d in deleted] == [(old, "age")]
    assert deleted[0].age_s == pytest.approx(40 * 24 * HOUR)
    assert young.exists()


def test_retention_keeps_the_disk_free_space(tmp_path: Path) -> None:
    files = [_old_log(tmp_path, _name(k), 1000, (10 - k) * HOUR) for k in range(6)]
    capacity = 10_000  # a fake file system: what our files do not use is free

    def free() -> int:
        return capacity - sum(p.stat().st_size for p in tmp_path.iterdir())

    deleted, _ = apply_retention(
        tmp_path, max_bytes=None, max_age_s=None, now_s=NOW, min_free_bytes=6500, free_bytes=free
    )
    assert [(d.path, d.reason) for d in deleted] == [(p, "free") for p in files[:3]]
    assert free() == 7000


def test_retention_never_touches_open_foreign_or_non_regular_files(tmp_path: Path) -> None:
    ours_open = _old_log(tmp_path, _name(1), 1000, 50 * HOUR)
    other_daemons = _old_log(tmp_path, _name(2), 1000, 49 * HOUR)
    foreign = [
        _old_log(tmp_path, name, 1000, 48 * HOUR)
        for name in ("drive-0001.mcap", "semiactive-notes.mcap", "semiactive-20261201T000000Z.txt")
    ]
    target = _old_log(tmp_path, "target.mcap", 1000, 48 * HOUR)
    link = tmp_path / _name(3)
    link.symlink_to(target)
    fifo = tmp_path / _name(4)
    os.mkfifo(fifo)
    closed = _old_log(tmp_path, _name(5), 1000, 47 * HOUR)
    fd = os.open(other_daemons, os.O_RDONLY)
    fcntl.flock(fd, fcntl.LOCK_EX)  # what another running daemon holds on its open file
    try:
        deleted, _ = apply_retention(
            tmp_path, max_bytes=1, max_age_s=HOUR, now_s=NOW, keep=frozenset({ours_open})
        )
    finally:
        os.close(fd)
    assert [d.path for d in deleted] == [closed]
    for p in (ours_open, other_daemons, *foreign, target, link, fifo):
        assert os.path.lexists(p), p


def test_a_run_applies_retention_at_start_with_an_event_per_deletion(tmp_path: Path) -> None:
    olds = [_old_log(tmp_path, _name(k), 30_000, (10 - k) * HOUR) for k in range(4)]
    cfg = LoggingConfig(directory=str(tmp_path), rotate_bytes=20_000, retention_max_bytes=70_000)
    log = RunLog(cfg, {}, wall_clock=lambda: NOW, disk_free=ROOMY)
    log.start()
    log.close()
    # 4 x 30 000 B of old logs and our new file, budget 70 000 B: the two oldest go
    assert [d.path for d in log.deleted] == olds[:2]
    assert [p.exists() for p in olds] == [False, False, True, True]
    events = [e for e in read_events(log.files[0]) if e["kind"] == "retention"]
    assert [Path(e["path"]) for e in events] == olds[:2]
    assert [e["reason"] for e in events] == ["size", "size"]
    assert "over logging.retention_max_bytes 70000" in events[0]["message"]


def test_rotation_applies_retention_and_never_deletes_the_open_file(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    olds = [_old_log(tmp_path, _name(k), 30_000, (10 - k) * HOUR) for k in range(4)]
    foreign = _old_log(tmp_path, "keep-me.mcap", 30_000, 100 * HOUR)
    cfg = LoggingConfig(directory=str(tmp_path), rotate_bytes=20_000, retention_max_bytes=200_000)
    log = RunLog(cfg, {}, wall_clock=lambda: NOW, disk_free=ROOMY)
    with caplog.at_level("INFO", logger="semiactive.daemon"):
        log.start()
        for i in range(30_000):  # ~75 kB per part (rotate_bytes + the last chunk)
            log.frame("rx", _msg(i))
        log.close()
    assert len(log.files) >= 6
    assert not any(p.exists() for p in olds)
    assert [d.path for d in log.deleted][:4] == olds  # the old ones first, oldest first
    assert foreign.read_bytes() == b"\0" * 30_000
    assert log.files[-1].exists() and log.files[-2].exists()  # the newest are kept
    ours = [p for p in tmp_path.iterdir() if p.name.startswith("semiactive-")]
    # the budget holds after the last rotation (the closed files); the open one grew since
    assert sum(p.stat().st_size for p in ours if p != log.files[-1]) <= 200_000
    journal = [r.getMessage() for r in caplog.records if "log retention deleted" in r.getMessage()]
    assert len(journal) == len(log.deleted) and len(set(journal)) == len(journal)
    # each deletion's event is in the file open at the time; those files still there hold them
    logged = {
        Path(e["path"])
        for p in log.files
        if p.exists()
        for e in read_events(p)
        if e["kind"] == "retention"
    }
    assert logged and logged <= {d.path for d in log.deleted}
    assert log.stats()["deleted_by_retention"] == [str(d.path) for d in log.deleted]


def test_retention_settings_are_checked(tmp_path: Path) -> None:
    from pydantic import ValidationError

    with pytest.raises(ValidationError, match="could not keep one whole file"):
        LoggingConfig(rotate_bytes=1000, retention_max_bytes=999)
    unlimited = LoggingConfig(
        retention_max_bytes=None, retention_max_age_seconds=None, retention_min_free_bytes=None
    )
    _old_log(tmp_path, _name(1), 10, 1e6 * HOUR)
    log = RunLog(unlimited.model_copy(update={"directory": str(tmp_path)}), {})
    log.start()
    log.close()
    assert log.deleted == [] and (tmp_path / _name(1)).exists()


def test_a_clock_jump_does_not_age_out_the_running_daemons_own_files(tmp_path: Path) -> None:
    # an RTC-less PC: the run starts at 1970 + a bit, then NTP sets the clock to today
    clock = [86_400.0]
    cfg = LoggingConfig(directory=str(tmp_path), rotate_bytes=20_000)
    log = RunLog(cfg, {}, wall_clock=lambda: clock[0], disk_free=ROOMY)
    log.start()
    for i in range(8000):
        log.frame("rx", _msg(i))
        if i == 1000:
            clock[0] = NOW + 40 * 24 * HOUR  # every file now looks older than 30 days
    log.close()
    assert len(log.files) >= 3 and log.deleted == []
    assert all(p.exists() for p in log.files)


def test_a_config_with_a_retention_budget_below_one_file_is_refused(
    tmp_path: Path, sts_config_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import yaml

    from semiactive.cli import main

    data = yaml.safe_load(sts_config_path.read_text())
    data["logging"]["retention_max_bytes"] = 1000
    bad = tmp_path / "vehicle.yaml"
    bad.write_text(yaml.safe_dump(data))
    assert main(["config", "check", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0
    assert "retention_max_bytes (1000) is smaller than rotate_bytes (268435456)" in err


def test_each_closed_part_and_the_directory_are_fsynced(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from semiactive.daemon import logwriter

    synced: list[str] = []
    real = os.fsync

    def spy(fd: int) -> None:
        synced.append(os.readlink(f"/proc/self/fd/{fd}"))
        real(fd)

    monkeypatch.setattr(logwriter.os, "fsync", spy)
    log = RunLog(LoggingConfig(directory=str(tmp_path), rotate_bytes=20_000), {}, run_name="run")
    log.start()
    for i in range(4000):
        log.frame("rx", _msg(i))
    log.close()
    assert len(log.files) >= 2
    expected = [x for p in log.files for x in (str(p), str(tmp_path))]
    assert synced == expected


def test_a_run_on_a_full_disk_deletes_old_logs_for_free_space(tmp_path: Path) -> None:
    olds = [_old_log(tmp_path, _name(k), 30_000, (10 - k) * HOUR) for k in range(3)]

    def disk_free(directory: Path) -> int:  # 100 kB disk holding only the logs
        return 100_000 - sum(p.stat().st_size for p in directory.iterdir())

    cfg = LoggingConfig(directory=str(tmp_path), retention_min_free_bytes=50_000)
    log = RunLog(cfg, {}, wall_clock=lambda: NOW, disk_free=disk_free)
    log.start()
    log.close()
    # 10 kB free at start: two old files must go for 50 kB free (the third stays)
    assert [(d.path, d.reason) for d in log.deleted] == [(p, "free") for p in olds[:2]]
    assert olds[2].exists()
    events = [e for e in read_events(log.files[0]) if e["kind"] == "retention"]
    assert [Path(e["path"]) for e in events] == olds[:2]
    assert "less than logging.retention_min_free_bytes 50000 free" in events[0]["message"]


# ---- a log that cannot be opened at start (issue 25 item 2) ---------------------------------


def _enospc_for(log: RunLog, tries: int) -> list[int]:
    """Make the first ``tries`` file creations fail with ENOSPC; returns the attempt count."""
    import errno

    real = log._reserve
    attempts = [0]

    def reserve(part: int) -> Path:
        attempts[0] += 1
        if attempts[0] <= tries:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(part)

    log._reserve = reserve  # type: ignore[method-assign]
    return attempts


def _wait(cond: Any, timeout: float = 10.0) -> None:
    end = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < end, "timed out"
        time.sleep(0.01)


def test_a_full_disk_at_start_is_retried_and_the_log_says_how_long_it_was_down(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """On main ``start()`` raised UserError ("cannot write logs ...: No space left on device")
    and the daemon exited 2 without controlling."""
    from semiactive.daemon import logwriter

    monkeypatch.setattr(logwriter, "RETRY_FIRST_S", 0.05)
    log = RunLog(LoggingConfig(directory=str(tmp_path)), {}, run_name="run")
    attempts = _enospc_for(log, 3)
    log.start()  # no exception: control starts
    assert log.down is not None and "No space left on device" in log.down and log.files == []
    log.event("mode", "INIT -> WAIT_SENSORS")
    for i in range(5):
        log.frame("rx", _msg(i))
    _wait(lambda: log.files)
    assert attempts[0] == 4 and log.down is None
    log.frame("rx", _msg(99))
    log.close()
    assert log.failed is None
    events = list(read_events(log.files[0]))
    assert events[0]["kind"] == "log" and "logging started" in events[0]["message"]
    assert "No space left on device" in events[0]["message"]
    assert [e["message"] for e in events[1:]] == ["INIT -> WAIT_SENSORS"]
    assert [f.arbitration_id for f in read_frames(log.files[0])] == [_msg(99).arbitration_id]
    assert log.dropped == 5  # the frames of the time without a log, counted


def test_a_disk_that_stays_full_ends_the_run_with_no_log_said(tmp_path: Path) -> None:
    log = RunLog(LoggingConfig(directory=str(tmp_path)), {}, run_name="run")
    _enospc_for(log, 10**9)
    log.start()
    log.event("mode", "x")
    log.close()
    assert log.files == [] and list(tmp_path.iterdir()) == []
    assert log.failed is not None and "no log was written" in log.failed


def test_retention_runs_before_the_first_file_is_created(tmp_path: Path) -> None:
    """A full disk whose old logs retention may delete: the room is made first (on main the
    first file was opened before retention, so the start failed)."""
    old = _old_log(tmp_path, _name(1), 30_000, 5 * HOUR)
    created: list[bool] = []
    log = RunLog(
        LoggingConfig(directory=str(tmp_path), retention_min_free_bytes=50_000),
        {},
        wall_clock=lambda: NOW,
        disk_free=lambda d: 60_000 - sum(p.stat().st_size for p in d.iterdir()),
    )
    real = log._reserve

    def reserve(part: int) -> Path:
        created.append(old.exists())
        return real(part)

    log._reserve = reserve  # type: ignore[method-assign]
    log.start()
    log.close()
    assert created == [False]  # the old log was gone before the new file was made
    [event] = [e for e in read_events(log.files[0]) if e["kind"] == "retention"]
    assert event["path"] == str(old)


@pytest.mark.parametrize("message_index", [True, False])
def test_message_indexes_follow_the_config(tmp_path: Path, message_index: bool) -> None:
    """On by default (Foxglove's indexed reader needs them, issue 22); off on request (the
    smaller file of before, which Foxglove's indexed reader refuses)."""
    from mcap.reader import make_reader

    cfg = LoggingConfig(directory=str(tmp_path), message_index=message_index)
    assert LoggingConfig(directory=str(tmp_path)).message_index is True
    log = RunLog(cfg, {}, run_name="run")
    log.start()
    for i in range(50):
        log.frame("rx", can.Message(timestamp=1.0 + i, arbitration_id=0x30, data=b"\x01"), 10 + i)
    log.close()
    with open(log.files[0], "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None and summary.chunk_indexes
    assert all((ci.message_index_length > 0) is message_index for ci in summary.chunk_indexes)
