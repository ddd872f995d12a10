"""The campaign engine: runs as Dask tasks, results streamed into the Parquet table.

Each run is a pure ``execute(spec, task)`` (:mod:`.task`), addressed by ``spec.key()``: the
content address of the run (its inputs and the package version), so a run already in the table
is skipped and the same run is never computed twice. Runs go to the workers in Dask tasks of
several: runs with the same ``spec.batch_key()`` (same road, seed, car, damper, perturbation;
a controller the batched simulator implements) as one batch of up to :data:`MAX_BATCH` that
``semiactive.hil_sim.batch`` advances together, the others in chunks of up to
:data:`MAX_CHUNK`; a task's Dask key is ``semiactive-run-`` and its runs' keys (hashed).
Runs are submitted in a bounded window (a few per worker thread) and consumed with
``distributed.as_completed`` as they end, so neither the futures nor the results of a campaign
of 10 000 runs are held by the client: each row goes to the :class:`~.store.StreamWriter` and is
released.

Failures:
- a run that raises or returns non-finite metrics: a ``failed`` row, from the task itself;
- a worker that dies (segfault, ``os._exit``, killed by the nanny for exceeding its memory
  limit, ``distributed.worker.memory.terminate``): the scheduler reschedules its task on another
  worker; a task that was running on ``allowed_failures + 1`` workers that died is marked bad by
  the scheduler (``KilledWorker``) and becomes a ``failed`` row. On the embedded cluster the
  engine sets ``distributed.scheduler.allowed-failures`` (default 2, i.e. 3 attempts) and
  ``worker-saturation`` 1.0 (one task per worker thread at a time, so a task that kills its
  worker does not make the innocent task queued behind it suspicious); on an external scheduler
  its own configuration decides.
"""

from __future__ import annotations

import contextlib
import hashlib
import logging
import os
import shutil
import sys
import tempfile
import time
import warnings
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from semiactive import __version__
from semiactive.campaign import store
from semiactive.campaign.task import (
    STATUS_OK,
    Row,
    Spec,
    Task,
    batch_key,
    execute_chunk,
    failed_row,
    spec_columns,
)
from semiactive.errors import UserError

DEFAULT_ALLOWED_FAILURES = 2
"""Worker deaths a run may cause before it is marked failed (3 attempts in all)."""

WINDOW_PER_THREAD = 4
"""Tasks in flight per worker thread: enough to keep workers busy, bounded for the client."""

MAX_CHUNK = 16
"""Most runs in one Dask task (see :func:`chunk_size`)."""

CHUNKS_PER_THREAD = 8
"""At least this many tasks per worker thread, so the end of a campaign stays balanced."""


def chunk_size(total: int | None, nthreads: int) -> int:
    """Runs per Dask task: 1 for small campaigns, up to :data:`MAX_CHUNK` for large ones.

    Dask costs a few ms of CPU per task (the scheduler's transitions, messages, pickling), 5 %
    or more of a 10 s quarter-car run (~85 ms); runs grouped by ``total / (8 * threads)``, at
    most 16, bring it under 1 % while every thread still gets at least 8 tasks.
    """
    if not total:
        return 1
    return max(1, min(MAX_CHUNK, total // (CHUNKS_PER_THREAD * max(nthreads, 1))))


MAX_BATCH = 64
"""Most runs of one batch key in one Dask task (see :func:`batch_size`)."""

LOOKAHEAD = 4096
"""Specs read ahead of the submissions to gather runs of the same batch key."""


def batch_size(total: int | None, nthreads: int) -> int:
    """Runs of one batch key per Dask task: the batched simulator runs them in one call, so a
    batch costs Dask's fixed cost once; as :func:`chunk_size`, every thread still gets at
    least 8 tasks, and a batch holds at most :data:`MAX_BATCH` runs."""
    if not total:
        return 1
    return max(1, min(MAX_BATCH, total // (CHUNKS_PER_THREAD * max(nthreads, 1))))


Item = tuple[str, str, Spec]
"""(job, job kind, spec) of one run."""


class TaskFeeder:
    """Cuts the campaign's runs into Dask tasks: batches of one batch key (:func:`batch_key`),
    up to ``batch`` runs, and chunks of up to ``chunk`` runs without a key.

    Specs are read lazily, at most :data:`LOOKAHEAD` ahead of the submissions; ``accept(spec)``
    says whether a run is to be run at all (new, not in the table)."""

    def __init__(
        self, items: Iterator[Item], chunk: int, batch: int, accept: Callable[[Spec], bool]
    ) -> None:
        self._it = items
        self._chunk = chunk
        self._batch = batch
        self._accept = accept
        self._pools: dict[str, list[Item]] = {}
        self._loose: list[Item] = []
        self._waiting = 0
        self._exhausted = False

    def _read_one(self) -> bool:
        """The next run to do into a pool (or the keyless list); False at the end."""
        while not self._exhausted:
            nxt = next(self._it, None)
            if nxt is None:
                self._exhausted = True
                break
            if not self._accept(nxt[2]):
                continue
            bk = batch_key(nxt[2])
            if bk is None:
                self._loose.append(nxt)
            else:
                self._pools.setdefault(bk, []).append(nxt)
            self._waiting += 1
            return True
        return False

    def _take(self, items: list[Item], n: int) -> list[Item]:
        out = items[:n]
        del items[:n]
        self._waiting -= len(out)
        return out

    def next_items(self) -> list[Item]:
        """A full batch of one key, else a full chunk of keyless runs, else (at the end of the
        specs, or with LOOKAHEAD runs waiting) what there is: keyless runs first, then the
        largest batch. [] when every run has been handed out."""
        pools = self._pools
        while True:
            for bk, pool in pools.items():
                if len(pool) >= self._batch:
                    items = self._take(pool, self._batch)
                    if not pool:
                        del pools[bk]
                    return items
            if len(self._loose) >= self._chunk:
                return self._take(self._loose, self._chunk)
            if self._waiting >= LOOKAHEAD or not self._read_one():
                break
        if self._loose:
            return self._take(self._loose, self._chunk)
        if pools:  # every pool is smaller than a batch here
            return self._take(pools.pop(max(pools, key=lambda b: len(pools[b]))), self._batch)
        return []


CONNECT_TIMEOUT_S = 10.0

NO_WORKERS_TIMEOUT_S = 120.0
"""A campaign waiting this long on a cluster without workers stops with an error (rows kept)."""

log = logging.getLogger(__name__)


@dataclass
class Summary:
    """What a campaign run did (``--json``)."""

    total: int = 0
    """runs of the campaign (distinct keys)"""
    skipped: int = 0
    """already in the table (resumed)"""
    ran: int = 0
    ok: int = 0
    failed: int = 0
    killed_worker: int = 0
    """failed because workers died running them"""
    wall_s: float = 0.0
    cpu_s: float = 0.0
    """sum of the runs' CPU time on the workers"""
    workers: int = 0
    scheduler: str = ""
    out: str = ""
    parts_written: int = 0
    interrupted: bool = False
    version: str = __version__
    errors: list[str] = field(default_factory=list)
    """the first few distinct error messages"""

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _worker_version() -> str:
    # runs on each worker: the package version it imports
    import semiactive

    return semiactive.__version__


@contextlib.contextmanager
def open_client(
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    allowed_failures: int = DEFAULT_ALLOWED_FAILURES,
    connect_timeout_s: float = CONNECT_TIMEOUT_S,
    worker_saturation: float = 1.0,
) -> Iterator[Any]:
    """A ``distributed.Client``: to ``scheduler``, or to a ``LocalCluster`` of ``workers``
    processes of one thread each (default ``os.cpu_count()``) started here and closed after."""
    import dask
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=f"{connect_timeout_s}s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise UserError(f"cannot connect to the Dask scheduler {scheduler}: {exc}") from None
        try:
            _check_worker_versions(client, scheduler)
            yield client
        finally:
            client.close()
        return

    n = workers or os.cpu_count() or 1
    if n < 1:
        raise UserError(f"--workers must be >= 1 (got {n})")
    settings = {
        "distributed.scheduler.allowed-failures": allowed_failures,
        "distributed.scheduler.worker-saturation": worker_saturation,
    }
    with dask.config.set(settings), warnings.catch_warnings():
        # the scheduler's HTTP endpoint falls back to a free port when 8787 is taken: fine
        warnings.filterwarnings("ignore", message="Port 8787 is already in use")
        cluster = LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",  # the embedded cluster listens on loopback only
            dashboard_address=None,  # several users on one machine: no fixed port
            silence_logs=logging.CRITICAL,
        )
        try:
            client = Client(cluster)
            try:
                yield client
            finally:
                client.close()
        finally:
            cluster.close()


def _check_worker_versions(client: Any, address: str) -> None:
    versions: dict[str, str] = client.run(_worker_version)
    if not versions:
        raise UserError(
            f"the Dask scheduler {address} has no workers: start `dask worker {address}`"
        )
    wrong = {w: v for w, v in versions.items() if v != __version__}
    if wrong:
        w, v = next(iter(wrong.items()))
        raise UserError(
            f"worker {w} runs semiactive {v}, this client {__version__}: install the same "
            f"version on every worker ({len(wrong)} of {len(versions)} differ)"
        )


def _failure_of(exc: BaseException) -> tuple[str, bool]:
    """(message, is_killed_worker) of a task that the scheduler gave up on."""
    from distributed.scheduler import KilledWorker

    if isinstance(exc, KilledWorker):
        return (
            f"KilledWorker: {exc.allowed_failures + 1} workers died while running this run "
            "(crash, or the worker memory limit)",
            True,
        )
    return f"{type(exc).__name__}: {exc}", False


def _progress(total: int, enabled: bool) -> Any:
    from tqdm import tqdm

    return tqdm(
        total=total,
        disable=not enabled,
        unit="run",
        desc="campaign",
        file=sys.stderr,
        dynamic_ncols=True,
    )


def _batches(pending: Any, client: Any) -> Iterator[list[Any]]:
    """``pending.batches()``, but a cluster that has had no worker for
    :data:`NO_WORKERS_TIMEOUT_S` (all died, or were stopped) is an error, not a wait forever."""
    last_seen = time.monotonic()
    while not pending.is_empty():
        batch = pending.next_batch(block=False)
        if batch:
            last_seen = time.monotonic()
            yield batch
            continue
        time.sleep(0.01)
        if time.monotonic() - last_seen > 5.0:
            if client.scheduler_info().get("workers"):
                last_seen = time.monotonic() - 5.0 + 1.0  # look again in a second
            elif time.monotonic() - last_seen > NO_WORKERS_TIMEOUT_S:
                raise UserError(
                    f"the Dask cluster has had no workers for {NO_WORKERS_TIMEOUT_S:.0f} s; "
                    "the runs that ended are written, run again to resume"
                )


def stream_runs(
    specs: Iterable[tuple[str, str, Spec]],
    out: Path,
    *,
    client: Any,
    total: int | None = None,
    task: Task | None = None,
    progress: bool = True,
    retry_failed: bool = False,
    window: int | None = None,
    batch_rows: int = 100,
    flush_s: float = 5.0,
    on_row: Callable[[Row], None] | None = None,
    chunk: int | None = None,
) -> Summary:
    """Run every ``(job, job kind, spec)`` not yet in ``out`` on ``client``; rows to ``out``.

    ``specs`` may be a generator (a campaign is expanded lazily); ``total`` is its length for
    the progress bar and the task sizes (runs per Dask task: :func:`chunk_size` and
    :func:`batch_size`, or ``chunk`` for both; :class:`TaskFeeder`). Keys already in the table
    are skipped (with ``retry_failed``, only the ``ok`` ones). Returns the :class:`Summary`; a
    ``KeyboardInterrupt`` writes what has ended, cancels the runs in flight and propagates.
    """
    from distributed import as_completed

    t0 = time.monotonic()
    done = store.done_keys(out, include_failed=not retry_failed)
    nthreads = sum(client.nthreads().values())
    summary = Summary(workers=len(client.nthreads()), scheduler=str(client.scheduler.address))
    summary.out = str(out)
    win = window or max(8, WINDOW_PER_THREAD * nthreads)
    seen: set[str] = set()
    in_flight: dict[str, list[tuple[str, str, Spec]]] = {}
    pending = as_completed()
    it = iter(specs)

    size = chunk or chunk_size(total, nthreads)
    bsize = chunk or batch_size(total, nthreads)
    singles: list[tuple[str, str, Spec]] = []
    """runs of a chunk that lost its workers, resubmitted one per task"""

    def accept(spec: Spec) -> bool:
        """A run not seen before and not in the table (counted either way)."""
        k = spec.key()
        if k in seen:
            return False
        seen.add(k)
        summary.total += 1
        if k in done:
            summary.skipped += 1
            bar.update(1)
            return False
        return True

    feeder = TaskFeeder(it, size, bsize, accept)

    def submit_one() -> bool:
        items = [singles.pop()] if singles else feeder.next_items()
        if not items:
            return False
        # content-addressed: the key of a one-run task is the run's; a chunk's, its runs'
        keys = [s.key() for _, _, s in items]
        name = keys[0] if len(keys) == 1 else hashlib.sha256("".join(keys).encode()).hexdigest()
        fut = client.submit(execute_chunk, items, task, key=f"semiactive-run-{name}", pure=False)
        in_flight[fut.key] = items
        pending.add(fut)
        return True

    def _record(row: Row) -> None:
        writer.add(row)
        if on_row is not None:
            on_row(row)
        summary.ran += 1
        summary.cpu_s += float(row.get("cpu_s") or 0.0)
        if row["status"] == STATUS_OK:
            summary.ok += 1
        else:
            summary.failed += 1
            if len(summary.errors) < 5 and row["error"] not in summary.errors:
                summary.errors.append(row["error"])

    with (
        _progress(total or 0, progress) as bar,
        store.StreamWriter(out, batch_rows=batch_rows, flush_s=flush_s) as writer,
    ):
        try:
            while len(in_flight) < win and submit_one():
                pass
            # the runs that ended since the last look, their results gathered in one request
            for batch in _batches(pending, client):
                ready = [f for f in batch if f.status == "finished"]
                # a result can be lost with its worker before we fetch it: the scheduler
                # recomputes it, and the future comes back through as_completed
                for f in batch:
                    if f.status not in ("finished", "error"):
                        pending.add(f)
                try:
                    results = dict(zip([f.key for f in ready], client.gather(ready), strict=True))
                except Exception:  # one of them was lost meanwhile: look at each again later
                    pending.update(ready)
                    results = {}
                for fut in batch:
                    if fut.status not in ("finished", "error") or (
                        fut.status == "finished" and fut.key not in results
                    ):
                        continue
                    items = in_flight.pop(fut.key)
                    if fut.key in results:
                        for row in results[fut.key]:
                            _record(row)
                        bar.update(len(items))
                    elif len(items) > 1:
                        # a chunk whose workers died: its runs again one by one, so that only
                        # the run that kills workers is given up
                        singles.extend(items)
                    else:  # the scheduler gave the run up (KilledWorker)
                        msg, killed = _failure_of(fut.exception())
                        job, kind, spec = items[0]
                        _record(failed_row(spec, msg, job, kind))
                        summary.killed_worker += killed
                        bar.update(1)
                    fut.release()
                bar.set_postfix(failed=summary.failed, refresh=False)
                while len(in_flight) < win and submit_one():
                    pass
        except KeyboardInterrupt:
            summary.interrupted = True
            client.cancel(list(pending.futures))
            raise
        finally:
            summary.wall_s = time.monotonic() - t0
            writer.flush()
            summary.parts_written = len(writer.parts_written)
    return summary


def run_specs(
    specs: Sequence[Spec],
    *,
    out: Path | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    task: Task | None = None,
    job: str = "",
    job_kind: str = "simulate",
    allowed_failures: int = DEFAULT_ALLOWED_FAILURES,
) -> list[Row]:
    """Run ``specs`` through Dask and return one row per spec, in the order of ``specs``.

    A row is the spec's fields, the metrics of ``task(spec)`` (default
    ``semiactive.hil_sim.evaluate.evaluate``), ``status`` ``"ok"``/``"failed"`` and ``error``.
    With ``out`` the rows are stored there too, and runs already there are not run again;
    ``out=None`` uses a temporary store that is removed afterwards. ``scheduler`` is a Dask
    scheduler address (``tcp://host:8786``); without it a ``LocalCluster`` of ``workers``
    processes (default ``os.cpu_count()``) is started and closed.
    """
    tmp: str | None = None
    if out is None:
        tmp = tempfile.mkdtemp(prefix="semiactive-runs-")
        root = Path(tmp)
    else:
        root = Path(out)
    try:
        with open_client(
            workers=workers, scheduler=scheduler, allowed_failures=allowed_failures
        ) as client:
            stream_runs(
                ((job, job_kind, s) for s in specs),
                root,
                client=client,
                total=len(specs),
                task=task,
                progress=progress,
            )
        return rows_for(root, specs)
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


def rows_for(root: Path, specs: Sequence[Spec]) -> list[Row]:
    """The stored rows of ``specs`` (in that order), without the columns that are null in the
    row (a failed run has no metrics; another scenario's segments); spec fields always kept."""
    if not specs:
        return []
    table = store.read_table(root)
    keys = [s.key() for s in specs]
    wanted = set(keys)
    spec_cols = set(spec_columns(specs[0]))
    by_key: dict[str, Row] = {}
    for row in table.to_pylist():
        if row["key"] in wanted:
            by_key[row["key"]] = {k: v for k, v in row.items() if v is not None or k in spec_cols}
    missing = [k for k in keys if k not in by_key]
    if missing:
        raise UserError(f"{root}: {len(missing)} of {len(keys)} runs have no row")
    return [dict(by_key[k]) for k in keys]
