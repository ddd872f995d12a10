"""The campaign engine (semiactive.campaign) on this machine: Dask against a plain loop.

In one benchmark run, on the same RunSpecs (quarter car, a --duration s class C road at
15 m/s, constant currents 0.5-2.5 A, one seed per run):

  serial      --runs runs of ``execute(spec)`` in a loop in this process;
  cluster     the same runs through the engine (``stream_runs``) on a LocalCluster of
              --workers processes of one thread (started before the clock starts; its start-up
              time is printed apart), rows streamed to a Parquet store;
  resumed     a second store filled in two invocations: the first half of the runs, then all
              of them (the first half is skipped);
  overhead    --runs no-op tasks through the same engine and cluster: Dask scheduling,
              serialisation and the store per task, as worker time (wall x workers / runs),
              against the CPU time of one 10 s quarter-car run (target <= 5 %);
  large       --large runs (real RunSpecs and keys, a synthetic task that returns a row of
              the real size at once) through the engine and the streaming writer: the growth of
              the client's resident memory against the 200 MB budget of issue 12.

Throughput ratio = serial wall / cluster wall (target >= 1.7x on 2 workers), the best of
--repeats alternating rounds of each. Client memory is
the peak RSS of this process (which also hosts the LocalCluster's scheduler) during the run,
sampled every 20 ms, minus its RSS at the start of that run. Identical = every metric of every
run equal bit for bit between serial, cluster and resumed. The machine is shared: the load
average before and after is printed, since other users' work lowers the ratio.

    .venv/bin/python bench/campaign.py [--json] [--runs N] [--large N] [--workers N]
        [--duration S] [--repeats N] [--strict]

``--strict`` exits 1 when a target is missed (default: report only).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cloudpickle
import psutil

from semiactive.campaign import store
from semiactive.campaign.engine import Summary, open_client, stream_runs
from semiactive.campaign.task import execute
from semiactive.hil_sim.evaluate import RunSpec

# the synthetic tasks below travel to the workers by value (this script is __main__)
cloudpickle.register_pickle_by_value(sys.modules[__name__])

TARGETS = {"ratio": 1.7, "overhead_pct": 5.0, "large_client_mb": 200.0}
NON_METRIC = {"cpu_s"}

SCENARIO = """name: bench-{duration:g}s
speed: 15.0
duration: {duration}
road:
  segments:
    - {{kind: iso8608, class: C, duration: {duration}}}
"""


def _scenario(root: Path, duration: float) -> Path:
    p = root / f"bench-{duration:g}s.yaml"
    p.write_text(SCENARIO.format(duration=duration), encoding="utf-8")
    return p


def _specs(scenario: Path, n: int) -> list[RunSpec]:
    return [
        RunSpec(str(scenario), "quarter", "default", "constant_current", 0.5 + 0.01 * k, k)
        for k in range(n)
    ]


def _noop(spec: Any) -> Mapping[str, Any]:
    return {"accel_rms": 0.0}


def _synthetic(spec: Any) -> Mapping[str, Any]:
    # a row as wide as a rough-road evaluate() row (whole window + 2 segments), at once
    h = hashlib.sha256(spec.key().encode()).digest()
    base = {f"m{k}": h[k] / 255.0 for k in range(12)}
    return {
        **base,
        **{f"seg0_m{k}": v for k, v in base.items()},
        **{f"seg1_m{k}": v for k, v in base.items()},
    }


class RssPeak:
    """Peak resident memory of this process while the context is open [bytes]."""

    def __init__(self, period_s: float = 0.02) -> None:
        self.proc = psutil.Process()
        self.period_s = period_s
        self.start = 0
        self.peak = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.wait(self.period_s):
            self.peak = max(self.peak, self.proc.memory_info().rss)

    def __enter__(self) -> RssPeak:
        self.start = self.peak = self.proc.memory_info().rss
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()
        self.peak = max(self.peak, self.proc.memory_info().rss)

    @property
    def growth_mb(self) -> float:
        return (self.peak - self.start) / 1e6


def _worker_cpu() -> float:
    return time.process_time()


@dataclass
class Timed:
    summary: Summary
    wall_s: float
    rss: RssPeak
    client_cpu_s: float
    """this process: the engine's loop, the client and the LocalCluster's scheduler"""
    worker_cpu_s: float
    """all workers together"""


def _timed_stream(
    client: Any,
    specs: list[RunSpec] | Iterator[RunSpec],
    out: Path,
    task: Callable[[Any], Mapping[str, Any]] | None = None,
    total: int | None = None,
    chunk: int | None = None,
) -> Timed:
    n = total if total is not None else len(specs) if isinstance(specs, list) else None
    w0 = client.run(_worker_cpu)
    with RssPeak() as rss:
        t0 = time.perf_counter()
        c0 = time.process_time()
        summary = stream_runs(
            (("bench", "simulate", s) for s in specs),
            out,
            client=client,
            total=n,
            task=task,
            progress=False,
            chunk=chunk,
        )
        wall = time.perf_counter() - t0
        cpu = time.process_time() - c0
    w1 = client.run(_worker_cpu)
    return Timed(summary, wall, rss, cpu, sum(w1[w] - w0[w] for w in w0 if w in w1))


def _metrics_by_key(rows: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    return {r["key"]: {k: v for k, v in r.items() if k not in NON_METRIC} for r in rows}


def _same(a: dict[str, dict[str, Any]], b: dict[str, dict[str, Any]]) -> bool:
    if a.keys() != b.keys():
        return False
    for k, ra in a.items():
        rb = b[k]
        if {n for n, v in ra.items() if v is not None} != set(rb):
            return False
        for name, va in ra.items():
            vb = rb.get(name)
            if isinstance(va, float) and isinstance(vb, float):
                if not (va == vb or (math.isnan(va) and math.isnan(vb))):
                    return False
            elif va != vb:
                return False
    return True


def _stored(out: Path) -> dict[str, dict[str, Any]]:
    rows = store.read_table(out).to_pylist()
    # the store's union of columns: drop nulls (a column another row has)
    return _metrics_by_key([{k: v for k, v in r.items() if v is not None} for r in rows])


def run(args: argparse.Namespace) -> dict[str, Any]:
    tmp = Path(tempfile.mkdtemp(prefix="bench-campaign-"))
    scenario = _scenario(tmp, args.duration)
    specs = _specs(scenario, args.runs)
    load_before = os.getloadavg()

    # one 10 s quarter-car run: the reference of the overhead target
    ten = _specs(_scenario(tmp, 10.0), 3)
    execute(ten[0])  # imports and caches
    t10 = min(_cpu_of(lambda s=s: execute(s)) for s in ten)

    execute(specs[0])  # warm: the serial loop must not pay the imports the workers pay once

    def serial_loop() -> tuple[list[dict[str, Any]], float, float]:
        t0 = time.perf_counter()
        c0 = time.process_time()
        rows = [execute(s, None, "bench", "simulate") for s in specs]
        return rows, time.perf_counter() - t0, time.process_time() - c0

    t0 = time.perf_counter()
    with open_client(workers=args.workers) as client:
        startup = time.perf_counter() - t0
        client.run(lambda: execute(specs[0]))  # each worker imports the simulator once
        # serial and cluster alternately, the best of --repeats each: the machine is shared
        # and its load drifts; both see the same drift
        serial_runs, cluster_runs = [], []
        for k in range(args.repeats):
            serial_runs.append(serial_loop())
            cluster_runs.append(_timed_stream(client, specs, tmp / f"cluster{k}"))
        serial_rows, serial_wall, serial_cpu = min(serial_runs, key=lambda r: r[1])
        serial = _metrics_by_key(serial_rows)
        clus = min(cluster_runs, key=lambda t: t.wall_s)
        half = len(specs) // 2
        first = _timed_stream(client, specs[:half], tmp / "resumed").summary
        second = _timed_stream(client, specs, tmp / "resumed").summary
        noop = _timed_stream(client, _specs(scenario, args.runs), tmp / "noop", task=_noop)
        noop1 = _timed_stream(
            client, _specs(scenario, args.runs), tmp / "noop1", task=_noop, chunk=1
        )
        large_specs = (
            RunSpec(str(scenario), "quarter", "default", "constant_current", 1.0, k)
            for k in range(args.large)
        )
        large = _timed_stream(client, large_specs, tmp / "large", task=_synthetic, total=args.large)
        workers = len(client.nthreads())
    cluster = _stored(tmp / "cluster0")
    resumed = _stored(tmp / "resumed")

    def per_run_ms(t: Timed) -> float:
        # Dask's cost: all CPU of no-op runs (client, scheduler, workers), per run
        return 1e3 * (t.client_cpu_s + t.worker_cpu_s) / args.runs

    return {
        "runs": args.runs,
        "workers": workers,
        "scenario_s": args.duration,
        "run_cpu_ms": 1e3 * serial_cpu / args.runs,
        "serial_wall_s": serial_wall,
        "cluster_wall_s": clus.wall_s,
        "cluster_startup_s": startup,
        "ratio": serial_wall / clus.wall_s,
        "ratio_with_startup": serial_wall / (clus.wall_s + startup),
        "cluster_cpu_s": clus.client_cpu_s + clus.worker_cpu_s,
        "serial_cpu_s": serial_cpu,
        "cluster_client_mb": clus.rss.growth_mb,
        "ten_s_run_cpu_ms": 1e3 * t10,
        "overhead_ms": per_run_ms(noop),
        "overhead_pct": 100.0 * per_run_ms(noop) / (1e3 * t10),
        "overhead_wall_ms": 1e3 * noop.wall_s * workers / args.runs,
        "overhead_one_run_per_task_ms": per_run_ms(noop1),
        "overhead_one_run_per_task_pct": 100.0 * per_run_ms(noop1) / (1e3 * t10),
        "identical_serial_cluster": _same(serial, cluster),
        "identical_serial_resumed": _same(serial, resumed),
        "resumed_first_ran": first.ran,
        "resumed_second_skipped": second.skipped,
        "resumed_second_ran": second.ran,
        "large_runs": large.summary.ran,
        "large_wall_s": large.wall_s,
        "large_client_mb": large.rss.growth_mb,
        "large_parts": large.summary.parts_written,
        "large_store_mb": sum(p.stat().st_size for p in store.part_files(tmp / "large")) / 1e6,
        "loadavg_before": load_before[0],
        "loadavg_after": os.getloadavg()[0],
        "cpu_count": os.cpu_count(),
    }


def _cpu_of(fn: Callable[[], object]) -> float:
    t0 = time.process_time()
    fn()
    return time.process_time() - t0


def _checks(r: dict[str, Any]) -> dict[str, bool]:
    return {
        "ratio": r["ratio"] >= TARGETS["ratio"],
        "overhead_pct": r["overhead_pct"] <= TARGETS["overhead_pct"],
        "large_client_mb": r["large_client_mb"] <= TARGETS["large_client_mb"],
        "identical": r["identical_serial_cluster"] and r["identical_serial_resumed"],
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    ap.add_argument("--runs", type=int, default=200, help="short runs (default 200)")
    ap.add_argument("--large", type=int, default=10_000, help="runs of the large campaign")
    ap.add_argument("--workers", type=int, default=2, help="LocalCluster workers (default 2)")
    ap.add_argument("--duration", type=float, default=5.0, help="simulated time of a short run [s]")
    ap.add_argument(
        "--repeats", type=int, default=2, help="serial/cluster rounds, best of each (default 2)"
    )
    ap.add_argument("--strict", action="store_true", help="exit 1 when a target is missed")
    args = ap.parse_args(argv)
    r = run(args)
    checks = _checks(r)
    if args.json:
        print(json.dumps({"results": r, "targets": TARGETS, "met": checks}, indent=2))
    else:
        ok = {True: "ok", False: "MISSED"}
        print(
            f"{r['runs']} quarter-car runs of {r['scenario_s']:g} s "
            f"({r['run_cpu_ms']:.1f} ms CPU each), {r['workers']} workers, "
            f"load average {r['loadavg_before']:.1f} -> {r['loadavg_after']:.1f} "
            f"on {r['cpu_count']} cores"
        )
        t = TARGETS
        rows = [
            ("serial loop wall", f"{r['serial_wall_s']:.2f} s", f"{r['serial_cpu_s']:.2f} s CPU"),
            ("cluster wall", f"{r['cluster_wall_s']:.2f} s",
             f"{r['cluster_cpu_s']:.2f} s CPU; start-up {r['cluster_startup_s']:.1f} s apart"),
            ("throughput ratio", f"{r['ratio']:.2f}x", f">= {t['ratio']}x {ok[checks['ratio']]}"),
            ("  with start-up", f"{r['ratio_with_startup']:.2f}x", ""),
            ("Dask overhead per run", f"{r['overhead_ms']:.2f} ms",
             f"CPU of no-op runs (client+scheduler+workers); {r['overhead_wall_ms']:.2f} ms "
             "of worker wall time"),
            ("  of a 10 s run", f"{r['overhead_pct']:.2f} %",
             f"<= {t['overhead_pct']} % {ok[checks['overhead_pct']]} "
             f"(10 s run {r['ten_s_run_cpu_ms']:.0f} ms CPU)"),
            ("  one run per Dask task", f"{r['overhead_one_run_per_task_pct']:.2f} %",
             f"{r['overhead_one_run_per_task_ms']:.2f} ms (--chunk 1)"),
            ("client memory, cluster run", f"{r['cluster_client_mb']:.1f} MB", ""),
            ("identical serial/cluster/resumed",
             f"{r['identical_serial_cluster']}/{r['identical_serial_resumed']}",
             f"resumed: {r['resumed_first_ran']} then {r['resumed_second_ran']} ran, "
             f"{r['resumed_second_skipped']} skipped"),
            (f"large campaign ({r['large_runs']} runs)", f"{r['large_wall_s']:.1f} s",
             f"{r['large_parts']} parts, {r['large_store_mb']:.1f} MB on disk"),
            ("  client memory growth", f"{r['large_client_mb']:.1f} MB",
             f"<= {t['large_client_mb']:g} MB {ok[checks['large_client_mb']]}"),
        ]  # fmt: skip
        for name, value, note in rows:
            print(f"  {name:34s} {value:>12s}  {note}")
    return 1 if args.strict and not all(checks.values()) else 0


if __name__ == "__main__":
    sys.exit(main())
