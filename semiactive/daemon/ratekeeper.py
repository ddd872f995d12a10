"""A fixed-rate tick source with absolute deadlines, and the bookkeeping that reports its lag.

Why not ``asyncio.sleep``: on Python 3.11 the selector's timeout is rounded to whole
milliseconds, so a naive 1 kHz loop wakes late by ~0.6 ms median and ~1.4 ms p99 and drifts.
A Linux ``timerfd`` armed on ``CLOCK_MONOTONIC`` with ``TFD_TIMER_ABSTIME`` and a period wakes
the loop (``loop.add_reader``) at each absolute deadline ``start + k*period`` with the kernel's
hrtimer resolution, independent of the loop's own timeout rounding.

Missed deadlines are never replayed as a burst: the timerfd read returns how many periods
elapsed; the tick runs once for the newest deadline and the others are counted as missed
(like ros2_control's overrun handling). :class:`Ratekeeper` is the pure bookkeeping (rate,
deadline index, lateness histogram, missed count), usable with any tick source;
:class:`SyncClock` is the clock of the lockstep trigger (SYNC counter unwrapping).

``os.timerfd_create`` only exists from Python 3.13, so the syscalls are called through ctypes.
Where timerfd is unavailable (non-Linux), :class:`CallAtTicker` falls back to ``loop.call_at`` on
absolute deadlines (millisecond resolution) and says so.
"""

from __future__ import annotations

import asyncio
import ctypes
import ctypes.util
import errno
import os
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from semiactive.firmware_interface.frames import SYNC_CYCLE_MODULUS

CLOCK_MONOTONIC = 1
TFD_TIMER_ABSTIME = 1
TFD_NONBLOCK = os.O_NONBLOCK
TFD_CLOEXEC = getattr(os, "O_CLOEXEC", 0o2000000)


class _Timespec(ctypes.Structure):
    _fields_ = (("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long))


class _Itimerspec(ctypes.Structure):
    _fields_ = (("it_interval", _Timespec), ("it_value", _Timespec))


def _timespec(ns: int) -> _Timespec:
    return _Timespec(ns // 1_000_000_000, ns % 1_000_000_000)


_libc: ctypes.CDLL | None = None


def _load_libc() -> ctypes.CDLL:
    global _libc
    if _libc is None:
        lib = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        lib.timerfd_create.argtypes = (ctypes.c_int, ctypes.c_int)
        lib.timerfd_create.restype = ctypes.c_int
        lib.timerfd_settime.argtypes = (
            ctypes.c_int,
            ctypes.c_int,
            ctypes.POINTER(_Itimerspec),
            ctypes.POINTER(_Itimerspec),
        )
        lib.timerfd_settime.restype = ctypes.c_int
        _libc = lib
    return _libc


class TimerFdUnavailable(OSError):
    """This platform has no usable timerfd (not Linux, no libc symbol, or the call failed)."""


class TimerFd:
    """A periodic ``CLOCK_MONOTONIC`` timerfd with absolute deadlines (non-blocking fd)."""

    def __init__(self) -> None:
        try:
            lib = _load_libc()
            fd = lib.timerfd_create(CLOCK_MONOTONIC, TFD_NONBLOCK | TFD_CLOEXEC)
        except (OSError, AttributeError) as exc:
            raise TimerFdUnavailable(errno.ENOSYS, f"timerfd unavailable: {exc}") from None
        if fd < 0:
            err = ctypes.get_errno()
            raise TimerFdUnavailable(err, f"timerfd_create failed: {os.strerror(err)}")
        self._lib = lib
        self.fd: int = fd

    def fileno(self) -> int:
        return self.fd

    def arm(self, first_deadline_ns: int, period_ns: int) -> None:
        """Fire at ``first_deadline_ns`` (time.monotonic_ns clock) and every ``period_ns`` after."""
        spec = _Itimerspec(_timespec(period_ns), _timespec(first_deadline_ns))
        if self._lib.timerfd_settime(self.fd, TFD_TIMER_ABSTIME, ctypes.byref(spec), None) != 0:
            err = ctypes.get_errno()
            raise OSError(err, f"timerfd_settime failed: {os.strerror(err)}")

    def disarm(self) -> None:
        spec = _Itimerspec(_timespec(0), _timespec(0))
        self._lib.timerfd_settime(self.fd, 0, ctypes.byref(spec), None)

    def read_expirations(self) -> int:
        """Periods elapsed since the last read (0 if none: spurious wake-up)."""
        try:
            data = os.read(self.fd, 8)
        except BlockingIOError:
            return 0
        return int(struct.unpack("=Q", data)[0])

    def close(self) -> None:
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1


class LatenessHistogram:
    """Wake-up lateness in 1 us bins up to ``max_us``, an overflow count and the exact maximum."""

    def __init__(self, max_us: int = 20_000) -> None:
        self._bins = [0] * (max_us + 1)
        self._max_us = max_us
        self.count = 0
        self.max_ns = 0
        self.overflow = 0
        self._sum_ns = 0

    def add(self, lateness_ns: int) -> None:
        ns = max(lateness_ns, 0)
        us = ns // 1000
        if us > self._max_us:
            self.overflow += 1
        else:
            self._bins[us] += 1
        self.count += 1
        self._sum_ns += ns
        self.max_ns = max(self.max_ns, ns)

    def percentile_us(self, q: float) -> float:
        """Upper edge of the bin holding quantile ``q`` (0..100) [us]; overflow reports the max."""
        if self.count == 0:
            return 0.0
        rank = max(1, round(q / 100.0 * self.count + 0.5 - 1e-9))
        seen = 0
        for us, n in enumerate(self._bins):
            seen += n
            if seen >= rank:
                return float(us + 1)
        return self.max_ns / 1000.0

    def summary(self) -> dict[str, float]:
        """p50/p99/p99.9/max lateness [us] and the number of samples."""
        return {
            "samples": float(self.count),
            "mean_us": (self._sum_ns / self.count / 1000.0) if self.count else 0.0,
            "p50_us": self.percentile_us(50),
            "p99_us": self.percentile_us(99),
            "p99_9_us": self.percentile_us(99.9),
            "max_us": self.max_ns / 1000.0,
        }


@dataclass(frozen=True, slots=True)
class Tick:
    """One tick: its deadline index, deadline and how late it ran, and periods skipped before."""

    index: int
    deadline_ns: int
    lateness_ns: int
    missed: int


class Ratekeeper:
    """Keeps a fixed rate on absolute deadlines and reports lag (one instance per loop).

    Deadline ``k`` is ``start_ns + k*period_ns``. :meth:`on_expirations` advances by the number of
    periods the tick source says elapsed: the tick runs for the newest deadline only, the ones
    before it count as missed (never replayed).
    """

    def __init__(self, rate_hz: float, start_ns: int | None = None) -> None:
        if not rate_hz > 0:
            raise ValueError(f"rate must be > 0 Hz (got {rate_hz})")
        self.rate_hz = rate_hz
        self.period_ns = round(1e9 / rate_hz)
        self.start_ns = time.monotonic_ns() if start_ns is None else start_ns
        self.index = 0
        self.missed = 0
        self.ticks = 0
        self.histogram = LatenessHistogram()

    def deadline_ns(self, index: int) -> int:
        return self.start_ns + index * self.period_ns

    def on_expirations(self, expirations: int, now_ns: int) -> Tick | None:
        """Account ``expirations`` elapsed periods observed at ``now_ns``; None if zero."""
        if expirations <= 0:
            return None
        self.index += expirations
        skipped = expirations - 1
        self.missed += skipped
        self.ticks += 1
        deadline = self.deadline_ns(self.index)
        lateness = now_ns - deadline
        self.histogram.add(lateness)
        return Tick(self.index, deadline, lateness, skipped)

    def on_wakeup(self, now_ns: int) -> Tick | None:
        """For tick sources that cannot count: derive elapsed periods from the clock."""
        due = (now_ns - self.start_ns) // self.period_ns
        return self.on_expirations(int(due - self.index), now_ns)

    def next_deadline_ns(self) -> int:
        return self.deadline_ns(self.index + 1)

    def report(self) -> dict[str, float]:
        """Lateness summary plus tick and missed counts."""
        return {
            **self.histogram.summary(),
            "ticks": float(self.ticks),
            "missed": float(self.missed),
        }


class SyncClock:
    """The lockstep clock of ``trigger: sync``: the HIL node's SYNC cycle, which travels modulo
    ``modulus`` (256), unwrapped into a count of control periods; time is ``count * dt`` [s].

    A repeated SYNC still moves time forward by one period (the node re-sends after a timeout;
    standing still would make the daemon's time run backwards against the node's). The first
    SYNC sets the count to its cycle, so both sides start on the same period.
    """

    def __init__(self, dt: float, modulus: int = SYNC_CYCLE_MODULUS) -> None:
        self.dt = dt
        self.modulus = modulus
        self.cycle: int | None = None
        """The last SYNC cycle as received (0 .. modulus-1), None before the first."""
        self.periods = 0
        """Control periods since the node's cycle 0 (unwrapped)."""
        self.missed = 0
        """SYNC frames that never arrived: the cycle numbers skipped (a lower bound: modulo
        ``modulus``)."""

    def advance(self, cycle: int) -> None:
        """Account one SYNC frame carrying ``cycle``."""
        if self.cycle is not None:
            step = (cycle - self.cycle) % self.modulus
            self.periods += step or 1
            if step > 1:
                self.missed += step - 1
        else:
            self.periods = cycle
        self.cycle = cycle

    def now(self) -> float:
        """Lockstep time [s]."""
        return self.periods * self.dt


TickCallback = Callable[[Tick], None]


class Ticker(Protocol):
    """A started tick source calling back on the loop; ``kind`` names it for the log."""

    kind: str
    ratekeeper: Ratekeeper

    def stop(self) -> None: ...


class TimerFdTicker:
    """Ticks from a timerfd registered with ``loop.add_reader`` (no thread, no ms rounding)."""

    kind = "timerfd"

    def __init__(
        self, loop: asyncio.AbstractEventLoop, ratekeeper: Ratekeeper, callback: TickCallback
    ) -> None:
        self.ratekeeper = ratekeeper
        self._callback = callback
        self._loop = loop
        self._timer = TimerFd()
        self._timer.arm(ratekeeper.next_deadline_ns(), ratekeeper.period_ns)
        loop.add_reader(self._timer.fd, self._on_readable)

    def _on_readable(self) -> None:
        # The clock first and the timerfd read after the cycle: the read is a syscall that
        # releases the GIL (another thread may take it for a switch interval) and costs ~9 us
        # at the median on the development machine (bench/loop_timing.py --breakdown). The
        # periods elapsed come from the clock (deadlines are start + k*period on the same
        # CLOCK_MONOTONIC as the timer's), so the tick is the one the read would have given.
        tick = self.ratekeeper.on_wakeup(time.monotonic_ns())
        try:
            if tick is not None:
                self._callback(tick)
        finally:
            if self._timer.fd >= 0:  # the callback may have stopped the ticker
                self._timer.read_expirations()  # clear the fd (level-triggered epoll)
                # A deadline that passed during the cycle has just been read away: run its
                # tick now (late, the ones before it missed), as a read-first loop would.
                if self.ratekeeper.next_deadline_ns() <= time.monotonic_ns():
                    self._loop.call_soon(self._on_overrun)

    def _on_overrun(self) -> None:
        if self._timer.fd < 0:
            return
        tick = self.ratekeeper.on_wakeup(time.monotonic_ns())
        if tick is not None:
            self._callback(tick)

    def stop(self) -> None:
        if self._timer.fd >= 0:
            self._loop.remove_reader(self._timer.fd)
            self._timer.close()


class CallAtTicker:
    """Fallback without timerfd: ``loop.call_at`` on absolute deadlines (ms resolution on 3.11)."""

    kind = "call_at"

    def __init__(
        self, loop: asyncio.AbstractEventLoop, ratekeeper: Ratekeeper, callback: TickCallback
    ) -> None:
        self.ratekeeper = ratekeeper
        self._callback = callback
        self._loop = loop
        # loop.time() is time.monotonic() on the default loops; convert deadlines through it.
        self._offset = loop.time() - time.monotonic_ns() / 1e9
        self._handle: asyncio.TimerHandle | None = None
        self._schedule()

    def _schedule(self) -> None:
        when = self.ratekeeper.next_deadline_ns() / 1e9 + self._offset
        self._handle = self._loop.call_at(when, self._on_timer)

    def _on_timer(self) -> None:
        tick = self.ratekeeper.on_wakeup(time.monotonic_ns())
        self._schedule()
        if tick is not None:
            self._callback(tick)

    def stop(self) -> None:
        if self._handle is not None:
            self._handle.cancel()
            self._handle = None


def start_ticker(
    loop: asyncio.AbstractEventLoop,
    rate_hz: float,
    callback: TickCallback,
    *,
    prefer_timerfd: bool = True,
) -> tuple[Ticker, str]:
    """Start the best tick source available; returns it and a sentence for the log."""
    rk = Ratekeeper(rate_hz)
    if prefer_timerfd:
        try:
            return TimerFdTicker(loop, rk, callback), (
                f"tick source: timerfd CLOCK_MONOTONIC absolute deadlines at {rate_hz:g} Hz"
            )
        except OSError as exc:
            reason = str(exc)
    else:
        reason = "timerfd not requested"
    return CallAtTicker(loop, rk, callback), (
        f"tick source: loop.call_at fallback at {rate_hz:g} Hz ({reason}); "
        "wake-ups are rounded to milliseconds, expect ~1 ms lateness"
    )
