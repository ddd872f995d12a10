"""The campaign engine sends batches (issue 21): grouping, identical rows, resume.

Runs that share a road, seed, car, damper and perturbation (``RunSpec.batch_key``) and have a
controller of the batched simulator go to a worker as one Dask task; a run's row is the same
whether it ran alone (``execute``, the reference simulator) or in a batch.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from distributed import LocalCluster

from semiactive.campaign import store
from semiactive.campaign.engine import (
    LOOKAHEAD,
    TaskFeeder,
    batch_size,
    open_client,
    run_specs,
    stream_runs,
)
from semiactive.campaign.task import execute, execute_chunk
from semiactive.hil_sim.evaluate import RunSpec

TINY = """
name: tiny
speed: 12.0
duration: 0.6
road:
  segments:
    - {kind: iso8608, class: C, length: 8.0}
"""

VOLATILE = ("cpu_s",)
"""Not a metric: a batched run's CPU time is its share of the batch."""


@pytest.fixture(scope="module")
def scheduler() -> Iterator[str]:
    cluster = LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    )
    try:
        yield str(cluster.scheduler_address)
    finally:
        cluster.close()


@pytest.fixture
def tiny(tmp_path: Path) -> Path:
    p = tmp_path / "tiny.yaml"
    p.write_text(TINY, encoding="utf-8")
    return p


def _front(scenario: Path) -> list[RunSpec]:
    specs = []
    for seed in (1, 2):
        for vehicle in ("quarter", "full"):
            common: dict[str, Any] = dict(
                scenario=str(scenario), vehicle=vehicle, damper="default", seed=seed
            )
            specs += [
                RunSpec(**common, controller="constant_current", setting=i) for i in (0.3, 2.0)
            ]
            specs += [RunSpec(**common, controller="linear", setting=c) for c in (800.0, 2500.0)]
            specs += [RunSpec(**common, controller="skyhook", setting=None)]
            specs += [RunSpec(**common, controller="adaptive", setting=None)]  # not batched
    return specs


def _same_row(a: dict[str, Any], b: dict[str, Any]) -> None:
    """Equal rows (bit for bit) but for the CPU time; a null column = an absent one (the
    table's reader drops the nulls of other rows' columns)."""

    def kept(row: dict[str, Any]) -> dict[str, Any]:
        return {k: v for k, v in row.items() if k not in VOLATILE and v is not None}

    assert kept(a) == kept(b)


def test_the_batch_key_groups_what_shares_a_road_and_a_car(tiny: Path) -> None:
    specs = _front(tiny)
    keys = {s.batch_key() for s in specs}
    assert None in keys  # adaptive goes alone
    assert len(keys - {None}) == 4  # (seed, vehicle) pairs
    a, b = specs[0], specs[1]
    assert a.batch_key() == b.batch_key() and a.key() != b.key()


def test_the_feeder_cuts_batches_of_one_key_and_chunks_of_the_rest(tiny: Path) -> None:
    specs = _front(tiny)
    items = [("j", "simulate", s) for s in specs + specs[:3]]  # duplicates are dropped
    seen: set[str] = set()

    def accept(spec: Any) -> bool:
        new = spec.key() not in seen
        seen.add(spec.key())
        return new

    feeder = TaskFeeder(iter(items), 2, 3, accept)
    tasks = []
    while t := feeder.next_items():
        tasks.append(t)
    got = [s for t in tasks for _, _, s in t]
    assert sorted(s.key() for s in got) == sorted(s.key() for s in specs)  # each run once
    for t in tasks:
        keys = {s.batch_key() for _, _, s in t}
        assert len(keys) == 1  # a task never mixes batch keys (nor keyed and keyless runs)
        assert len(t) <= (3 if keys != {None} else 2)
    assert max(len(t) for t in tasks) == 3
    assert batch_size(10_000, 2) == 64 and batch_size(10, 2) == 1 and LOOKAHEAD >= 64


def test_rows_are_the_same_alone_or_batched_and_resume_works(
    scheduler: str, tiny: Path, tmp_path: Path
) -> None:
    specs = _front(tiny)
    alone = {s.key(): execute(s) for s in specs}  # one by one, the reference simulator
    out = tmp_path / "out"
    # half done: every other run of the front first, in batches of up to 4
    half = specs[::2]
    with open_client(scheduler=scheduler) as client:
        first = stream_runs(
            (("", "simulate", s) for s in half), out, client=client, progress=False, chunk=4
        )
        assert (first.ran, first.failed) == (len(half), 0)
        assert store.done_keys(out) == {s.key() for s in half}
        summary = stream_runs(
            (("", "simulate", s) for s in specs), out, client=client, progress=False, chunk=4
        )
    assert summary.skipped == len(half) and summary.ran == len(specs) - len(half)
    assert summary.failed == 0
    rows = run_specs(specs, out=out, scheduler=scheduler, progress=False)  # all stored: reads
    for row in rows:
        ref = alone[row["key"]]
        assert row["status"] == "ok", row["error"]
        _same_row(ref, row)
        assert row["cpu_s"] > 0.0


def test_a_chunk_on_the_worker_equals_its_runs_one_by_one(tiny: Path) -> None:
    specs = _front(tiny)[:6]
    rows = execute_chunk([("j", "simulate", s) for s in specs])
    for s, row in zip(specs, rows, strict=True):
        _same_row(execute(s, job="j"), row)


def test_the_feeder_reads_the_specs_lazily(tiny: Path) -> None:
    consumed = 0

    def endless() -> Iterator[tuple[str, str, RunSpec]]:
        nonlocal consumed
        seed = 0
        while True:  # every run its own road seed: no batch ever fills
            seed += 1
            consumed += 1
            yield "j", "simulate", RunSpec(str(tiny), "quarter", "default", "linear", 900.0, seed)

    feeder = TaskFeeder(endless(), 16, 64, lambda spec: True)
    first = feeder.next_items()
    assert len(first) == 1 and consumed == LOOKAHEAD  # read ahead that far, not further
    assert len(feeder.next_items()) == 1 and consumed == LOOKAHEAD + 1
