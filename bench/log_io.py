"""The log's cost, format 1 (JSON) against format 2 (Protobuf), on the same recorded records.

The records are what the daemon queued to its log (frames, cycle records, events) in one
in-process HIL lockstep run (rough road, adaptive controller, full rate), captured from its
:class:`~semiactive.daemon.logwriter.RunLog`. Each format then gets, in this run:

* **size**: the whole run written by :class:`~semiactive.recording.McapRecorder` (format 1 as
  main wrote it, format 2 as the daemon now writes it), bytes per second of driving (log times
  mapped onto the simulated time, so chunks span what they would in a real drive);
* **encode**: CPU per cycle record from the :class:`~semiactive.recording.CycleRecord` to the
  bytes handed to the MCAP writer (format 1: ``as_json()`` + ``json.dumps``, what main did;
  format 2: :func:`~semiactive.recording.schemas.encode_cycle`), best of ``--repeat`` passes;
  per frame likewise (for information);
* **write**: CPU of writing the whole log (encoding, MCAP records, zstd), per second of driving;
* **read**: records per second through :func:`~semiactive.recording.read_frames` and
  :func:`~semiactive.recording.read_cycles`; for format 1 also with main's reader (``mcap``'s
  ``StreamReader`` + ``json.loads``, copied here), the figure issue 15 measured.

Targets (issue 15): size per second >= 2.5x smaller, encode per cycle >= 3x lower, read >= 5x
faster (format 2 with today's reader against format 1 with main's). CPU figures are
``time.process_time`` (this process only) on a shared machine: the ratios matter.

    .venv/bin/python bench/log_io.py                 # 10 s of driving
    .venv/bin/python bench/log_io.py --seconds 5 --json
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from semiactive.config import builtin_config_path, load_config
from semiactive.daemon.logwriter import RunLog
from semiactive.hil.inprocess import run_virtual
from semiactive.hil_sim.scenario import load_scenario
from semiactive.recording import (
    CycleRecord,
    McapRecorder,
    RecordedFrame,
    inspect,
    read_cycles,
    read_frames,
)
from semiactive.recording.schemas import encode_cycle

TARGETS = {"size": 2.5, "encode": 3.0, "read": 5.0}


def capture_hil_run(seconds: float, scenario_name: str) -> tuple[list[tuple[Any, ...]], float]:
    """The items the daemon queued to its RunLog in a lockstep HIL run, and the run's
    simulated duration [s]."""
    captured: list[tuple[Any, ...]] = []
    put = RunLog._put

    def spy(self: RunLog, item: tuple[Any, ...]) -> None:
        captured.append(item)
        put(self, item)

    cfg = load_config(builtin_config_path())
    scenario = load_scenario(scenario_name).model_copy(update={"duration": seconds})
    RunLog._put = spy  # type: ignore[method-assign]
    try:
        with tempfile.TemporaryDirectory() as d:
            run_virtual(cfg, scenario, "adaptive", Path(d), lockstep=True)
    finally:
        RunLog._put = put  # type: ignore[method-assign]
    return captured, float(scenario.total_duration)


def _log_time(item: tuple[Any, ...]) -> int:
    return int(item[3]) if item[0] in ("frame", "event") else int(item[2])


def onto_driving_time(items: list[tuple[Any, ...]], seconds: float) -> list[tuple[Any, ...]]:
    """The items with their log times mapped linearly onto ``seconds`` of driving."""
    times = [_log_time(i) for i in items]
    w0, w1 = min(times), max(times)
    scale = seconds * 1e9 / max(1, w1 - w0)
    out = []
    for item, t in zip(items, times, strict=True):
        new = w0 + round((t - w0) * scale)
        if item[0] in ("frame", "event"):
            out.append((*item[:3], new, *item[4:]))
        else:
            out.append((*item[:2], new, *item[3:]))
    return out


def write_log(
    path: Path, items: list[tuple[Any, ...]], encoding: str, *, message_index: bool = True
) -> float:
    """Write the items as the daemon's writer thread does; returns the CPU time [s].
    ``message_index=False``: format 2 without message indexes (as before issue 22)."""
    t0 = time.process_time()
    rec = McapRecorder(
        path,
        {"source": "bench/log_io.py"},
        encoding=encoding,  # type: ignore[arg-type]
        message_index=message_index,
    )
    for item in items:
        kind = item[0]
        if kind == "frame":
            rec.message(item[1], item[2], item[3])
        elif kind == "cycle":
            rec.cycle(item[1], item[2])
        elif kind == "status":
            rec.status(item[1], item[2])
        else:
            rec.event(item[1], item[2], item[3], **item[4])
    rec.close()
    return time.process_time() - t0


def _best_of(repeat: int, fn: Callable[[], object]) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.process_time()
        fn()
        best = min(best, time.process_time() - t0)
    return best


def encode_costs(cycles: list[CycleRecord], frames: list[Any], repeat: int) -> dict[str, Any]:
    """CPU per cycle record and per frame [us] to the bytes given to the MCAP writer."""
    from semiactive.recording.schemas import CanFrame, timestamp_ns

    def json_cycles() -> None:
        for r in cycles:
            json.dumps(r.as_json(), separators=(",", ":")).encode()

    def pb_cycles() -> None:
        for r in cycles:
            encode_cycle(r)

    def json_frames() -> None:  # main's McapRecorder.frame
        for m in frames:
            payload = {
                "timestamp": float(m.timestamp),
                "id": int(m.arbitration_id),
                "data": bytes(m.data).hex(),
                "dlc": len(m.data),
                "extended": bool(m.is_extended_id),
                "fd": bool(m.is_fd),
            }
            json.dumps(payload, separators=(",", ":")).encode()

    def pb_frames() -> None:  # McapRecorder.frame, format 2
        for m in frames:
            ts = float(m.timestamp)
            CanFrame(
                timestamp=ts if timestamp_ns(ts) is None else None,
                id=int(m.arbitration_id),
                extended=bool(m.is_extended_id),
                remote=bool(m.is_remote_frame),
                error=bool(m.is_error_frame),
                fd=bool(m.is_fd),
                bitrate_switch=bool(m.bitrate_switch),
                error_state_indicator=bool(m.error_state_indicator),
                dlc=int(m.dlc),
                data=bytes(m.data),
            ).SerializeToString()

    nc, nf = max(1, len(cycles)), max(1, len(frames))
    return {
        "json": {
            "cycle_us": _best_of(repeat, json_cycles) / nc * 1e6,
            "frame_us": _best_of(repeat, json_frames) / nf * 1e6,
            "cycle_bytes": sum(len(json.dumps(r.as_json(), separators=(",", ":"))) for r in cycles)
            / nc,
        },
        "protobuf": {
            "cycle_us": _best_of(repeat, pb_cycles) / nc * 1e6,
            "frame_us": _best_of(repeat, pb_frames) / nf * 1e6,
            "cycle_bytes": sum(len(encode_cycle(r)) for r in cycles) / nc,
        },
    }


# ---- main's reader (semiactive/recording.py before issue 15), the read baseline ------------


def _main_iter_mcap_json(path: Path, topics: list[str]) -> Iterator[tuple[str, int, Any]]:
    from mcap.records import Channel, Message
    from mcap.stream_reader import StreamReader

    wanted = set(topics)
    channels: dict[int, str] = {}
    with open(path, "rb") as f:
        for record in StreamReader(f, validate_crcs=True).records:
            if isinstance(record, Channel):
                channels[record.id] = record.topic
            elif isinstance(record, Message):
                topic = channels[record.channel_id]
                if topic in wanted:
                    yield topic, record.log_time, json.loads(record.data)


def main_read_frames(path: Path) -> Iterator[RecordedFrame]:
    for topic, _, p in _main_iter_mcap_json(path, ["/can/rx", "/can/tx"]):
        yield RecordedFrame(
            timestamp=float(p["timestamp"]),
            arbitration_id=int(p["id"]),
            data=bytes.fromhex(str(p["data"])),
            is_extended=bool(p.get("extended", False)),
            is_fd=bool(p.get("fd", False)),
            direction="rx" if topic == "/can/rx" else "tx",
        )


def main_read_cycles(path: Path) -> Iterator[dict[str, Any]]:
    for _, t, p in _main_iter_mcap_json(path, ["/control/cycle"]):
        p.setdefault("log_time_ns", t)
        yield p


def read_rate(
    path: Path,
    frames_fn: Callable[[Path], Iterator[Any]],
    cycles_fn: Callable[[Path], Iterator[Any]],
    repeat: int,
) -> dict[str, float]:
    """Records per second [1/s] (CPU time) reading every frame, then every cycle."""
    n_frames = sum(1 for _ in frames_fn(path))
    n_cycles = sum(1 for _ in cycles_fn(path))
    tf = _best_of(repeat, lambda: sum(1 for _ in frames_fn(path)))
    tc = _best_of(repeat, lambda: sum(1 for _ in cycles_fn(path)))
    return {
        "frames_per_s": n_frames / tf,
        "cycles_per_s": n_cycles / tc,
        "records_per_s": (n_frames + n_cycles) / (tf + tc),
        "frames": n_frames,
        "cycles": n_cycles,
    }


def run(seconds: float, scenario: str, repeat: int) -> dict[str, Any]:
    items, driving = capture_hil_run(seconds, scenario)
    items = onto_driving_time(items, driving)
    cycles = [i[1] for i in items if i[0] == "cycle"]
    frames = [i[2] for i in items if i[0] == "frame"]
    out: dict[str, Any] = {
        "scenario": scenario,
        "driving_s": driving,
        "cycles": len(cycles),
        "frames": len(frames),
        "events": sum(1 for i in items if i[0] == "event"),
    }
    enc = encode_costs(cycles, frames, repeat)
    with tempfile.TemporaryDirectory() as d:
        for encoding in ("json", "protobuf"):
            path = Path(d) / f"{encoding}.mcap"
            write_cpu = min(write_log(path, items, encoding) for _ in range(repeat))
            size = path.stat().st_size
            res = {
                "bytes": size,
                "bytes_per_s": size / driving,
                "bytes_per_cycle_record_all_channels": size / max(1, len(cycles)),
                "write_cpu_per_s_driving_ms": write_cpu / driving * 1e3,
                **enc[encoding],
                "read": read_rate(path, read_frames, read_cycles, repeat),
            }
            if encoding == "json":
                res["read_main"] = read_rate(path, main_read_frames, main_read_cycles, repeat)
            info = inspect(path)
            assert info.channels["/control/cycle"] == len(cycles), info
            out[encoding] = res
        # format 2 as written before issue 22 (no message indexes, statistics, summary offsets)
        path = Path(d) / "protobuf_no_index.mcap"
        write_log(path, items, "protobuf", message_index=False)
        out["protobuf_no_index"] = {
            "bytes": path.stat().st_size,
            "bytes_per_s": path.stat().st_size / driving,
            "read": read_rate(path, read_frames, read_cycles, repeat),
        }
    j, p = out["json"], out["protobuf"]
    out["ratios"] = {
        "size": j["bytes_per_s"] / p["bytes_per_s"],
        "encode": j["cycle_us"] / p["cycle_us"],
        "read": p["read"]["records_per_s"] / j["read_main"]["records_per_s"],
        "read_same_reader": p["read"]["records_per_s"] / j["read"]["records_per_s"],
        "size_vs_no_index": p["bytes_per_s"] / out["protobuf_no_index"]["bytes_per_s"],
        "read_no_index": out["protobuf_no_index"]["read"]["records_per_s"]
        / j["read_main"]["records_per_s"],
    }
    out["targets"] = TARGETS
    out["met"] = {k: out["ratios"][k] >= v for k, v in TARGETS.items()}
    return out


def table(r: dict[str, Any]) -> str:
    j, p, x = r["json"], r["protobuf"], r["ratios"]
    rows = [
        ("log size [kB/s of driving]", j["bytes_per_s"] / 1e3, p["bytes_per_s"] / 1e3, x["size"]),
        ("cycle record encoded [B]", j["cycle_bytes"], p["cycle_bytes"], None),
        ("encode per cycle record [us]", j["cycle_us"], p["cycle_us"], x["encode"]),
        ("encode per frame [us]", j["frame_us"], p["frame_us"], None),
        (
            "write, all channels [ms CPU/s driving]",
            j["write_cpu_per_s_driving_ms"],
            p["write_cpu_per_s_driving_ms"],
            None,
        ),
        (
            "read, main's reader [records/s]",
            j["read_main"]["records_per_s"],
            float("nan"),
            None,
        ),
        ("  frames [frames/s]", j["read_main"]["frames_per_s"], float("nan"), None),
        ("  cycles [cycles/s]", j["read_main"]["cycles_per_s"], float("nan"), None),
        (
            "read, this reader [records/s]",
            j["read"]["records_per_s"],
            p["read"]["records_per_s"],
            x["read"],
        ),
        ("  frames [frames/s]", j["read"]["frames_per_s"], p["read"]["frames_per_s"], None),
        ("  cycles [cycles/s]", j["read"]["cycles_per_s"], p["read"]["cycles_per_s"], None),
    ]
    lines = [
        f"log_io: {r['scenario']} {r['driving_s']:g} s lockstep HIL, adaptive: "
        f"{r['cycles']} cycles, {r['frames']} frames, {r['events']} events",
        f"{'':40s} {'JSON (fmt 1)':>14s} {'Protobuf (2)':>14s} {'ratio':>8s}",
    ]
    for name, a, b, ratio in rows:
        rt = f"{ratio:7.2f}x" if ratio is not None else ""
        bt = f"{b:14.1f}" if b == b else f"{'':14s}"
        lines.append(f"{name:40s} {a:14.1f} {bt} {rt:>8s}")
    lines.append(
        "read ratio: Protobuf with this reader / JSON with main's reader; with this reader "
        f"for both: {x['read_same_reader']:.2f}x"
    )
    verdict = ", ".join(
        f"{k} {x[k]:.2f}x {'>=' if r['met'][k] else '<'} {v:g}x "
        f"{'met' if r['met'][k] else 'MISSED'}"
        for k, v in TARGETS.items()
    )
    n = r["protobuf_no_index"]
    lines.append(
        f"format 2 without message indexes (before issue 22): {n['bytes_per_s'] / 1e3:.1f} kB/s; "
        f"with them {x['size_vs_no_index']:.3f}x the size; read ratio without "
        f"{x['read_no_index']:.2f}x, with {x['read']:.2f}x"
    )
    lines.append(f"targets: {verdict}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    ap.add_argument("--seconds", type=float, default=10.0, help="driving time (default 10)")
    ap.add_argument("--scenario", default="rough", help="scenario name (default rough)")
    ap.add_argument("--repeat", type=int, default=3, help="best of N passes (default 3)")
    ap.add_argument("--json", action="store_true", help="print JSON")
    args = ap.parse_args(argv)
    r = run(args.seconds, args.scenario, args.repeat)
    print(json.dumps(r, indent=2) if args.json else table(r))
    return 0


if __name__ == "__main__":
    sys.exit(main())
