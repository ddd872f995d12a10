"""The tick source's bookkeeping (pure) and the timerfd it reads (no timing assertions)."""

from __future__ import annotations

import asyncio
import time

import pytest
from hypothesis import given
from hypothesis import strategies as st

from semiactive.daemon.ratekeeper import (
    CallAtTicker,
    LatenessHistogram,
    Ratekeeper,
    Tick,
    TimerFd,
    TimerFdTicker,
    start_ticker,
)

PERIOD = 1_000_000  # 1 kHz in ns


def test_expirations_skip_forward_and_count_missed() -> None:
    rk = Ratekeeper(1000.0, start_ns=0)
    tick = rk.on_expirations(1, now_ns=PERIOD + 30_000)
    assert tick is not None
    assert (tick.index, tick.deadline_ns, tick.lateness_ns, tick.missed) == (
        1,
        PERIOD,
        30_000,
        0,
    )
    # Three periods elapsed at once: one tick for the newest deadline, two counted as missed.
    tick = rk.on_expirations(3, now_ns=4 * PERIOD + 10_000)
    assert tick is not None
    assert (tick.index, tick.lateness_ns, tick.missed) == (4, 10_000, 2)
    assert (rk.ticks, rk.missed) == (2, 2)
    assert rk.on_expirations(0, now_ns=5 * PERIOD) is None  # spurious wake-up: nothing
    assert rk.next_deadline_ns() == 5 * PERIOD


def test_on_wakeup_derives_elapsed_periods_from_the_clock() -> None:
    rk = Ratekeeper(1000.0, start_ns=0)
    assert rk.on_wakeup(PERIOD // 2) is None  # early: no deadline passed yet
    tick = rk.on_wakeup(3 * PERIOD + 5)
    assert tick is not None and tick.index == 3 and tick.missed == 2 and tick.lateness_ns == 5


def test_rate_must_be_positive() -> None:
    with pytest.raises(ValueError, match="rate must be > 0"):
        Ratekeeper(0.0)


@given(st.lists(st.integers(min_value=0, max_value=30_000_000), min_size=1, max_size=300))
def test_histogram_percentiles_bound_the_samples(samples_ns: list[int]) -> None:
    h = LatenessHistogram(max_us=20_000)
    for s in samples_ns:
        h.add(s)
    ordered = sorted(samples_ns)
    summary = h.summary()
    assert summary["samples"] == len(samples_ns)
    assert summary["max_us"] == ordered[-1] / 1000
    # 1 us bins: the reported percentile is the upper edge of the bin of the exact order
    # statistic, so it is within 1 us above it (or the exact max when it overflowed).
    for q in (50, 99, 99.9):
        rank = max(1, round(q / 100 * len(ordered) + 0.5 - 1e-9))
        exact_us = ordered[min(rank, len(ordered)) - 1] / 1000
        got = h.percentile_us(q)
        assert exact_us <= got <= max(exact_us + 1, summary["max_us"])
    assert h.percentile_us(50) <= h.percentile_us(99) <= h.percentile_us(99.9)


def test_negative_lateness_counts_as_zero() -> None:
    h = LatenessHistogram()
    h.add(-5000)
    assert h.max_ns == 0 and h.percentile_us(50) == 1.0


def test_timerfd_reports_elapsed_periods_without_replaying_them() -> None:
    try:
        fd = TimerFd()
    except OSError as exc:
        pytest.skip(f"no timerfd here: {exc}")
    try:
        first = time.monotonic_ns() + 1_000_000
        fd.arm(first, PERIOD)
        time.sleep(0.02)

        def due(t_ns: int) -> int:  # deadlines first + k*PERIOD passed by t_ns
            return 0 if t_ns < first else (t_ns - first) // PERIOD + 1

        before = time.monotonic_ns()
        n = fd.read_expirations()
        after = time.monotonic_ns()
        # One read reports every period elapsed so far, as a count (no burst of wake-ups).
        assert due(before) <= n <= due(after)
        assert n >= 19
        n2 = fd.read_expirations()
        assert n + n2 <= due(time.monotonic_ns())  # what was read is not reported again
    finally:
        fd.close()


@pytest.mark.parametrize("kind", ["timerfd", "call_at"])
def test_tickers_drive_callbacks_on_the_loop(kind: str) -> None:
    ticks: list[int] = []

    async def main() -> None:
        loop = asyncio.get_running_loop()
        done = asyncio.Event()

        def cb(tick: object) -> None:
            ticks.append(tick.index)  # type: ignore[attr-defined]
            if len(ticks) >= 20:
                done.set()

        ticker, text = start_ticker(loop, 1000.0, cb, prefer_timerfd=kind == "timerfd")
        assert ticker.kind == kind and kind in text
        await asyncio.wait_for(done.wait(), timeout=10)
        ticker.stop()
        assert isinstance(ticker, TimerFdTicker if kind == "timerfd" else CallAtTicker)
        assert ticker.ratekeeper.ticks == len(ticks)

    asyncio.run(main())
    assert ticks == sorted(set(ticks))  # deadlines strictly advance, never replayed


def test_an_overrunning_cycle_runs_the_next_tick_at_once_and_counts_the_missed() -> None:
    # The timerfd ticker reads the clock first and the fd after the cycle: a cycle that
    # overruns still gets the tick of the deadline that passed meanwhile (late), the ones
    # before it counted as missed, never a burst.
    ticks: list[tuple[int, int, int]] = []

    async def main() -> TimerFdTicker:
        loop = asyncio.get_running_loop()
        done = asyncio.Event()

        def cb(tick: Tick) -> None:
            ticks.append((tick.index, tick.missed, tick.lateness_ns))
            if len(ticks) == 3:
                time.sleep(0.0035)  # this cycle overruns by 2.5 periods of 1 ms
            if len(ticks) >= 6:
                done.set()

        ticker, _ = start_ticker(loop, 1000.0, cb)
        await asyncio.wait_for(done.wait(), timeout=10)
        ticker.stop()
        assert isinstance(ticker, TimerFdTicker)
        return ticker

    ticker = asyncio.run(main())
    index, missed, lateness = ticks[3]  # the tick right after the overrun
    assert index - ticks[2][0] == missed + 1 and missed >= 2
    assert lateness < 1_000_000  # run as soon as the overrun ended, within the period
    assert ticker.ratekeeper.missed >= 2
    assert [t[0] for t in ticks] == sorted({t[0] for t in ticks})
