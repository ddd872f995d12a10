"""The daemon's recording, off the control path: a bounded queue drained by one writer thread.

The cycle path only calls ``put_nowait``; when the queue is full the record is dropped and
counted (:attr:`RunLog.dropped`), so logging can never delay a cycle. The writer thread owns the
:class:`~semiactive.recording.McapRecorder` and rotates it by size and age
(:class:`~semiactive.config.LoggingConfig`): one run gives ``<run>-0001.mcap``,
``<run>-0002.mcap``, ... in the log directory. Any write error (ENOSPC, EIO, a vanished
directory) stops logging with one clear message; control goes on.

Files on the vehicle (issue 14 items 8, 9; docs/daemon.md): each file is created with
``O_EXCL`` (never over an existing file; two daemons started in the same second get different
run names, ``<run>_2``), is held under an ``flock`` while it is written (so another daemon's
retention knows it is open), and after each rotation the retention policy
(``LoggingConfig.retention_*``) deletes the oldest closed files of ours beyond the byte budget or
age, one ``retention`` event per file.

Closing is bounded: the writer gets ``LoggingConfig.close_timeout`` seconds for the backlog
still queued at stop, then drops the frames and cycles left (counted in
:attr:`RunLog.dropped_at_close`; the events among them are still written) and finishes the
file. Why: on a slow CPU the real-time cycle thread keeps the (lower-priority) writer from
running, the backlog grows to ``queue_size`` records, and writing all of it took
longer than systemd's ``TimeoutStopSec=10s``: the daemon was SIGKILLed mid-close and the file
lost its summary. A complete file with a counted, reported loss is better than a killed one.

A log that cannot be opened at start never stops control (issue 25 item 2: a full log
partition at boot was ``exit 2`` and, under ``Restart=on-failure``, a crash loop without
control). Retention runs before the first file is created (so ``retention_min_free_bytes`` can
make the room), and if the file still cannot be created for a reason the disk may lose (full,
over quota, read-only, I/O error) the run starts without a log: one journal line, the writer
thread retries with a back-off (:data:`RETRY_FIRST_S` doubling to :data:`RETRY_MAX_S`,
retention before each try), :attr:`RunLog.down` says why meanwhile, and the first file, once
it opens, begins with a ``log`` event saying how long logging was down and with the events of
that time (frames and cycles of it are dropped and counted). A directory that cannot be one (a
file in its place, no permission) is still a configuration error, exit 2.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import logging
import os
import queue
import re
import shutil
import stat
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

from semiactive.config import LoggingConfig

if TYPE_CHECKING:
    from semiactive.recording import CycleRecord

log = logging.getLogger("semiactive.daemon")

_STOP = object()

_POLL_S = 0.1
"""How often an idle writer looks whether close() has given up on the sentinel."""
_FINISH_TIMEOUT_S = 5.0
"""close(): how long, beyond the backlog budget, finishing the file (footer) may take."""

RUN_PREFIX = "semiactive"
LOG_NAME_RE = re.compile(rf"^{RUN_PREFIX}-\d{{8}}T\d{{6}}Z(?:_\d+)?-\d{{4,}}\.mcap$")
"""The names the daemon gives its files (``semiactive-20261215T033859Z-0001.mcap``, ``..._2-..``
after a name collision): retention deletes nothing else."""
LOG_FILE_MODE = 0o644
"""Mode a log file is created with (before the umask; the unit's ``UMask=0027`` makes it 0640)."""
_MAX_NAME_TRIES = 1000
RETRY_FIRST_S = 1.0
"""First retry of a log that could not be opened at start [s] (then doubled each time)."""
RETRY_MAX_S = 60.0
"""Longest wait between two tries to open the log [s]."""
MAX_PENDING_EVENTS = 1000
"""Events kept while the log is down, written once it opens (beyond: dropped, counted)."""
TRANSIENT_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EIO})
"""Why a log may fail to open and later work (the disk, not the configuration): control
starts without it and the writer retries."""


def default_run_name(wall_time_s: float) -> str:
    """``semiactive-YYYYmmddTHHMMSSZ`` for a wall-clock time [s since the epoch, UTC]."""
    return datetime.fromtimestamp(wall_time_s, UTC).strftime(f"{RUN_PREFIX}-%Y%m%dT%H%M%SZ")


@dataclass(frozen=True)
class Deletion:
    """One file removed by the retention policy."""

    path: Path
    size_bytes: int
    age_s: float
    reason: str  # "age", "size" or "free"


def _is_locked(path: Path) -> bool | None:
    """True if some process holds our ``flock`` on ``path`` (a log being written), False if
    not, None if it cannot be opened (vanished, not readable)."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    except OSError:
        return None
    finally:
        os.close(fd)  # releases the probe's lock with it
    return False


def apply_retention(
    directory: Path,
    *,
    max_bytes: int | None,
    max_age_s: float | None,
    now_s: float,
    keep: frozenset[Path] = frozenset(),
    no_age: frozenset[Path] = frozenset(),
    min_free_bytes: int | None = None,
    free_bytes: Callable[[], int] | None = None,
) -> tuple[list[Deletion], list[str]]:
    """Delete the oldest closed daemon log files in ``directory`` until those left are within
    ``max_bytes`` in all, none is older than ``max_age_s`` (mtime against ``now_s``, wall
    clock [s]) and the file system has ``min_free_bytes`` free (``free_bytes()``, default
    :func:`shutil.disk_usage`). Returns (what was deleted, problems met).

    Never touches: names not matching :data:`LOG_NAME_RE`, anything but regular files (no
    symlinks followed), ``keep`` (the caller's open file), and files another process holds its
    ``flock`` on (another daemon's open log). These still count towards ``max_bytes``.
    ``no_age``: files only the byte budget may delete, never their age (the running daemon's
    own earlier parts: a wall clock that jumps, e.g. from 1970 to today when an RTC-less
    vehicle PC gets NTP, would make them look decades old).
    """
    candidates: list[tuple[float, str, Path, int]] = []
    total = 0
    problems: list[str] = []
    try:
        entries = list(os.scandir(directory))
    except OSError as exc:
        return [], [f"{directory}: cannot list: {exc.strerror or exc}"]
    for entry in entries:
        if not LOG_NAME_RE.match(entry.name):
            continue
        try:
            st = entry.stat(follow_symlinks=False)
        except OSError:
            continue  # vanished meanwhile
        if not stat.S_ISREG(st.st_mode):
            continue
        total += st.st_size
        path = Path(entry.path)
        if path in keep:
            continue
        candidates.append((st.st_mtime, entry.name, path, st.st_size))
    candidates.sort()  # oldest first (name breaks ties: parts of one run in order)
    deleted: list[Deletion] = []

    def low_on_space() -> bool:
        if min_free_bytes is None:
            return False
        try:
            free = free_bytes() if free_bytes is not None else shutil.disk_usage(directory).free
        except OSError:
            return False
        return free < min_free_bytes

    for mtime, _, path, size in candidates:
        age = now_s - mtime
        if max_age_s is not None and age > max_age_s and path not in no_age:
            reason = "age"
        elif max_bytes is not None and total > max_bytes:
            reason = "size"
        elif low_on_space():
            reason = "free"
        else:
            continue  # younger than the limit and within the budget: the rest is newer still
        locked = _is_locked(path)
        if locked is None:
            continue
        if locked:
            continue  # being written by another daemon
        try:
            path.unlink()
        except FileNotFoundError:
            continue
        except OSError as exc:
            problems.append(f"cannot delete {path}: {exc.strerror or exc}")
            continue
        total -= size
        deleted.append(Deletion(path, size, age, reason))
    return deleted, problems


def check_log_directory(directory: Path, what: str = "logging.directory") -> None:
    """A log directory that exists must be a directory (issue 25 item 8: ``/dev/null`` passed
    ``run --check`` and ``run`` said "File exists"); a missing one is created at start."""
    from semiactive.errors import UserError
    from semiactive.fileio import file_kind

    try:
        st = os.stat(directory)
    except FileNotFoundError:
        return
    except OSError as exc:
        raise UserError(f"{what} {directory}: {exc.strerror or exc}") from None
    if not stat.S_ISDIR(st.st_mode):
        raise UserError(f"{what} {directory}: is {file_kind(st.st_mode)}, expected a directory")


class RunLog:
    """Queue + writer thread + rotation around :class:`~semiactive.recording.McapRecorder`.

    ``frame``/``cycle``/``event`` are safe from any thread and never block. ``close()`` writes
    the queued backlog for at most ``cfg.close_timeout`` seconds, drops (and counts) what is left,
    finishes the current file and joins the thread.
    """

    def __init__(
        self,
        cfg: LoggingConfig,
        metadata: Mapping[str, str],
        directory: Path | None = None,
        run_name: str | None = None,
        wall_clock: Callable[[], float] = time.time,
        disk_free: Callable[[Path], int] | None = None,
        database: Any = None,
    ) -> None:
        self.cfg = cfg
        # /can/decoded/<MESSAGE> (cfg.decoded), encoded here in the writer thread, from the
        # DBC the daemon loaded (a firmware_interface Database; without one, e.g. replay's
        # sink that writes nothing, there are no decoded channels)
        self._decoded: Any = None
        if cfg.decoded and database is not None:
            from semiactive.daemon.decoded import decoded_signals

            self._decoded = decoded_signals(database, cfg.decoded)
        self.directory = Path(directory if directory is not None else cfg.directory)
        self._wall_clock = wall_clock
        self._disk_free = disk_free or (lambda d: shutil.disk_usage(d).free)
        self.base_run_name = run_name or default_run_name(wall_clock())
        self.run_name = self.base_run_name
        """The name of this run's files; ``<base>_N`` when ``<base>`` was taken (issue 14.8)."""
        self.metadata = dict(metadata)
        self.files: list[Path] = []
        self.deleted: list[Deletion] = []
        """Files the retention policy deleted (this run's and older ones)."""
        self._lock_fd: int | None = None  # flock on the open file: "in use" for retention
        self._dropped_queue = 0  # counted by producers
        self._dropped_writer = 0  # counted by the writer thread (after a failure)
        self.dropped_at_close = 0
        """Records still queued when the close budget ran out: dropped, not written."""
        self.close_seconds: float | None = None
        """How long close() took (writing the backlog, finishing the file) [s]."""
        self._drain_deadline: float | None = None  # monotonic; set by close()
        self.written = 0
        self.failed: str | None = None
        self.frames_logged = 0
        self._queue: queue.Queue[Any] = queue.Queue(maxsize=cfg.queue_size)
        self._recorder: Any = None
        self._opened_at = 0.0
        self._thread: threading.Thread | None = None
        self._closed = False
        self.down: str | None = None
        """Why the log could not be opened (retrying with a back-off); None once it is open."""
        self._down_since = 0.0
        self._retry_in = RETRY_FIRST_S
        self._retry_at = 0.0
        self._pending: list[tuple[Any, ...]] = []
        """Events while the log is down (written first once it opens)."""

    # ---- producer side (any thread, never blocks) ----------------------------------------

    def _put(self, item: tuple[Any, ...]) -> None:
        if self.failed is not None or self._closed:
            self._dropped_queue += 1
            return
        try:
            self._queue.put_nowait(item)
        except queue.Full:
            self._dropped_queue += 1

    def frame(self, direction: str, msg: Any, log_time_ns: int | None = None) -> None:
        """Queue a received (``"rx"``) or sent (``"tx"``) ``can.Message``."""
        self._put(("frame", direction, msg, log_time_ns))

    def cycle(self, record: CycleRecord | Mapping[str, Any], log_time_ns: int) -> None:
        """Queue one control-cycle record (encoded by the writer thread, off the cycle)."""
        self._put(("cycle", record, log_time_ns))

    def status(self, status: Mapping[str, Any], log_time_ns: int) -> None:
        """Queue one ``/status`` record (the daemon's counters)."""
        self._put(("status", status, log_time_ns))

    def event(self, kind: str, message: str, log_time_ns: int | None = None, **fields: Any) -> None:
        """Queue an event (mode transition, fault, reload, ...)."""
        t = time.time_ns() if log_time_ns is None else log_time_ns
        self._put(("event", kind, message, t, fields))

    # ---- writer thread --------------------------------------------------------------------

    def start(self) -> None:
        """Create the directory, apply the retention policy, create the first file, then start
        the thread. A directory that cannot be one is a UserError; a disk that is full,
        read-only or failing is not: the log is :attr:`down` and the writer retries."""
        from semiactive.errors import UserError

        check_log_directory(self.directory, "cannot write logs to")
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
            # before the first file: on a full disk it makes the room the file needs
            self._retention()
            self._open_next()
            self._flush_pending()
        except OSError as exc:
            if exc.errno not in TRANSIENT_ERRNOS:
                raise UserError(
                    f"cannot write logs to {self.directory}: {exc.strerror or exc}"
                ) from None
            self._went_down(exc)
        except Exception as exc:  # writing retention events failed: the log is unusable
            self._fail(exc)
        self._thread = threading.Thread(target=self._run, name="semiactive-log", daemon=True)
        self._thread.start()

    def _went_down(self, exc: OSError) -> None:
        self.down = f"{self.directory}: {exc.strerror or exc}"
        self._down_since = time.monotonic()
        self._retry_at = self._down_since + self._retry_in
        # the journal line is the daemon's event (Daemon._start_log): it says what control does

    def _retry_open(self) -> None:
        """The writer thread: try again to open the first file (retention first)."""
        try:
            self._retention()
            self._open_next()
        except OSError as exc:
            self.down = f"{self.directory}: {exc.strerror or exc}"
            self._retry_in = min(2.0 * self._retry_in, RETRY_MAX_S)
            self._retry_at = time.monotonic() + self._retry_in
            return
        was, self.down = self.down, None
        text = (
            f"logging started {time.monotonic() - self._down_since:.1f} s late (could not "
            f"open a log: {was}); {self._dropped_writer} frame and cycle records of that time "
            f"were dropped"
        )
        log.warning("%s", text)
        self._write(("event", "log", text, time.time_ns(), {"down": was}))
        self._flush_pending()

    def _flush_pending(self) -> None:
        pending, self._pending = self._pending, []
        for item in pending:
            self._write(item)

    def _while_down(self, item: tuple[Any, ...]) -> None:
        """A record while the log is down: events are kept (a bounded number), the rest
        dropped and counted."""
        if item[0] == "event" and len(self._pending) < MAX_PENDING_EVENTS:
            self._pending.append(item)
        else:
            self._dropped_writer += 1

    def _run_name_taken(self, name: str) -> bool:
        """Another run's files use ``name`` (a part of it may be gone already: the retention
        deletes oldest first, so look for any part)."""
        prefix = f"{name}-"
        try:
            return any(
                e.startswith(prefix) and e.endswith(".mcap") and e[len(prefix) : -5].isdigit()
                for e in os.listdir(self.directory)
            )
        except OSError:
            return False  # the exclusive create below reports the real problem

    def _reserve(self, part: int) -> Path:
        """Create this run's file number ``part`` exclusively and lock it; on a name collision
        (another daemon, an older run of the same second after a clock reset) the run takes
        the next free name ``<base>_N``. Never opens an existing file."""
        if part == 1 and self._run_name_taken(self.run_name):
            self._next_run_name()
        for _ in range(_MAX_NAME_TRIES):
            path = self.directory / f"{self.run_name}-{part:04d}.mcap"
            try:
                fd = os.open(
                    path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, LOG_FILE_MODE
                )
            except FileExistsError:
                self._next_run_name()
                continue
            # no flock on this file system: then retention can only spare our own open file
            with contextlib.suppress(OSError):
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            self._lock_fd = fd
            return path
        raise OSError(f"no free log file name after {_MAX_NAME_TRIES} tries ({path})")

    def _next_run_name(self) -> None:
        n = 2
        if self.run_name != self.base_run_name:
            n = int(self.run_name.rsplit("_", 1)[1]) + 1
        while self._run_name_taken(f"{self.base_run_name}_{n}"):
            n += 1
        old, self.run_name = self.run_name, f"{self.base_run_name}_{n}"
        log.warning(
            "log name %s is taken in %s: this run's files are %s-*",
            old,
            self.directory,
            self.run_name,
        )

    def _release_lock(self) -> None:
        if self._lock_fd is not None:
            os.close(self._lock_fd)
            self._lock_fd = None

    def _open_next(self) -> None:
        from semiactive.recording import McapRecorder

        part = len(self.files) + 1
        path = self._reserve(part)
        meta = {**self.metadata, "run": self.run_name, "part": str(part)}
        try:
            # reopens the empty file reserved above (ours: created by us, locked by us)
            self._recorder = McapRecorder(path, meta, message_index=self.cfg.message_index)
            if self._decoded is not None:
                for ch in self._decoded.channels.values():
                    self._recorder.add_protobuf_channel(ch.topic, ch.schema_name, ch.schema_data)
        except BaseException:
            self._release_lock()
            path.unlink(missing_ok=True)
            raise
        self._opened_at = time.monotonic()
        self.files.append(path)

    def _retention(self) -> None:
        """Apply ``cfg.retention_*``: delete the oldest closed files of ours, one event each."""
        cfg = self.cfg
        if (
            cfg.retention_max_bytes is None
            and cfg.retention_max_age_seconds is None
            and cfg.retention_min_free_bytes is None
        ):
            return
        keep = frozenset(self.files[-1:])
        deleted, problems = apply_retention(
            self.directory,
            max_bytes=cfg.retention_max_bytes,
            max_age_s=cfg.retention_max_age_seconds,
            now_s=self._wall_clock(),
            keep=keep,
            no_age=frozenset(self.files),
            min_free_bytes=cfg.retention_min_free_bytes,
            free_bytes=lambda: self._disk_free(self.directory),
        )
        self.deleted.extend(deleted)
        for d in deleted:
            limit = {
                "age": "older than logging.retention_max_age_seconds "
                f"{cfg.retention_max_age_seconds:g}",
                "size": f"over logging.retention_max_bytes {cfg.retention_max_bytes}",
                "free": "less than logging.retention_min_free_bytes "
                f"{cfg.retention_min_free_bytes} free on the log's file system",
            }[d.reason]
            text = (
                f"log retention deleted {d.path} ({d.size_bytes} bytes, "
                f"{d.age_s / 3600:.1f} h old): {limit}"
            )
            log.info("%s", text)
            self._record(
                (
                    "event",
                    "retention",
                    text,
                    time.time_ns(),
                    {"path": str(d.path), "bytes": d.size_bytes, "reason": d.reason},
                )
            )
        for problem in problems:
            log.warning("log retention: %s", problem)
            self._record(("event", "retention", f"log retention: {problem}", time.time_ns(), {}))

    def _record(self, item: tuple[Any, ...]) -> None:
        """Write ``item``, or keep it for the first file (retention before it exists)."""
        if self._recorder is None:
            self._while_down(item)
        else:
            self._write(item)

    def _close_recorder(self) -> None:
        """Finish the file, then fsync it (through our lock descriptor: the same inode) and the
        directory, so a power cut after a rotation never loses a closed part or its name."""
        try:
            self._recorder.close()
            if self._lock_fd is not None:
                os.fsync(self._lock_fd)
                dir_fd = os.open(self.directory, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
                try:
                    os.fsync(dir_fd)
                finally:
                    os.close(dir_fd)
        finally:
            self._release_lock()

    def _rotate_if_due(self) -> None:
        rec = self._recorder
        if (
            rec.bytes_written >= self.cfg.rotate_bytes
            or time.monotonic() - self._opened_at >= self.cfg.rotate_seconds
        ):
            self._close_recorder()
            log.info("log file %s closed (%d bytes), rotating", rec.path, rec.path.stat().st_size)
            self._open_next()
            self._retention()

    def _write(self, item: tuple[Any, ...]) -> None:
        rec = self._recorder
        kind = item[0]
        if kind == "frame":
            rec.message(item[1], item[2], item[3])
            self.frames_logged += 1
            if self._decoded is not None:
                self._write_decoded(rec, item[2], item[3])
        elif kind == "cycle":
            rec.cycle(item[1], item[2])
        elif kind == "status":
            rec.status(item[1], item[2])
        else:
            rec.event(item[1], item[2], item[3], **item[4])
        self.written += 1

    def _write_decoded(self, rec: Any, msg: Any, log_time_ns: int | None) -> None:
        got = self._decoded.encode(msg)
        if got is None:
            return
        from semiactive.recording.schemas import timestamp_ns

        ts = float(msg.timestamp)
        t = log_time_ns if log_time_ns is not None else int(ts * 1e9)
        rec.raw(got[0], got[1], t, timestamp_ns(ts) if ts > 0.0 else None)

    def _run(self) -> None:
        while True:
            deadline = self._drain_deadline
            if deadline is not None and time.monotonic() >= deadline:
                self._discard_backlog()
                break
            if (
                self.down is not None
                and self._drain_deadline is None
                and time.monotonic() >= self._retry_at
            ):
                try:
                    self._retry_open()
                except Exception as exc:  # the first writes to the new file failed
                    self.down = None
                    self._fail(exc)
            try:
                item = self._queue.get(timeout=_POLL_S)
            except queue.Empty:
                if self._drain_deadline is not None:
                    break  # closed and empty: the sentinel did not fit into the full queue
                continue
            if item is _STOP:
                break
            if self.failed is not None:
                self._dropped_writer += 1
                continue
            if self.down is not None:
                self._while_down(item)
                continue
            try:
                self._write(item)
                self._rotate_if_due()
            except Exception as exc:  # ENOSPC, EIO, ...: stop logging, never stop control
                self._fail(exc)
        self._finish()

    def _discard_backlog(self) -> None:
        """The close budget is spent: drop the queued frames and cycles (counted), but still write
        the events among them (few, and the newest say how the run ended: stop, failsafe), then
        one ``log`` event with the count."""
        # take the whole backlog at once: get_nowait() per item (lock, notify) cost seconds for
        # 30 000 records on the emulated guest's CPU
        with self._queue.mutex:
            backlog = list(self._queue.queue)
            self._queue.queue.clear()
            self._queue.not_full.notify_all()
        n = 0
        for item in backlog:
            if item is _STOP:
                continue
            if item[0] == "event" and self.failed is None and self._recorder is not None:
                try:
                    self._write(item)
                except Exception as exc:
                    self._fail(exc)
                continue
            n += 1
        self.dropped_at_close += n
        if self.failed is None and self._recorder is not None:
            try:
                self._write(
                    (
                        "event",
                        "log",
                        f"{n} frame and cycle records still queued at stop were dropped "
                        f"(logging.close_timeout {self.cfg.close_timeout:g} s)",
                        time.time_ns(),
                        {"dropped_at_close": n},
                    )
                )
            except Exception as exc:
                self._fail(exc)

    def _fail(self, exc: BaseException) -> None:
        why = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        where = self._recorder.path if self._recorder is not None else self.directory
        self.failed = f"{where}: {why}"
        log.error("logging stopped: cannot write %s; control continues without a log", self.failed)
        try:
            if self._recorder is not None:
                self._close_recorder()
        except Exception:  # the file is already broken; closing is best effort
            pass

    def _finish(self) -> None:
        if self.down is not None:
            # never opened: the run ends without a log (the summary says why)
            self._dropped_writer += len(self._pending)
            self._pending = []
            self.failed = f"{self.down} (no log was written: the file could not be created)"
            log.error("logging never started: %s", self.failed)
        if self.failed is None and self._recorder is not None:
            try:
                self._close_recorder()
            except Exception as exc:
                self._fail(exc)

    def close(self, timeout: float | None = None) -> None:
        """Write the backlog for at most ``timeout`` s (default ``cfg.close_timeout``), drop and
        count the rest, finish the file(s) and join the writer thread (idempotent)."""
        if self._closed:
            return
        self._closed = True  # producers drop (and count) from here on
        start = time.monotonic()
        budget = self.cfg.close_timeout if timeout is None else timeout
        if self._thread is None:
            if self._recorder is not None:
                self._close_recorder()
            self.close_seconds = time.monotonic() - start
            return
        self._drain_deadline = start + budget
        # when the queue is full the writer stops at the deadline or once it is empty instead
        with contextlib.suppress(queue.Full):
            self._queue.put_nowait(_STOP)
        self._thread.join(budget + _FINISH_TIMEOUT_S)
        if self._thread.is_alive():
            left = self._queue.qsize()
            self.dropped_at_close += left
            log.error(
                "log writer stuck finishing %s: %d queued records not written",
                self._recorder.path if self._recorder is not None else self.directory,
                left,
            )
        self.close_seconds = time.monotonic() - start

    def discard(self) -> None:
        """Close and delete this run's files: the run never started (its bus did not open),
        so they hold nothing but their start records."""
        self.close(timeout=0.0)
        for path in self.files:
            with contextlib.suppress(OSError):
                path.unlink()
                log.info("log %s removed: the run did not start", path)
        self.files = []

    @property
    def dropped(self) -> int:
        """Records not written: queue full, after a write failure, after close(), or still
        queued when the close budget ran out (:attr:`dropped_at_close`)."""
        return self._dropped_queue + self._dropped_writer + self.dropped_at_close

    def set_fifo_priority(self, priority: int) -> str:
        """Run the writer thread SCHED_FIFO at ``priority``; returns the outcome for the log.

        Why: the writer holds the GIL while it encodes. As a SCHED_OTHER thread on a busy
        machine it can be preempted by other processes *while holding it*, and the real-time
        cycle then waits for the GIL for milliseconds (priority inversion through the GIL).
        """
        if self._thread is None or self._thread.native_id is None:
            return "not applied (writer not started)"
        try:
            os.sched_setscheduler(self._thread.native_id, os.SCHED_FIFO, os.sched_param(priority))
        except (OSError, AttributeError) as exc:
            why = "not permitted" if isinstance(exc, PermissionError) else str(exc)
            return f"not applied ({why})"
        return f"SCHED_FIFO priority {priority}"

    def stats(self) -> dict[str, Any]:
        return {
            "files": [str(p) for p in self.files],
            "written": self.written,
            "dropped": self.dropped,
            "dropped_at_close": self.dropped_at_close,
            "close_seconds": self.close_seconds,
            "failed": self.failed,
            "down": self.down,
            "deleted_by_retention": [str(d.path) for d in self.deleted],
        }
