"""The results table: a directory of Parquet part files, one row per run, written as runs end.

Rows are buffered and written in batches (:class:`StreamWriter`): each batch becomes one part
file ``part-NNNNNN-<id>.parquet``, written to a hidden temporary name, flushed to disk and then
renamed, so a part is either whole or absent (a crash or Ctrl-C loses only what was still in the
buffer or in flight, never a written row). Parts may have different columns (failed rows have no
metrics, scenarios differ in road segments); reading unifies them, missing values are null.

A key that appears more than once (a failed run retried with ``--retry-failed``) is read as its
last row, in part order.
"""

from __future__ import annotations

import re
import time
import uuid
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from semiactive.atomic import atomic_path
from semiactive.errors import UserError

PART_GLOB = "part-*.parquet"
_PART_RE = re.compile(r"^part-(\d{6})-[0-9a-f]+\.parquet$")


def part_files(root: Path) -> list[Path]:
    """The complete part files of ``root`` in the order they were written."""
    if not root.is_dir():
        return []
    return sorted(p for p in root.glob(PART_GLOB) if _PART_RE.match(p.name))


def _read_part(path: Path, columns: list[str] | None = None) -> pa.Table:
    try:
        if columns is None:
            return pq.read_table(path)
        have = set(pq.read_schema(path).names)
        return pq.read_table(path, columns=[c for c in columns if c in have])
    except (OSError, pa.ArrowException) as exc:
        raise UserError(f"{path}: not a readable results part: {exc}") from None


def done_keys(root: Path, *, include_failed: bool = True) -> set[str]:
    """Keys of the runs already in the table (only the ``ok`` ones if not ``include_failed``).

    Reads the ``key`` and ``status`` columns only: 10 000 runs cost a few MB of memory.
    """
    status: dict[str, str] = {}
    for part in part_files(root):
        t = _read_part(part, ["key", "status"])
        for k, s in zip(t.column("key").to_pylist(), t.column("status").to_pylist(), strict=True):
            status[k] = s
    if include_failed:
        return set(status)
    return {k for k, s in status.items() if s == "ok"}


def read_table(root: Path) -> pa.Table:
    """Every part of ``root`` as one table (columns unified, the last row of each key)."""
    parts = part_files(root)
    if not parts:
        raise UserError(f"{root}: no results (no {PART_GLOB} files): run a campaign into it first")
    table = pa.concat_tables([_read_part(p) for p in parts], promote_options="permissive")
    keys = table.column("key").to_pylist()
    last = {k: i for i, k in enumerate(keys)}
    if len(last) != len(keys):
        table = table.take(sorted(last.values()))
    return table


def _next_seq(root: Path) -> int:
    seqs = [int(m.group(1)) for p in part_files(root) if (m := _PART_RE.match(p.name))]
    return max(seqs, default=-1) + 1


def _table_of(rows: list[dict[str, Any]]) -> pa.Table:
    # columns in first-seen order; a value missing from a row is null
    names: dict[str, None] = {}
    for r in rows:
        names.update(dict.fromkeys(r))
    return pa.table({n: pa.array([r.get(n) for r in rows]) for n in names})


class StreamWriter:
    """Buffers rows and writes a part every ``batch_rows`` rows or ``flush_s`` seconds.

    Use as a context manager: leaving it (also by an exception or Ctrl-C) writes what is
    buffered. Memory is bounded by the batch, whatever the campaign's size.
    """

    def __init__(self, root: Path, *, batch_rows: int = 100, flush_s: float = 5.0) -> None:
        self.root = root
        self.batch_rows = batch_rows
        self.flush_s = flush_s
        self.rows_written = 0
        self.parts_written: list[Path] = []
        self._buffer: list[dict[str, Any]] = []
        self._last_flush = time.monotonic()
        try:
            root.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UserError(f"{root}: cannot create the results directory: {exc}") from None
        self._seq = _next_seq(root)
        self._tag = uuid.uuid4().hex[:8]

    def add(self, row: dict[str, Any]) -> None:
        self._buffer.append(row)
        if (
            len(self._buffer) >= self.batch_rows
            or time.monotonic() - self._last_flush >= self.flush_s
        ):
            self.flush()

    def extend(self, rows: Iterable[dict[str, Any]]) -> None:
        for r in rows:
            self.add(r)

    def flush(self) -> Path | None:
        """Write the buffer as one part (atomically); ``None`` if it was empty."""
        self._last_flush = time.monotonic()
        if not self._buffer:
            return None
        table = _table_of(self._buffer)
        name = f"part-{self._seq:06d}-{self._tag}.parquet"
        final = self.root / name
        # atomic: the replaced file's mode (0644 new), the file and the directory fsynced
        with atomic_path(final) as tmp, open(tmp, "wb") as f:
            pq.write_table(table, f, compression="zstd")
        self._seq += 1
        self.rows_written += len(self._buffer)
        self.parts_written.append(final)
        self._buffer = []
        return final

    def __enter__(self) -> StreamWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.flush()
