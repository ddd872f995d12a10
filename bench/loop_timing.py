"""Lateness of the daemon's tick source at 1 kHz next to a naive asyncio.sleep loop.

Both loops do one real control cycle per tick (``VehicleController.step`` for four corners and
encoding the DAMPER_COMMAND frame) and are measured in the same run, one after the other:

* ``timerfd``: :func:`semiactive.daemon.ratekeeper.start_ticker` (CLOCK_MONOTONIC timerfd,
  absolute deadlines, read through ``loop.add_reader``), exactly what ``semiactive run`` uses;
* ``asyncio.sleep``: ``await asyncio.sleep(deadline - now)`` on the same absolute deadlines.

Lateness = wake-up time - deadline. Missed = deadlines skipped because a wake-up came more than
a period late (both loops skip forward, never replay). Targets: timerfd p99 at least 10x lower
than the naive loop's and <= 200 us.

By default the process gets the real-time set-up of ``config/sts.yaml`` (SCHED_FIFO 50 where
permitted, frozen GC), as ``semiactive run`` does; ``--no-realtime`` measures without it (on a
shared, loaded machine the other processes then dominate both loops).

    .venv/bin/python bench/loop_timing.py                      # 30 s per loop
    .venv/bin/python bench/loop_timing.py --seconds 5 --json
    .venv/bin/python bench/loop_timing.py --log                # with the MCAP writer thread
    .venv/bin/python bench/loop_timing.py --no-realtime        # SCHED_OTHER
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from semiactive.config import Config, load_config
from semiactive.control.pipeline import VehicleController
from semiactive.daemon.logwriter import RunLog
from semiactive.daemon.ratekeeper import Tick, start_ticker
from semiactive.daemon.realtime import configure_realtime
from semiactive.damper_file import damper_map_for
from semiactive.firmware_interface.amplifier import duties_for_currents
from semiactive.firmware_interface.codec import FrameEncoder, load_database
from semiactive.firmware_interface.frames import ControllerMode, DamperCommand

REPO = Path(__file__).resolve().parent.parent


def make_work(cfg: Config, runlog: RunLog | None) -> Callable[[int], None]:
    """One control cycle's real work: four-corner step, current -> duty, encode the command."""
    ctl = VehicleController(cfg, damper_map_for(cfg))
    enc = FrameEncoder(load_database())
    dt = ctl.dt

    def work(k: int) -> None:
        t = k * dt
        travel = [0.01 * math.sin(2 * math.pi * 2.0 * t + i) for i in range(4)]
        res = ctl.step(0.5 * math.sin(2 * math.pi * 1.3 * t), 0.01, -0.02, travel, t)
        cur = (res[0].current, res[1].current, res[2].current, res[3].current)
        msg = enc.encode(
            DamperCommand(duties_for_currents(cur, cfg.amplifier), True, ControllerMode.ACTIVE)
        )
        if runlog is not None:
            runlog.frame("tx", msg)
            runlog.cycle(
                {"cycle": k, "current": list(cur), "alpha": [r.alpha for r in res]}, time.time_ns()
            )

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
        **stats(lateness),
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
        help="also queue each cycle to the daemon's MCAP writer thread (temp dir)",
    )
    args = p.parse_args(argv)

    cfg = load_config(REPO / "config" / "sts.yaml")
    tmp = tempfile.TemporaryDirectory(prefix="loop-timing-")
    runlog = None
    if args.log:  # started first and then raised, exactly as `semiactive run` does
        runlog = RunLog(cfg.logging, {"bench": "loop_timing"}, directory=tmp.name, run_name="b")
        runlog.start()
    rt: dict[str, str] = {}
    if not args.no_realtime:
        rt_cfg = cfg.realtime.model_copy(update={"lock_memory": False})
        if args.fifo is not None:
            rt_cfg = rt_cfg.model_copy(update={"sched_fifo_priority": args.fifo})
        rt = configure_realtime(rt_cfg)
        if (
            runlog is not None
            and rt_cfg.sched_fifo_priority > 1
            and "SCHED_FIFO" in rt.get("sched_fifo", "")
        ):
            rt["log_writer"] = runlog.set_fifo_priority(rt_cfg.sched_fifo_priority - 1)
    work = make_work(cfg, runlog)
    if not args.json:
        print(
            f"{args.seconds:g} s per loop at {args.rate:g} Hz, one control cycle per tick"
            + (", MCAP writer on" if args.log else ""),
            file=sys.stderr,
        )
        for step, outcome in rt.items():
            print(f"  realtime {step}: {outcome}", file=sys.stderr)

    async def both() -> list[dict[str, Any]]:
        out = [await run_timerfd(args.rate, args.seconds, work)]
        if not args.json:
            print(f"  {out[0]['source']} done", file=sys.stderr)
        out.append(await run_naive(args.rate, args.seconds, work))
        return out

    results = asyncio.run(both())
    if runlog is not None:
        runlog.close()
    tmp.cleanup()
    tick, naive = results
    ratio = naive["p99_us"] / tick["p99_us"] if tick["p99_us"] > 0 else math.inf
    summary = {
        "rate_hz": args.rate,
        "seconds": args.seconds,
        "realtime": rt,
        "mcap_writer": args.log,
        "loops": results,
        "p99_ratio_naive_over_tick": ratio,
        "target_ratio_10x": ratio >= 10.0,
        "target_p99_200us": tick["p99_us"] <= 200.0,
    }
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    print(
        f"{'loop':<15}{'ticks':>8}{'missed':>8}{'p50 us':>10}{'p99 us':>10}"
        f"{'p99.9 us':>10}{'max us':>10}"
    )
    for r in results:
        print(
            f"{r['source']:<15}{r['ticks']:>8}{r['missed']:>8}{r['p50_us']:>10.1f}"
            f"{r['p99_us']:>10.1f}{r['p99_9_us']:>10.1f}{r['max_us']:>10.1f}"
        )
    print(
        f"p99 naive / tick source = {ratio:.1f}x (target >= 10x: "
        f"{'met' if summary['target_ratio_10x'] else 'NOT met'}); tick source p99 "
        f"{tick['p99_us']:.0f} us (target <= 200 us: "
        f"{'met' if summary['target_p99_200us'] else 'NOT met'})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
