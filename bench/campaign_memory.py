"""Peak memory and time of a real campaign of --runs simulation runs (issue 21: <= 2 GB).

Passive fronts as the road suite runs them: per seed and vehicle (quarter, full) the 43
constant currents (0-4.2 A) and 15 linear dampings (500-8000 N s/m) of the front, skyhook and
skyhook_add (batched: one batch key per seed and vehicle) and one ``adaptive`` run (not in the
batched simulator: alone, through the reference), on a --duration s road (class C then a
bump, 15 m/s), until --runs runs; streamed through the engine (``stream_runs``) on a
LocalCluster of --workers processes into a Parquet store. Memory = the peak of the summed
resident set of this process (client and scheduler) and all its child processes (the workers
and their nanny), sampled every 50 ms with psutil; time = wall, and the CPU of the workers.

    .venv/bin/python bench/campaign_memory.py [--runs 10000] [--duration 2] [--workers 2]
        [--json]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import psutil

from semiactive.campaign.engine import open_client, stream_runs
from semiactive.hil_sim.evaluate import RunSpec

TARGET_GB = 2.0

ROAD = """
name: memory-road
speed: 15.0
duration: {duration}
road:
  segments:
    - {{kind: iso8608, class: C, length: {random_m}}}
    - {{kind: bump, height: 0.05, bump_length: 1.5, at: 1.0, length: 20.0}}
metrics: {{start: 0.2}}
"""


def _specs(scenario: str, runs: int) -> Iterator[tuple[str, str, RunSpec]]:
    currents = [round(0.1 * k, 10) for k in range(43)]
    dampings = [500.0 + k * 7500.0 / 14 for k in range(15)]
    n = 0
    seed = 0
    while True:
        seed += 1
        for vehicle in ("quarter", "full"):
            common: dict[str, Any] = dict(
                scenario=scenario, vehicle=vehicle, damper="default", seed=seed
            )
            batch = [RunSpec(**common, controller="constant_current", setting=i) for i in currents]
            batch += [RunSpec(**common, controller="linear", setting=c) for c in dampings]
            batch += [
                RunSpec(**common, controller=k, setting=None) for k in ("skyhook", "skyhook_add")
            ]
            batch += [RunSpec(**common, controller="adaptive", setting=None)]
            for spec in batch:
                if n >= runs:
                    return
                n += 1
                yield "memory", "front", spec


class TreeRss:
    """Peak summed RSS [bytes] of this process and its descendants, sampled in a thread."""

    def __init__(self, period_s: float = 0.05) -> None:
        self.period_s = period_s
        self.peak = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _sample(self) -> int:
        me = psutil.Process()
        total = me.memory_info().rss
        for child in me.children(recursive=True):
            with contextlib.suppress(psutil.Error):  # a worker that just ended
                total += child.memory_info().rss
        return total

    def _run(self) -> None:
        while not self._stop.is_set():
            self.peak = max(self.peak, self._sample())
            time.sleep(self.period_s)

    def __enter__(self) -> TreeRss:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=10_000)
    ap.add_argument("--duration", type=float, default=2.0, help="simulated s per run")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="campaign-memory-") as tmp:
        road = Path(tmp) / "road.yaml"
        road.write_text(
            ROAD.format(duration=args.duration, random_m=max(1.0, 15.0 * args.duration - 8.0)),
            encoding="utf-8",
        )
        with TreeRss() as rss, open_client(workers=args.workers) as client:
            t0 = time.perf_counter()
            summary = stream_runs(
                _specs(str(road), args.runs),
                Path(tmp) / "out",
                client=client,
                total=args.runs,
                progress=False,
            )
            wall = time.perf_counter() - t0
    result = {
        "runs": summary.ran,
        "ok": summary.ok,
        "failed": summary.failed,
        "simulated_s_per_run": args.duration,
        "workers": args.workers,
        "wall_s": wall,
        "worker_cpu_s": summary.cpu_s,
        "peak_rss_gb": rss.peak / 1e9,
        "target_gb": TARGET_GB,
        "errors": summary.errors,
    }
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(
            f"{summary.ran} runs ({summary.ok} ok, {summary.failed} failed) of "
            f"{args.duration:g} s on {args.workers} workers: {wall:.1f} s wall, "
            f"{summary.cpu_s:.1f} s worker CPU; peak RSS (client + scheduler + workers) "
            f"{rss.peak / 1e9:.2f} GB (target <= {TARGET_GB:g} GB)"
        )
    return 0 if summary.failed == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
