"""Lateness of the daemon's tick source at 1 kHz against the OS floor and a naive asyncio loop.

The Python loops do one real control cycle per tick (``VehicleController.step`` for four
corners and encoding the DAMPER_COMMAND frame); everything is measured in the same run, one
after the other, at the same priority and rate:

* ``cyclictest`` (Debian package rt-tests, when installed): the OS floor, a C thread in
  ``clock_nanosleep`` on absolute deadlines at the same SCHED_FIFO priority (or SCHED_OTHER)
  and interval; ``--no-cyclictest`` skips it;
* ``timerfd``: :func:`semiactive.daemon.ratekeeper.start_ticker` (CLOCK_MONOTONIC timerfd,
  absolute deadlines, read through ``loop.add_reader``), exactly what ``semiactive run`` uses;
* ``asyncio.sleep``: ``await asyncio.sleep(deadline - now)`` on the same absolute deadlines.

Lateness = wake-up time - deadline. Missed = deadlines skipped because a wake-up came more than
a period late (both loops skip forward, never replay). Targets: timerfd p99 at least 10x lower
than the naive loop's and <= 200 us; against the floor, timerfd p99 <= 1.5x cyclictest's.

``--log`` queues, every cycle, what the daemon logs (a full cycle record, the command frame,
three received frames) to its MCAP writer thread (:class:`~semiactive.daemon.logwriter.RunLog`,
which encodes them off the cycle), and runs the timerfd loop in alternating segments with
logging on and off, so both see the same load: target (issue 15) the p99 lateness with logging
on within 10 % of logging off.

``--breakdown`` adds an instrumented timerfd loop that splits the lateness into the wake-up
(until the loop's ``epoll_wait`` returns), the asyncio dispatch (until the reader callback
runs) and the timerfd ``read``, once reading the fd first (the old order) and once reading the
clock first (the daemon's order since issue 13).

By default the process gets the real-time set-up of ``config/sts.yaml`` (SCHED_FIFO 50 where
permitted, frozen GC), as ``semiactive run`` does; ``--no-realtime`` measures without it (on a
shared, loaded machine the other processes then dominate both loops).

    .venv/bin/python bench/loop_timing.py                      # 30 s per loop
    .venv/bin/python bench/loop_timing.py --seconds 5 --json
    .venv/bin/python bench/loop_timing.py --log                # logging on vs off
    .venv/bin/python bench/loop_timing.py --no-realtime        # SCHED_OTHER
    .venv/bin/python bench/loop_timing.py --breakdown          # where the time goes
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from semiactive.config import Config, load_config
from semiactive.control.pipeline import VehicleController
from semiactive.daemon.frames_io import corner_outputs
from semiactive.daemon.logwriter import RunLog
from semiactive.daemon.ratekeeper import Ratekeeper, Tick, TimerFd, start_ticker
from semiactive.daemon.realtime import configure_realtime
from semiactive.damper_file import damper_map_for
from semiactive.firmware_interface.amplifier import duties_for_currents
from semiactive.firmware_interface.codec import FrameEncoder, load_database
from semiactive.firmware_interface.frames import ControllerMode, DamperCommand
from semiactive.recording import CycleRecord

REPO = Path(__file__).resolve().parent.parent


def make_work(cfg: Config, runlog: RunLog | None) -> Callable[[int], None]:
    """One control cycle's real work: four-corner step, current -> duty, encode the command;
    with ``runlog``, queue what the daemon queues per cycle: the cycle record (a full
    :class:`~semiactive.recording.CycleRecord`), the sent command and the received frames
    (three per cycle here, about the HIL rough-road rate)."""
    ctl = VehicleController(cfg, damper_map_for(cfg))
    enc = FrameEncoder(load_database())
    dt = ctl.dt

    def work(k: int) -> None:
        start = time.perf_counter_ns()
        t = k * dt
        travel = [0.01 * math.sin(2 * math.pi * 2.0 * t + i) for i in range(4)]
        heave = 0.5 * math.sin(2 * math.pi * 1.3 * t)
        res = ctl.step(heave, 0.01, -0.02, travel, t)
        cur = (res[0].current, res[1].current, res[2].current, res[3].current)
        duty = duties_for_currents(cur, cfg.amplifier)
        msg = enc.encode(DamperCommand(duty, True, ControllerMode.ACTIVE))
        if runlog is not None:
            now = time.time_ns()
            for _ in range(3):
                runlog.frame("rx", msg, now)
            runlog.frame("tx", msg, now)
            record = CycleRecord(
                cycle=k,
                t=t,
                mode="ACTIVE",
                failsafe=(False, False, False, False),
                heave_accel=heave,
                roll_rate=0.01,
                pitch_rate=-0.02,
                travel_in=(travel[0], travel[1], travel[2], travel[3]),
                current=cur,
                duty=(duty[0], duty[1], duty[2], duty[3]),
                sent=True,
                lateness_us=None,
                missed=0,
                sync_cycle=None,
                exec_us=(time.perf_counter_ns() - start) / 1e3,
                outputs=corner_outputs(res),
            )
            runlog.cycle(record, now)

    return work


async def run_timerfd(rate: float, seconds: float, work: Callable[[int], None]) -> dict[str, Any]:
    loop = asyncio.get_running_loop()
    lateness: list[int] = []
    done = asyncio.Event()
    n_ticks = int(seconds * rate)

    def on_tick(tick: Tick) -> None:
        lateness.append(tick.lateness_ns)
        work(tick.index)
        if len(lateness) >= n_ticks or tick.index >= n_ticks:
            done.set()

    ticker, text = start_ticker(loop, rate, on_tick)
    await done.wait()
    ticker.stop()
    return {
        "source": ticker.kind,
        "note": text,
        "missed": ticker.ratekeeper.missed,
        "samples": lateness,
    }


async def run_naive(rate: float, seconds: float, work: Callable[[int], None]) -> dict[str, Any]:
    period = round(1e9 / rate)
    n_ticks = int(seconds * rate)
    lateness: list[int] = []
    missed = 0
    start = time.monotonic_ns()
    k = 0
    while k < n_ticks:
        k += 1
        deadline = start + k * period
        await asyncio.sleep(max(0.0, (deadline - time.monotonic_ns()) / 1e9))
        now = time.monotonic_ns()
        behind = (now - deadline) // period
        if behind > 0:  # same policy as the ratekeeper: skip forward, count, never replay
            missed += behind
            k += behind
            deadline += behind * period
        lateness.append(now - deadline)
        work(k)
    return {"source": "asyncio.sleep", "note": "naive loop", "missed": missed, **stats(lateness)}


class Histogram:
    """cyclictest's 1 us latency histogram, summed over the segments of a run."""

    def __init__(self) -> None:
        self.counts: list[int] = []
        self.overflow = 0
        self.max_us = 0.0
        self.note = ""

    def add(self, counts: list[int], overflow: int, max_us: float) -> None:
        if len(counts) > len(self.counts):
            self.counts += [0] * (len(counts) - len(self.counts))
        for k, n in enumerate(counts):
            self.counts[k] += n
        self.overflow += overflow
        self.max_us = max(self.max_us, max_us)


def run_cyclictest(
    exe: str, rate: float, seconds: float, priority: int, cpus: list[int], into: Histogram
) -> str | None:
    """The OS floor: one cyclictest thread at ``priority`` (0 = SCHED_OTHER) and the same
    interval for ``seconds``, its histogram added to ``into``; an error text if it failed."""
    interval_us = round(1e6 / rate)
    loops = int(seconds * rate)
    with tempfile.NamedTemporaryFile(prefix="cyclictest-", suffix=".hist") as hist:
        cmd = [
            exe,
            "--quiet",
            "--threads=1",
            f"--interval={interval_us}",
            f"--loops={loops}",
            f"--histogram={max(1000, 20 * interval_us)}",
            f"--histfile={hist.name}",
        ]
        cmd += [f"--policy={'fifo' if priority > 0 else 'other'}", f"--priority={priority}"]
        if cpus:
            cmd.append(f"--affinity={','.join(map(str, cpus))}")
        res = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if res.returncode != 0:
            return (res.stderr or res.stdout).strip()[-300:] or f"exit {res.returncode}"
        counts: list[int] = []
        overflow = 0
        max_us = 0.0
        for line in Path(hist.name).read_text().splitlines():
            if line.startswith("# Histogram Overflows:"):
                overflow = int(line.split(":")[1].split()[0])
            elif line.startswith("# Max Latencies:"):
                max_us = float(line.split(":")[1].split()[0])
            elif line and not line.startswith("#"):
                counts.append(int(line.split()[1]))
    into.add(counts, overflow, max_us)
    into.note = " ".join(c for c in cmd[1:] if not c.startswith(("--histfile", "--loops")))
    return None


def hist_stats(counts: list[int], overflow: int, max_us: float) -> dict[str, Any]:
    """p50/p99/p99.9 of a 1 us histogram (bin k = k..k+1 us; its middle is reported)."""
    total = sum(counts) + overflow

    def q(frac: float) -> float:
        rank = frac * total
        seen = 0
        for k, n in enumerate(counts):
            seen += n
            if seen >= rank:
                return k + 0.5
        return max_us

    return {
        "ticks": total,
        "p50_us": q(0.50),
        "p99_us": q(0.99),
        "p99_9_us": q(0.999),
        "max_us": max_us,
    }


async def run_breakdown(
    rate: float, seconds: float, work: Callable[[int], None], clock_first: bool
) -> dict[str, Any]:
    """A timerfd loop with timestamps at the selector's return, the callback's entry and after
    the fd read: where the lateness of a tick goes."""
    loop = asyncio.get_running_loop()
    selector = loop._selector  # type: ignore[attr-defined]  # instrumented for this run only
    real_select = selector.select
    woke = [0]

    def select(timeout: float | None = None) -> Any:
        ready = real_select(timeout)
        woke[0] = time.monotonic_ns()
        return ready

    selector.select = select
    rk = Ratekeeper(rate)
    timer = TimerFd()
    timer.arm(rk.next_deadline_ns(), rk.period_ns)
    rows: list[tuple[int, int, int, int]] = []
    done = asyncio.Event()
    n_ticks = int(seconds * rate)

    def on_readable() -> None:
        entered = time.monotonic_ns()
        if clock_first:
            tick, read = rk.on_wakeup(entered), entered
        else:
            n = timer.read_expirations()
            read = time.monotonic_ns()
            tick = rk.on_expirations(n, read)
        if tick is not None:
            rows.append((tick.deadline_ns, woke[0], entered, read))
            work(tick.index)
        if clock_first:
            timer.read_expirations()
        if len(rows) >= n_ticks:
            done.set()

    loop.add_reader(timer.fd, on_readable)
    try:
        await done.wait()
    finally:
        loop.remove_reader(timer.fd)
        timer.close()
        selector.select = real_select
    a = np.asarray(rows, dtype=np.int64)
    parts = {
        "wake": a[:, 1] - a[:, 0],
        "dispatch": a[:, 2] - a[:, 1],
        "read": a[:, 3] - a[:, 2],
        "total": a[:, 3] - a[:, 0],
    }
    return {
        "order": "clock first, read after the cycle" if clock_first else "read first",
        **{
            name: {
                f"p{q:g}_us".replace(".", "_"): float(np.percentile(v, q)) / 1e3
                for q in (50, 99, 99.9)
            }
            for name, v in parts.items()
        },
    }


def merge(parts: list[dict[str, Any]]) -> dict[str, Any]:
    """One loop's figures from its segments (lateness samples concatenated)."""
    samples = [x for p in parts for x in p.pop("samples")]
    first = parts[0]
    return {
        "source": first["source"],
        "note": first["note"],
        "missed": sum(p["missed"] for p in parts),
        **stats(samples),
    }


def stats(lateness_ns: list[int]) -> dict[str, Any]:
    a = np.asarray(lateness_ns, dtype=float) / 1000.0
    return {
        "ticks": int(a.size),
        "p50_us": float(np.percentile(a, 50)),
        "p99_us": float(np.percentile(a, 99)),
        "p99_9_us": float(np.percentile(a, 99.9)),
        "max_us": float(a.max()),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seconds", type=float, default=30.0, help="seconds per loop (default 30)")
    p.add_argument("--rate", type=float, default=1000.0, help="tick rate [Hz] (default 1000)")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.add_argument(
        "--fifo",
        type=int,
        default=None,
        metavar="PRIO",
        help="SCHED_FIFO priority (default: realtime.sched_fifo_priority of config/sts.yaml; "
        "0 = normal scheduling)",
    )
    p.add_argument(
        "--no-realtime",
        action="store_true",
        help="no real-time set-up at all (SCHED_OTHER, GC untouched)",
    )
    p.add_argument(
        "--log",
        action="store_true",
        help="also queue each cycle's records to the daemon's MCAP writer thread (temp dir) "
        "and compare the tick lateness with logging on and off",
    )
    p.add_argument(
        "--no-cyclictest", action="store_true", help="do not measure the OS floor (cyclictest)"
    )
    p.add_argument(
        "--segments",
        type=int,
        default=6,
        metavar="N",
        help="cyclictest and the tick source alternate in N segments of SECONDS/N (default 6)",
    )
    p.add_argument(
        "--breakdown",
        action="store_true",
        help="also split the timerfd lateness into wake-up, dispatch and read (two more loops)",
    )
    args = p.parse_args(argv)

    cfg = load_config(REPO / "config" / "sts.yaml")
    tmp = tempfile.TemporaryDirectory(prefix="loop-timing-")
    runlog = None
    if args.log:  # started first and then raised, exactly as `semiactive run` does
        runlog = RunLog(cfg.logging, {"bench": "loop_timing"}, directory=tmp.name, run_name="b")
        runlog.start()
    rt: dict[str, str] = {}
    priority = 0
    cpus: list[int] = []
    if not args.no_realtime:
        rt_cfg = cfg.realtime.model_copy(update={"lock_memory": False})
        if args.fifo is not None:
            rt_cfg = rt_cfg.model_copy(update={"sched_fifo_priority": args.fifo})
        rt = configure_realtime(rt_cfg)
        if "SCHED_FIFO" in rt.get("sched_fifo", ""):
            priority = rt_cfg.sched_fifo_priority
        if "pinned" in rt.get("cpu_affinity", ""):
            cpus = list(rt_cfg.cpu_affinity)
        if (
            runlog is not None
            and rt_cfg.sched_fifo_priority > 1
            and "SCHED_FIFO" in rt.get("sched_fifo", "")
        ):
            rt["log_writer"] = runlog.set_fifo_priority(rt_cfg.sched_fifo_priority - 1)
    work = make_work(cfg, runlog)
    work_off = make_work(cfg, None)
    if not args.json:
        print(
            f"{args.seconds:g} s per loop at {args.rate:g} Hz, one control cycle per tick"
            + (", MCAP writer on" if args.log else ""),
            file=sys.stderr,
        )
        for step, outcome in rt.items():
            print(f"  realtime {step}: {outcome}", file=sys.stderr)

    def say(text: str) -> None:
        if not args.json:
            print(f"  {text}", file=sys.stderr, flush=True)

    exe = None if args.no_cyclictest else shutil.which("cyclictest")
    if exe is None and not args.no_cyclictest:
        say("cyclictest not found (Debian: apt-get install rt-tests): no OS floor")
    floor: dict[str, Any] | None = None
    segments = args.segments if exe is not None or runlog is not None else 1
    seg_seconds = args.seconds / segments

    off: dict[str, Any] | None = None

    async def loops() -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
        nonlocal floor, off
        # cyclictest and the tick source alternate in segments, so both see the same load
        # (on a shared machine it drifts over a minute) at the same priority and rate
        hist = Histogram()
        error: str | None = None
        parts: list[dict[str, Any]] = []
        off_parts: list[dict[str, Any]] = []
        for _ in range(segments):
            if exe is not None and error is None:
                error = run_cyclictest(exe, args.rate, seg_seconds, priority, cpus, hist)
            parts.append(await run_timerfd(args.rate, seg_seconds, work))
            if runlog is not None:  # logging off in the segment after: the same load
                off_parts.append(await run_timerfd(args.rate, seg_seconds, work_off))
        tick = merge(parts)
        if off_parts:
            off = merge(off_parts)
            off["source"] = f"{off['source']} (log off)"
            say("timerfd with logging off done")
        if exe is not None:
            floor = (
                {"source": "cyclictest", "error": error}
                if error is not None
                else {
                    "source": "cyclictest",
                    "note": hist.note,
                    "missed": 0,
                    **hist_stats(hist.counts, hist.overflow, hist.max_us),
                }
            )
            say(f"cyclictest and {tick['source']} done ({segments} segments each)")
        else:
            say(f"{tick['source']} done")
        out = [tick]
        out.append(await run_naive(args.rate, args.seconds, work))
        say("asyncio.sleep done")
        parts = []
        if args.breakdown:
            for clock_first in (False, True):
                parts.append(await run_breakdown(args.rate, args.seconds, work, clock_first))
                say(f"breakdown ({parts[-1]['order']}) done")
        return out, parts

    results, breakdown = asyncio.run(loops())
    if runlog is not None:
        runlog.close()
    tmp.cleanup()
    tick, naive = results
    ratio = naive["p99_us"] / tick["p99_us"] if tick["p99_us"] > 0 else math.inf
    summary: dict[str, Any] = {
        "rate_hz": args.rate,
        "seconds": args.seconds,
        "realtime": rt,
        "priority": priority,
        "mcap_writer": args.log,
        "loops": results,
        "p99_ratio_naive_over_tick": ratio,
        "target_ratio_10x": ratio >= 10.0,
        "target_p99_200us": tick["p99_us"] <= 200.0,
    }
    if floor is not None and "error" not in floor:
        over = {
            q: tick[f"{q}_us"] / floor[f"{q}_us"] if floor[f"{q}_us"] > 0 else math.inf
            for q in ("p50", "p99", "p99_9")
        }
        summary["floor"] = floor
        summary["ratio_tick_over_floor"] = over
        summary["target_p99_1_5x_floor"] = over["p99"] <= 1.5
    elif floor is not None:
        summary["floor"] = floor
    if breakdown:
        summary["breakdown"] = breakdown
    if off is not None and runlog is not None:
        on_off = {
            q: tick[f"{q}_us"] / off[f"{q}_us"] if off[f"{q}_us"] > 0 else math.inf
            for q in ("p50", "p99", "p99_9")
        }
        summary["log_off"] = off
        summary["log"] = runlog.stats()
        summary["ratio_log_on_over_off"] = on_off
        summary["target_log_within_10pct"] = on_off["p99"] <= 1.10
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    print(
        f"{'loop':<19}{'ticks':>8}{'missed':>8}{'p50 us':>10}{'p99 us':>10}"
        f"{'p99.9 us':>10}{'max us':>10}"
    )
    rows = (
        ([floor] if floor is not None and "error" not in floor else [])
        + results[:1]
        + ([off] if off is not None else [])
        + results[1:]
    )
    for r in rows:
        print(
            f"{r['source']:<19}{r['ticks']:>8}{r['missed']:>8}{r['p50_us']:>10.1f}"
            f"{r['p99_us']:>10.1f}{r['p99_9_us']:>10.1f}{r['max_us']:>10.1f}"
        )
    print(
        f"p99 naive / tick source = {ratio:.1f}x (target >= 10x: "
        f"{'met' if summary['target_ratio_10x'] else 'NOT met'}); tick source p99 "
        f"{tick['p99_us']:.0f} us (target <= 200 us: "
        f"{'met' if summary['target_p99_200us'] else 'NOT met'})"
    )
    if "ratio_tick_over_floor" in summary:
        over = summary["ratio_tick_over_floor"]
        print(
            f"tick source / cyclictest (priority {priority}): p50 {over['p50']:.2f}x, "
            f"p99 {over['p99']:.2f}x, p99.9 {over['p99_9']:.2f}x (target p99 <= 1.5x: "
            f"{'met' if summary['target_p99_1_5x_floor'] else 'NOT met'})"
        )
    elif floor is not None:
        print(f"cyclictest failed: {floor['error']}")
    if "ratio_log_on_over_off" in summary:
        lo = summary["ratio_log_on_over_off"]
        st = summary["log"]
        print(
            f"tick lateness, logging on / off (alternating segments): p50 {lo['p50']:.2f}x, "
            f"p99 {lo['p99']:.2f}x, p99.9 {lo['p99_9']:.2f}x (target p99 within 10 %: "
            f"{'met' if summary['target_log_within_10pct'] else 'NOT met'}); log: "
            f"{st['written']} records written, {st['dropped']} dropped"
        )
    for part in breakdown:
        print(f"breakdown, {part['order']}:")
        for name in ("wake", "dispatch", "read", "total"):
            v = part[name]
            print(
                f"  {name:<10}p50 {v['p50_us']:7.1f}  p99 {v['p99_us']:7.1f}  "
                f"p99.9 {v['p99_9_us']:7.1f} us"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
