"""One run as a pure task: a spec in, one flat row out (what a Dask worker executes).

The row is the spec's fields (perturbation fields prefixed ``perturbation_``), ``key`` (the
spec's content hash), the task's metrics, ``status`` (``ok`` / ``failed``), ``error`` (empty when
ok) and ``cpu_s`` (process CPU time of the task on its worker [s]). A run that raises, or returns
a non-finite metric (the model blew up), is a ``failed`` row, never an exception: one bad run
must not stop a campaign of thousands. This module imports neither Dask nor pyarrow, so a worker
pays for them only once, through the engine.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Mapping
from typing import Any, Protocol

from semiactive import __version__

Row = dict[str, Any]

STATUS_OK = "ok"
STATUS_FAILED = "failed"

RESERVED = ("key", "job", "job_kind", "status", "error", "cpu_s", "version", "spec")
"""Columns the engine owns; a metric of the same name is stored as ``metric_<name>``."""

MAX_ERROR_CHARS = 2000
"""A traceback-sized message at most: a table of 10 000 failures must stay small."""


class Spec(Protocol):
    """What the engine needs of a run (``semiactive.hil_sim.evaluate.RunSpec`` is one)."""

    def key(self) -> str: ...

    def to_dict(self) -> dict[str, Any]: ...


Task = Callable[[Any], Mapping[str, Any]]


def default_task(spec: Any) -> Mapping[str, Any]:
    """``semiactive.hil_sim.evaluate.evaluate(spec)``, imported on the worker."""
    from semiactive.hil_sim.evaluate import evaluate

    return evaluate(spec)


def spec_columns(spec: Spec) -> Row:
    """The spec as flat columns: a nested mapping becomes ``parent_child`` columns
    (``perturbation_latency``)."""
    out: Row = {}
    for name, value in spec.to_dict().items():
        if isinstance(value, Mapping):
            for sub, v in value.items():
                out[f"{name}_{sub}"] = v
        else:
            out[name] = value
    return out


def base_row(spec: Spec, job: str = "", job_kind: str = "simulate") -> Row:
    """The columns every row has, before the run: spec fields, key, job, version, spec JSON."""
    row = spec_columns(spec)
    row["key"] = spec.key()
    row["job"] = job
    row["job_kind"] = job_kind
    row["version"] = __version__
    # the canonical spec, so a row can be turned back into a RunSpec (RunSpec.from_dict)
    row["spec"] = json.dumps(spec.to_dict(), sort_keys=True)
    return row


def failed_row(
    spec: Spec, error: str, job: str = "", job_kind: str = "simulate", cpu_s: float = 0.0
) -> Row:
    row = base_row(spec, job, job_kind)
    row.update(status=STATUS_FAILED, error=error[:MAX_ERROR_CHARS], cpu_s=cpu_s)
    return row


def _nonfinite(metrics: Mapping[str, Any]) -> list[str]:
    return [
        k
        for k, v in metrics.items()
        if isinstance(v, float | int) and not isinstance(v, bool) and not math.isfinite(v)
    ]


def execute(spec: Spec, task: Task | None = None, job: str = "", job_kind: str = "simulate") -> Row:
    """Run ``task(spec)`` (default: ``evaluate``) and return its row; never raises on a bad run.

    ``KeyboardInterrupt`` and ``SystemExit`` still propagate (they are not a run's failure).
    """
    fn = task or default_task
    t0 = time.process_time()
    outcome: Mapping[str, Any] | Exception
    try:
        outcome = dict(fn(spec))
    except Exception as exc:  # any failure of one run is data, not a crash of the campaign
        outcome = exc
    return outcome_row(spec, outcome, time.process_time() - t0, job, job_kind)


def outcome_row(
    spec: Spec,
    outcome: Mapping[str, Any] | BaseException,
    cpu_s: float,
    job: str = "",
    job_kind: str = "simulate",
) -> Row:
    """The row of one run from its metrics (or the exception it raised) and its CPU time."""
    if isinstance(outcome, BaseException):
        return failed_row(spec, f"{type(outcome).__name__}: {outcome}", job, job_kind, cpu_s)
    metrics = dict(outcome)
    row = base_row(spec, job, job_kind)
    for name, value in metrics.items():
        row[f"metric_{name}" if name in RESERVED or name in row else name] = value
    bad = _nonfinite(metrics)
    if bad:
        row.update(
            status=STATUS_FAILED,
            error="non-finite metrics (the run blew up?): " + ", ".join(sorted(bad)),
        )
    else:
        row.update(status=STATUS_OK, error="")
    row["cpu_s"] = cpu_s
    return row


def execute_chunk(items: list[tuple[str, str, Spec]], task: Task | None = None) -> list[Row]:
    """Several runs in one Dask task (``(job, job kind, spec)`` each), one row per run.

    With a ``task``, each run is the same pure ``execute(spec, task)``. With the default task
    the runs go to ``semiactive.hil_sim.batch.evaluate_many``: the ones the compiled simulator
    implements advance together in one batch (the engine groups runs that share their road,
    car and perturbation: :func:`batch_key`), the others run one by one as ``evaluate``; a
    run's metrics are the same either way. Grouping also spreads Dask's fixed cost per task
    (scheduling, messages, serialisation: a few ms of CPU here) over the runs.
    """
    if task is not None:
        return [execute(spec, task, job, kind) for job, kind, spec in items]
    from semiactive.hil_sim.batch import evaluate_many

    outcomes = evaluate_many([spec for _, _, spec in items])
    return [
        outcome_row(spec, outcome, cpu, job, kind)
        for (job, kind, spec), (outcome, cpu) in zip(items, outcomes, strict=True)
    ]


def batch_key(spec: Spec) -> str | None:
    """The spec's ``batch_key()`` if it has one: runs with the same key may share a batch of
    the compiled simulator; None = the run goes alone (or with any others in a chunk)."""
    fn = getattr(spec, "batch_key", None)
    return fn() if callable(fn) else None
