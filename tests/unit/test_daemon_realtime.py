"""The optional real-time set-up: every step reports its outcome, a refusal is not fatal."""

from __future__ import annotations

import gc
import os
import sys
from collections.abc import Iterator

import pytest

from semiactive.config import RealtimeConfig
from semiactive.daemon import realtime
from semiactive.daemon.realtime import configure_realtime


@pytest.fixture(autouse=True)
def _restore_process_state() -> Iterator[None]:
    interval, thresholds = sys.getswitchinterval(), gc.get_threshold()
    affinity = os.sched_getaffinity(0)
    yield
    sys.setswitchinterval(interval)
    gc.unfreeze()
    gc.set_threshold(*thresholds)
    os.sched_setaffinity(0, affinity)


def test_nothing_requested_only_shortens_the_gil_switch_interval() -> None:
    out = configure_realtime(
        RealtimeConfig(sched_fifo_priority=0, gc_freeze=False, lock_memory=False)
    )
    assert list(out) == ["gil"]
    assert sys.getswitchinterval() == pytest.approx(realtime.SWITCH_INTERVAL_S)


def test_a_refused_step_is_reported_not_raised(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*args: object) -> None:
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    out = configure_realtime(
        RealtimeConfig(sched_fifo_priority=40, cpu_affinity=[10_000], gc_freeze=False)
    )
    assert out["sched_fifo"] == "not applied (not permitted); running SCHED_OTHER"
    assert out["cpu_affinity"].startswith("not applied (")


def test_gc_freeze_and_affinity_are_applied() -> None:
    cpu = min(os.sched_getaffinity(0))
    out = configure_realtime(
        RealtimeConfig(sched_fifo_priority=0, cpu_affinity=[cpu], gc_freeze=True)
    )
    assert out["cpu_affinity"] == f"pinned to CPUs [{cpu}]"
    assert os.sched_getaffinity(0) == {cpu}
    assert gc.get_freeze_count() > 0 and out["gc"].startswith("frozen")
