"""The Parquet results table (parts, atomic writes, unified columns) and the report on it."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pyarrow as pa
import pytest

from semiactive.campaign import store
from semiactive.campaign.report import build_report, format_report, report_json
from semiactive.campaign.task import base_row, execute
from semiactive.cli import main
from semiactive.errors import UserError
from semiactive.hil_sim.evaluate import RunSpec


def _spec(controller: str, setting: float | None, seed: int) -> RunSpec:
    return RunSpec("bump", "quarter", "default", controller, setting, seed)


def _row(
    controller: str, setting: float | None, seed: int, wk: float, tire: float
) -> dict[str, Any]:
    row = base_row(_spec(controller, setting, seed), "sweep")
    row.update(status="ok", error="", cpu_s=0.01, accel_wk_rms=wk, tire_force_rms=tire)
    return row


def test_parts_are_written_in_batches_and_read_back(tmp_path: Path) -> None:
    with store.StreamWriter(tmp_path, batch_rows=3, flush_s=1e9) as w:
        for seed in range(7):
            w.add(_row("constant_current", 1.0, seed, 0.5 + seed, 900.0))
        assert len(w.parts_written) == 2  # 3 + 3 written, 1 buffered
    assert len(store.part_files(tmp_path)) == 3  # the last one on leaving
    assert not list(tmp_path.glob(".*.tmp"))  # the temporary names were renamed
    t = store.read_table(tmp_path)
    assert t.num_rows == 7
    assert sorted(t.column("seed").to_pylist()) == list(range(7))
    assert store.done_keys(tmp_path) == {_spec("constant_current", 1.0, s).key() for s in range(7)}


def test_parts_with_different_columns_unify(tmp_path: Path) -> None:
    with store.StreamWriter(tmp_path, batch_rows=1) as w:
        w.add(_row("adaptive", None, 1, 0.7, 880.0))
        failed = base_row(_spec("adaptive", None, 2), "sweep")
        failed.update(status="failed", error="ValueError: bad", cpu_s=0.0)
        w.add(failed)  # no metric columns at all
        seg = _row("constant_current", 2.0, 1, 0.9, 950.0)
        seg["seg0_accel_wk_rms"] = 0.4
        w.add(seg)
    t = store.read_table(tmp_path)
    assert t.num_rows == 3
    assert t.column("accel_wk_rms").to_pylist()[1] is None
    assert t.column("seg0_accel_wk_rms").to_pylist() == [None, None, 0.4]
    assert t.schema.field("setting").type == pa.float64()
    assert store.done_keys(tmp_path, include_failed=False) == {
        _spec("adaptive", None, 1).key(),
        _spec("constant_current", 2.0, 1).key(),
    }


def test_a_retried_key_reads_as_its_last_row(tmp_path: Path) -> None:
    spec = _spec("adaptive", None, 1)
    with store.StreamWriter(tmp_path, batch_rows=1) as w:
        first = base_row(spec)
        first.update(status="failed", error="KilledWorker: ...")
        w.add(first)
        w.add(_row("adaptive", None, 1, 0.7, 880.0))
    t = store.read_table(tmp_path)
    assert t.num_rows == 1 and t.column("status").to_pylist() == ["ok"]


def test_an_empty_or_missing_dir_is_a_user_error(tmp_path: Path) -> None:
    with pytest.raises(UserError, match="no results"):
        store.read_table(tmp_path)
    assert main(["sim", "campaign", "report", str(tmp_path / "nowhere")]) == 2


def test_a_corrupt_part_is_a_user_error(tmp_path: Path) -> None:
    (tmp_path / "part-000000-abcdef12.parquet").write_bytes(b"not parquet")
    with pytest.raises(UserError, match="not a readable results part"):
        store.read_table(tmp_path)


def test_execute_turns_failures_into_rows() -> None:
    def boom(spec: Any) -> dict[str, float]:
        raise ZeroDivisionError("division by zero")

    row = execute(_spec("adaptive", None, 1), boom, "j")
    assert (row["status"], row["error"], row["job"]) == (
        "failed",
        "ZeroDivisionError: division by zero",
        "j",
    )
    row = execute(_spec("adaptive", None, 1), lambda s: {"accel_rms": math.inf, "key": 1.0})
    assert row["status"] == "failed" and "accel_rms" in row["error"]
    assert row["metric_key"] == 1.0  # a metric never overwrites the engine's columns
    assert row["key"] == _spec("adaptive", None, 1).key()


def test_report_groups_over_seeds(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with store.StreamWriter(tmp_path / "r") as w:
        for setting in (2.0, 1.0):
            for seed, (wk, tire) in enumerate([(0.8, 900.0), (1.0, 1000.0), (0.9, 1100.0)]):
                w.add(_row("constant_current", setting, seed, wk * setting, tire))
        bad = base_row(_spec("adaptive", None, 9), "sweep")
        bad.update(status="failed", error="RuntimeError: x", cpu_s=0.0)
        w.add(bad)
    rep = build_report(tmp_path / "r", plot_dir=tmp_path / "plots")
    (job,) = rep.jobs
    assert (job.runs, job.ok, job.failed) == (7, 6, 1)
    assert job.errors == {"RuntimeError: x": 1}
    assert job.varying == ["controller", "setting"]
    g1, g2 = job.groups  # sorted by setting
    assert g1.keys["setting"] == 1.0 and g1.n == 3
    assert g1.mean["accel_wk_rms"] == pytest.approx(0.9)
    assert g1.std["accel_wk_rms"] == pytest.approx(0.1)  # sample sd, ddof 1
    assert g2.mean["accel_wk_rms"] == pytest.approx(1.8)
    assert g2.mean["tire_force_rms"] == pytest.approx(1000.0)
    assert len(job.plots) == 1 and job.plots[0].stat().st_size > 1000
    text = format_report(rep)
    assert "job sweep (simulate): 7 runs, 6 ok, 1 failed" in text
    assert "0.9 ± 0.1" in text
    data = report_json(rep)
    json.dumps(data)  # NaN spreads became null
    assert main(["sim", "campaign", "report", str(tmp_path / "r"), "--metric", "nope"]) == 2
    assert "no metric column nope" in capsys.readouterr().err
