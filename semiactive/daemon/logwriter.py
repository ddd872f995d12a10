"""The daemon's recording, off the control path: a bounded queue drained by one writer thread.

The cycle path only calls ``put_nowait``; when the queue is full the record is dropped and
counted (:attr:`RunLog.dropped`), so logging can never delay a cycle. The writer thread owns the
:class:`~semiactive.recording.McapRecorder` and rotates it by size and age
(:class:`~semiactive.config.LoggingConfig`): one run gives ``<run>-0001.mcap``,
``<run>-0002.mcap``, ... in the log directory. Any write error (ENOSPC, EIO, a vanished
directory) stops logging with one clear message; control goes on.

Closing is bounded: the writer gets ``LoggingConfig.close_timeout`` seconds for the backlog
still queued at stop, then drops the frames and cycles left (counted in
:attr:`RunLog.dropped_at_close`; the events among them are still written) and finishes the
file. Why: on a slow CPU the real-time cycle thread keeps the (lower-priority) writer from
running, the backlog grows to ``queue_size`` records, and writing all of it took
longer than systemd's ``TimeoutStopSec=10s``: the daemon was SIGKILLed mid-close and the file
lost its summary. A complete file with a counted, reported loss is better than a killed one.
"""

from __future__ import annotations

import contextlib
import logging
import os
import queue
import threading
import time
from collections.abc import Mapping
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
    ) -> None:
        self.cfg = cfg
        self.directory = Path(directory if directory is not None else cfg.directory)
        self.run_name = run_name or datetime.now(UTC).strftime("semiactive-%Y%m%dT%H%M%SZ")
        self.metadata = dict(metadata)
        self.files: list[Path] = []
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
        """Create the directory and first file (raising a clear error), then start the thread."""
        from semiactive.errors import UserError

        try:
            self.directory.mkdir(parents=True, exist_ok=True)
            self._open_next()
        except OSError as exc:
            raise UserError(
                f"cannot write logs to {self.directory}: {exc.strerror or exc}"
            ) from None
        self._thread = threading.Thread(target=self._run, name="semiactive-log", daemon=True)
        self._thread.start()

    def _open_next(self) -> None:
        from semiactive.recording import McapRecorder

        path = self.directory / f"{self.run_name}-{len(self.files) + 1:04d}.mcap"
        meta = {**self.metadata, "run": self.run_name, "part": str(len(self.files) + 1)}
        self._recorder = McapRecorder(path, meta)
        self._opened_at = time.monotonic()
        self.files.append(path)

    def _rotate_if_due(self) -> None:
        rec = self._recorder
        if (
            rec.bytes_written >= self.cfg.rotate_bytes
            or time.monotonic() - self._opened_at >= self.cfg.rotate_seconds
        ):
            rec.close()
            log.info("log file %s closed (%d bytes), rotating", rec.path, rec.path.stat().st_size)
            self._open_next()

    def _write(self, item: tuple[Any, ...]) -> None:
        rec = self._recorder
        kind = item[0]
        if kind == "frame":
            rec.message(item[1], item[2], item[3])
            self.frames_logged += 1
        elif kind == "cycle":
            rec.cycle(item[1], item[2])
        elif kind == "status":
            rec.status(item[1], item[2])
        else:
            rec.event(item[1], item[2], item[3], **item[4])
        self.written += 1

    def _run(self) -> None:
        while True:
            deadline = self._drain_deadline
            if deadline is not None and time.monotonic() >= deadline:
                self._discard_backlog()
                break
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
            if item[0] == "event" and self.failed is None:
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
                self._recorder.close()
        except Exception:  # the file is already broken; closing is best effort
            pass

    def _finish(self) -> None:
        if self.failed is None and self._recorder is not None:
            try:
                self._recorder.close()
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
                self._recorder.close()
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
        }
