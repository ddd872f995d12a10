"""The campaign engine on a real Dask cluster: 2 worker processes, short runs.

One LocalCluster on 127.0.0.1 serves the module (started once: a worker process costs a second
or two of imports); the tests reach it through its scheduler address, the ``--scheduler`` path.
``run_specs(workers=2)`` and the CLI start their own embedded cluster in one test each.
"""

from __future__ import annotations

import json
import math
import os
import sys
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import cloudpickle
import dask
import pytest
from distributed import LocalCluster

from semiactive.campaign import store
from semiactive.campaign.engine import open_client, run_specs, stream_runs
from semiactive.campaign.task import execute
from semiactive.cli import main
from semiactive.errors import UserError
from semiactive.hil_sim.evaluate import RunSpec

# the test tasks below travel to the workers by value (the test module is not importable there)
cloudpickle.register_pickle_by_value(sys.modules[__name__])

TINY = """
name: tiny
speed: 10.0
duration: 0.5
road:
  segments:
    - {kind: iso8608, class: C, length: 6.0}
"""

METRICS = ("accel_rms", "accel_wk_rms", "tire_force_rms")


def _cluster() -> LocalCluster:
    # what a user's cluster would be configured with: a run that kills 2 workers is given up
    with dask.config.set(
        {
            "distributed.scheduler.allowed-failures": 1,
            "distributed.scheduler.worker-saturation": 1.0,
        }
    ):
        cluster = LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
        )
    return cluster


@pytest.fixture(scope="module")
def scheduler() -> Iterator[str]:
    cluster = _cluster()
    try:
        yield str(cluster.scheduler_address)
    finally:
        cluster.close()


@pytest.fixture
def fresh_scheduler() -> Iterator[str]:
    """A cluster of its own for the tests that kill workers (their restarts must not depend on
    what earlier tests left on the shared one)."""
    cluster = _cluster()
    try:
        yield str(cluster.scheduler_address)
    finally:
        cluster.close()


@pytest.fixture
def tiny(tmp_path: Path) -> Path:
    p = tmp_path / "tiny.yaml"
    p.write_text(TINY, encoding="utf-8")
    return p


def _specs(scenario: Path, n: int) -> list[RunSpec]:
    return [
        RunSpec(
            scenario=str(scenario),
            vehicle="quarter",
            damper="default",
            controller="constant_current",
            setting=0.5 + 0.25 * k,
            seed=k,
        )
        for k in range(n)
    ]


def _fake_metrics(spec: Any) -> Mapping[str, Any]:
    if spec.seed == 13:
        raise RuntimeError("road file corrupt")
    if spec.seed == 14:
        return {"accel_rms": math.nan, "tire_force_rms": 900.0}
    if spec.seed == 15:
        os._exit(3)  # a segfault-like death of the worker process, every time
    if spec.seed == 16:
        marker = Path(spec.scenario).with_suffix(".died-once")
        if not marker.exists():
            marker.write_text("x")
            os._exit(3)  # dies once: Dask retries it on a fresh worker
    return {"accel_rms": float(spec.seed), "tire_force_rms": 2.0 * spec.seed}


def test_small_campaign_matches_the_serial_loop(scheduler: str, tiny: Path, tmp_path: Path) -> None:
    specs = _specs(tiny, 6)
    rows = run_specs(specs, out=tmp_path / "out", scheduler=scheduler, progress=False)
    serial = [execute(s) for s in specs]
    assert [r["key"] for r in rows] == [s.key() for s in specs]
    for r, s in zip(rows, serial, strict=True):
        assert r["status"] == "ok", r["error"]
        assert r["setting"] == s["setting"]
        for m in METRICS:
            assert r[m] == s[m]  # bit for bit: the same pure task on another process
    assert len(store.part_files(tmp_path / "out")) >= 1


def test_embedded_local_cluster_of_two_workers(tiny: Path) -> None:
    specs = _specs(tiny, 3)
    rows = run_specs(specs, workers=2, progress=False)  # out=None: temporary store
    assert [r["status"] for r in rows] == ["ok"] * 3
    assert all(r["tire_force_rms"] > 0 for r in rows)


def test_resume_after_an_interrupted_campaign(scheduler: str, tiny: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    specs = _specs(tiny, 8)
    seen: list[str] = []

    def interrupt_after_three(row: dict[str, Any]) -> None:
        seen.append(row["key"])
        if len(seen) == 3:
            raise KeyboardInterrupt

    with open_client(scheduler=scheduler) as client:
        with pytest.raises(KeyboardInterrupt):
            stream_runs(
                (("j", "simulate", s) for s in specs),
                out,
                client=client,
                progress=False,
                on_row=interrupt_after_three,
                task=_fake_metrics,
            )
        assert store.done_keys(out) == set(seen)  # what ended was written, nothing else
        summary = stream_runs(
            (("j", "simulate", s) for s in specs),
            out,
            client=client,
            progress=False,
            task=_fake_metrics,
        )
    assert summary.skipped == 3 and summary.ran == 5 and summary.failed == 0
    table = store.read_table(out)
    assert sorted(table.column("key").to_pylist()) == sorted(s.key() for s in specs)
    assert sorted(table.column("accel_rms").to_pylist()) == [float(k) for k in range(8)]


def test_failing_runs_are_rows_and_do_not_stop_the_campaign(
    fresh_scheduler: str, tiny: Path, tmp_path: Path
) -> None:
    scheduler = fresh_scheduler
    specs = _specs(tiny, 2) + [
        RunSpec(str(tiny), "quarter", "default", "constant_current", 1.0, seed)
        for seed in (13, 14, 15, 16)
    ]
    rows = run_specs(
        specs, out=tmp_path / "out", scheduler=scheduler, progress=False, task=_fake_metrics
    )
    by_seed = {r["seed"]: r for r in rows}
    assert by_seed[0]["status"] == by_seed[1]["status"] == "ok", [r["error"] for r in rows]
    assert by_seed[13]["status"] == "failed"
    assert by_seed[13]["error"] == "RuntimeError: road file corrupt"
    assert by_seed[14]["status"] == "failed"
    assert "non-finite" in by_seed[14]["error"] and "accel_rms" in by_seed[14]["error"]
    assert math.isnan(by_seed[14]["accel_rms"])  # the NaN is kept in the table
    assert by_seed[15]["status"] == "failed"
    assert by_seed[15]["error"].startswith("KilledWorker: 2 workers died")
    assert by_seed[16]["status"] == "ok"  # one worker death: retried, then fine
    assert by_seed[16]["accel_rms"] == 16.0


def test_a_second_run_skips_everything(scheduler: str, tiny: Path, tmp_path: Path) -> None:
    specs = _specs(tiny, 4)
    out = tmp_path / "out"
    run_specs(specs, out=out, scheduler=scheduler, progress=False, task=_fake_metrics)
    parts = store.part_files(out)
    with open_client(scheduler=scheduler) as client:
        summary = stream_runs(
            (("", "simulate", s) for s in specs), out, client=client, progress=False
        )
    assert (summary.total, summary.skipped, summary.ran) == (4, 4, 0)
    assert store.part_files(out) == parts  # nothing written


def test_unreachable_scheduler_is_a_user_error(tiny: Path) -> None:
    with (
        pytest.raises(UserError, match="cannot connect to the Dask scheduler"),
        open_client(scheduler="tcp://127.0.0.1:1", connect_timeout_s=0.5),
    ):
        pass


CAMPAIGN = """
name: cli
jobs:
  - name: sweep
    kind: simulate
    scenario: {scenario}
    controller:
      - {{preset: constant_current, setting: {{start: 0.5, stop: 1.5, step: 0.5}}}}
    seed: [1, 2]
"""


def test_cli_run_and_report_against_the_scheduler(
    scheduler: str, tiny: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    camp = tmp_path / "c.yaml"
    camp.write_text(CAMPAIGN.format(scenario=tiny.name), encoding="utf-8")  # relative path
    out = tmp_path / "out"
    rc = main(
        ["sim", "campaign", "run", str(camp), "--out", str(out), "--scheduler", scheduler, "--json"]
    )
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    assert (summary["total"], summary["ok"], summary["failed"]) == (6, 6, 0)
    rc = main(
        ["sim", "campaign", "run", str(camp), "--out", str(out), "--scheduler", scheduler, "--json"]
    )
    assert rc == 0
    assert json.loads(capsys.readouterr().out)["skipped"] == 6

    rc = main(["sim", "campaign", "report", str(out), "--json", "--out", str(tmp_path / "plots")])
    assert rc == 0
    rep = json.loads(capsys.readouterr().out)
    (job,) = rep["jobs"]
    assert job["job"] == "sweep" and job["varying"] == ["setting"]
    assert [g["setting"] for g in job["groups"]] == [0.5, 1.0, 1.5]
    assert all(g["n"] == 2 for g in job["groups"])
    assert job["plots"] and all(Path(p).stat().st_size > 0 for p in job["plots"])


def test_cli_rejects_workers_with_a_scheduler(tiny: Path, tmp_path: Path) -> None:
    camp = tmp_path / "c.yaml"
    camp.write_text(CAMPAIGN.format(scenario=tiny), encoding="utf-8")
    out = tmp_path / "out"
    argv = ["sim", "campaign", "run", str(camp), "--out", str(out), "--workers", "2"]
    assert main([*argv, "--scheduler", "tcp://127.0.0.1:1"]) == 2
    assert not out.exists()


FRONT = """
name: f
jobs:
  - name: tiny-front
    kind: front
    scenario: {scenario}
    seeds: 2
    controllers: [adaptive]
    currents: [0.5, 1.5]
    dampings: [1500]
"""


def test_front_job_runs_and_reports_through_the_front_analysis(
    scheduler: str, tiny: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    camp = tmp_path / "f.yaml"
    camp.write_text(FRONT.format(scenario=tiny), encoding="utf-8")
    assert main(["sim", "campaign", "plan", str(camp), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["runs"] == 2 * (2 + 1 + 1)
    out = tmp_path / "out"
    argv = ["sim", "campaign", "run", str(camp), "--out", str(out), "--scheduler", scheduler]
    assert main([*argv, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["ok"] == 8
    plots = tmp_path / "plots"
    assert main(["sim", "campaign", "report", str(out), "--json", "--out", str(plots)]) == 0
    (job,) = json.loads(capsys.readouterr().out)["jobs"]
    assert job["kind"] == "front"
    (fr,) = job["front"]  # one scenario x vehicle x damper
    assert fr["seeds"] == [1, 2]
    assert any("front" in Path(p).name or p.endswith(".png") for p in job["plots"])
    assert main(["sim", "campaign", "report", str(out)]) == 0
    assert "job tiny-front (front): 8 runs, 8 ok, 0 failed" in capsys.readouterr().out


def test_a_chunk_that_kills_workers_is_split_and_only_the_killer_fails(
    fresh_scheduler: str, tiny: Path, tmp_path: Path
) -> None:
    scheduler = fresh_scheduler
    specs = [
        RunSpec(str(tiny), "quarter", "default", "constant_current", 1.0, seed)
        for seed in (1, 15, 2, 3, 4, 5)
    ]
    with open_client(scheduler=scheduler) as client:
        summary = stream_runs(
            (("j", "simulate", s) for s in specs),
            tmp_path / "out",
            client=client,
            progress=False,
            task=_fake_metrics,
            chunk=3,  # seeds 1, 15, 2 share a task with the killer
        )
    assert (summary.ok, summary.failed, summary.killed_worker) == (5, 1, 1)
    rows = {r["seed"]: r for r in store.read_table(tmp_path / "out").to_pylist()}
    assert rows[15]["error"].startswith("KilledWorker")
    assert rows[1]["accel_rms"] == 1.0 and rows[2]["accel_rms"] == 2.0


def _fails_first(spec: Any) -> Mapping[str, Any]:
    marker = Path(spec.scenario).with_suffix(f".failed-{spec.seed}")
    if not marker.exists():
        marker.write_text("x")
        raise OSError("disk full")
    return {"accel_rms": float(spec.seed)}


def test_retry_failed_runs_only_the_failed_ones_again(
    scheduler: str, tiny: Path, tmp_path: Path
) -> None:
    specs = _specs(tiny, 3)
    out = tmp_path / "out"
    (tiny.with_suffix(".failed-0")).write_text("x")  # seed 0 succeeds at once
    with open_client(scheduler=scheduler) as client:
        items = [("j", "simulate", s) for s in specs]
        first = stream_runs(items, out, client=client, progress=False, task=_fails_first)
        assert (first.ok, first.failed) == (1, 2)
        again = stream_runs(items, out, client=client, progress=False, task=_fails_first)
        assert (again.skipped, again.ran) == (3, 0)  # a plain re-run skips failed rows too
        retry = stream_runs(
            items, out, client=client, progress=False, task=_fails_first, retry_failed=True
        )
    assert (retry.skipped, retry.ran, retry.ok) == (1, 2, 2)
    table = store.read_table(out)  # the new rows supersede the failed ones
    assert table.num_rows == 3 and set(table.column("status").to_pylist()) == {"ok"}
