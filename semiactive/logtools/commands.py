"""``semiactive log info|export|cat``: what a recording holds, its frames for other tools, its
records as text or JSON lines."""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections import Counter
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from semiactive.errors import UserError
from semiactive.fileio import stat_regular
from semiactive.recording import (
    TOPIC_CAN_RX,
    TOPIC_CAN_TX,
    TOPIC_CYCLE,
    TOPIC_EVENTS,
    TOPIC_STATUS,
    Direction,
    RecordedFrame,
    RecordingError,
    inspect,
    read_cycles,
    read_events,
    read_frames,
    read_metadata,
    read_status,
)

FRAME_TOPICS: dict[str, Direction] = {TOPIC_CAN_RX: "rx", TOPIC_CAN_TX: "tx"}
CHANNELS = (TOPIC_CAN_RX, TOPIC_CAN_TX, TOPIC_CYCLE, TOPIC_EVENTS, TOPIC_STATUS)

_EXPORT_EPILOG = """\
examples:
  semiactive log export drive.mcap --format candump          # drive.log, for canplayer
  semiactive log export drive.mcap --format blf --out /tmp/drive.blf --force
"""


def register_log(sub: Any) -> None:
    """Add ``log info|export|cat`` to the top-level parser."""
    p = sub.add_parser(
        "log",
        help="recordings: info, export to candump/asc/blf/csv, cat a channel",
        description="Work with the daemon's MCAP recordings (and candump/asc/blf/csv logs).",
    )
    acts = p.add_subparsers(dest="log_command", metavar="ACTION", required=True)

    i = acts.add_parser(
        "info",
        help="duration, channels, counts, modes, faults, drops; what a damaged file lost",
        description="What a recording holds: format, duration, messages per channel, time in "
        "each controller mode, mode transitions and faults, what was dropped (log queue, "
        "missed deadlines, rejected frames, candump -d DROPCOUNT) and, for a truncated or "
        "damaged file, how much of it is lost.",
    )
    i.add_argument("file", help="an MCAP recording, or a candump .log / .asc / .blf / .csv")
    i.add_argument("--json", action="store_true", help="print JSON")
    i.set_defaults(handler=_cmd_info)

    e = acts.add_parser(
        "export",
        help="the frames of /can/rx and /can/tx as candump, asc, blf or csv",
        description="Write the recorded frames (received and sent, each at its own time: the "
        "bus timestamp, or a sent frame's log time; in time order) with python-can's "
        "writers: candump (candump -L text with R/T marks; canplayer replays it), asc, blf "
        "(Vector) or csv. Written whole or not at all.",
        epilog=_EXPORT_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    e.add_argument("file", help="an MCAP recording (or any log read_frames reads)")
    e.add_argument("--format", required=True, choices=("candump", "asc", "blf", "csv"))
    e.add_argument("--out", metavar="FILE", help="output file (default: FILE with the suffix)")
    e.add_argument("--force", action="store_true", help="replace an existing output file")
    e.add_argument(
        "--can-channel",
        default=None,
        metavar="NAME",
        help="interface name in candump lines, 1-15 characters as canplayer requires (default: "
        "the recording's SocketCAN channel, or can0)",
    )
    e.add_argument(
        "--allow-truncated",
        action="store_true",
        help="export what a truncated recording holds instead of refusing it",
    )
    e.set_defaults(handler=_cmd_export)

    c = acts.add_parser(
        "cat",
        help="the records of one or more channels, as text or JSON lines",
        description="Print the records of a channel: frames as candump lines, cycles, events "
        "and status records one per line (--json: one JSON object per line).",
    )
    c.add_argument("file", help="an MCAP recording")
    c.add_argument(
        "--channel",
        action="append",
        required=True,
        metavar="TOPIC",
        help=f"channel to print (repeatable): {', '.join(CHANNELS)}",
    )
    c.add_argument("--json", action="store_true", help="one JSON object per line")
    c.add_argument("--limit", type=int, metavar="N", help="at most N records per channel")
    c.add_argument(
        "--allow-truncated",
        action="store_true",
        help="print what a truncated recording holds instead of refusing it",
    )
    c.set_defaults(handler=_cmd_cat)

    lay = acts.add_parser(
        "layout",
        help="write the Foxglove layout for the logs and the live view",
        description="Write the Foxglove layout shipped in the package (Layouts -> Import from "
        "file): commanded and measured coil currents, modes, accelerations, tire-force "
        "estimate and wheel loads, alpha, rejections and faults, events. The measured "
        "currents and wheel loads need logging.decoded: [AMPLIFIER_STATUS, WHEEL_LOAD].",
    )
    lay.add_argument(
        "-o", "--out", metavar="FILE", help="output file (default or -: standard output)"
    )
    lay.add_argument("--force", action="store_true", help="replace an existing output file")
    lay.set_defaults(handler=_cmd_layout)


def _is_mcap(path: Path) -> bool:
    return path.suffix.lower() == ".mcap"


# ---- info -----------------------------------------------------------------------------------


def log_info(path: Path) -> dict[str, Any]:
    """``log info`` as a JSON-serialisable mapping."""
    if not _is_mcap(path):
        return _can_log_info(path)
    ins = inspect(path)
    meta = ins.metadata
    info: dict[str, Any] = {
        "file": str(path),
        "format_version": ins.format_version,
        "complete": ins.summary_present and not ins.truncated,
        "truncated": ins.truncated,
        "damage": ins.damage,
        "bytes_total": ins.bytes_total,
        "bytes_readable": ins.bytes_readable,
        "bytes_lost": ins.bytes_total - ins.bytes_readable,
        "duration_s": (ins.end_ns - ins.start_ns) / 1e9
        if ins.start_ns is not None and ins.end_ns is not None
        else None,
        "start_ns": ins.start_ns,
        "end_ns": ins.end_ns,
        "channels": dict(ins.channels),
        "undecodable": dict(ins.undecodable),
        "recorded_by": {
            k: meta[k]
            for k in (
                "program",
                "vehicle",
                "controller",
                "rate_hz",
                "trigger",
                "bus",
                "run",
                "part",
            )
            if k in meta
        },
        "replayable": bool(meta.get("config_json")),
    }
    modes: Counter[str] = Counter()
    failsafe_cycles = [0, 0, 0, 0]
    missed = 0
    cycles = 0
    t_first = t_last = None
    for rec in read_cycles(path, allow_truncated=True):
        cycles += 1
        modes[str(rec.get("mode"))] += 1
        for k, fs in enumerate(list(rec.get("failsafe") or ())[:4]):
            failsafe_cycles[k] += bool(fs)
        missed += int(rec.get("missed") or 0)
        t = rec.get("t")
        if t is not None:
            t_first = t if t_first is None else t_first
            t_last = t
    info["cycles"] = cycles
    info["control_time_s"] = (
        (t_last - t_first) if t_first is not None and t_last is not None else None
    )
    info["modes"] = {m: {"cycles": n, "share": n / cycles} for m, n in modes.most_common()}
    info["failsafe_cycles"] = dict(zip(("fl", "fr", "rl", "rr"), failsafe_cycles, strict=True))
    transitions: list[dict[str, Any]] = []
    faults: Counter[str] = Counter()
    log_events: list[str] = []
    dropped_at_close = 0
    for ev in read_events(path, allow_truncated=True):
        kind = ev.get("kind")
        if kind in ("mode", "corner"):
            transitions.append(
                {
                    "log_time_ns": ev.get("log_time_ns"),
                    "corner": ev.get("corner"),
                    "old": ev.get("old"),
                    "new": ev.get("new"),
                    "reason": ev.get("reason"),
                }
            )
            if ev.get("new") in ("FAILSAFE", "DEGRADED"):
                where = f"{ev['corner']}: " if ev.get("corner") else ""
                faults[f"{where}{ev.get('new')}: {ev.get('reason')}"] += 1
        elif kind == "log":
            log_events.append(str(ev.get("message")))
            dropped_at_close += int(ev.get("dropped_at_close") or 0)
    info["transitions"] = transitions
    info["faults"] = dict(faults.most_common())
    last_status: Mapping[str, Any] = {}
    for st in read_status(path, allow_truncated=True):
        last_status = st
    info["drops"] = {
        "log_records_dropped": last_status.get("log_dropped"),
        "log_records_dropped_at_close": dropped_at_close,
        "missed_deadlines": missed,
        "frames_rejected": last_status.get("frames_rejected"),
        "rejections": dict(last_status.get("rejections") or {}),
        "bytes_lost": info["bytes_lost"],
        "log_events": log_events,
    }
    return info


def _can_log_info(path: Path) -> dict[str, Any]:
    from semiactive.candump import CandumpReader

    counts: Counter[str] = Counter()
    ids: Counter[int] = Counter()
    first = last = None
    skipped: dict[str, Any] = {}

    def frames() -> Iterator[RecordedFrame]:
        if path.suffix.lower() != ".log":
            yield from read_frames(path)
            return
        # candump text: the reader that counts the lines that are no frame (DROPCOUNT)
        stat_regular(path, "a recording", RecordingError)  # a FIFO would block the open
        with open(path, encoding="utf-8", errors="replace") as f:
            reader = CandumpReader(f)
            for msg in reader:
                if msg.is_error_frame:
                    counts["error"] += 1
                    continue
                yield RecordedFrame(
                    float(msg.timestamp),
                    int(msg.arbitration_id),
                    bytes(msg.data),
                    direction="rx" if msg.is_rx else "tx",
                )
            skipped.update(
                lines=reader.skipped_lines,
                dropcount_lines=reader.dropcount_lines,
                frames_dropped=reader.dropped_frames,
            )
            if reader.frames == 0:
                raise RecordingError(f"{path}: no candump frame in it")

    for fr in frames():
        counts[fr.direction] += 1
        ids[fr.arbitration_id] += 1
        first = fr.timestamp if first is None else first
        last = fr.timestamp
    return {
        "file": str(path),
        "format": path.suffix.lower().lstrip("."),
        "frames": dict(counts),
        "duration_s": (last - first) if first is not None and last is not None else None,
        "ids": {f"0x{k:03X}": n for k, n in sorted(ids.items())},
        "skipped": skipped,
    }


def format_info(info: Mapping[str, Any]) -> str:
    """``log info`` for a person."""
    lines = [str(info["file"])]
    dur = info.get("duration_s")
    if "format_version" not in info:  # a CAN log
        lines.append(f"  format: {info['format']}, duration {_s(dur)}")
        lines.append(
            "  frames: " + ", ".join(f"{k} {n}" for k, n in sorted(info["frames"].items()))
        )
        lines.append("  ids: " + ", ".join(f"{k} {n}" for k, n in info["ids"].items()))
        sk = info.get("skipped") or {}
        if sk.get("lines"):
            lines.append(
                f"  drops: {sk['lines']} line(s) that are no frame skipped, "
                f"{sk['dropcount_lines']} DROPCOUNT lines reporting {sk['frames_dropped']} "
                "frames dropped by the kernel"
            )
        return "\n".join(lines)
    if info["complete"]:
        state = "complete"
    else:
        lost = info["bytes_lost"]
        share = 100.0 * lost / info["bytes_total"] if info["bytes_total"] else 0.0
        state = (
            f"TRUNCATED/DAMAGED: {info['damage']}; {info['bytes_readable']} of "
            f"{info['bytes_total']} bytes readable, {lost} bytes ({share:.1f} %) lost"
        )
    lines.append(f"  format {info['format_version'] or '?'}, {state}")
    rb = info["recorded_by"]
    if rb:
        lines.append("  recorded by: " + ", ".join(f"{k} {v}" for k, v in rb.items()))
    lines.append(
        f"  duration: {_s(dur)} of log time, {info['cycles']} cycles"
        + (f" ({_s(info['control_time_s'])} of control time)" if info["control_time_s"] else "")
        + ("; replayable (config, map and DBC recorded)" if info["replayable"] else "")
    )
    lines.append(
        "  channels: " + ", ".join(f"{k} {n}" for k, n in sorted(info["channels"].items()))
    )
    if info["undecodable"]:
        lines.append(
            "  undecodable: " + ", ".join(f"{k} {n}" for k, n in info["undecodable"].items())
        )
    if info["modes"]:
        lines.append(
            "  modes: "
            + ", ".join(
                f"{m} {100.0 * v['share']:.1f} % ({v['cycles']})" for m, v in info["modes"].items()
            )
        )
    fs = info["failsafe_cycles"]
    if any(fs.values()):
        lines.append(
            "  corners at failsafe: " + ", ".join(f"{k} {n} cycles" for k, n in fs.items())
        )
    lines.append(f"  transitions: {len(info['transitions'])}")
    for t in info["transitions"][:12]:
        who = f"{t['corner']} " if t.get("corner") else ""
        lines.append(f"    {who}{t['old']} -> {t['new']}: {t['reason']}")
    if len(info["transitions"]) > 12:
        lines.append(f"    ... {len(info['transitions']) - 12} more")
    lines.append(f"  faults: {sum(info['faults'].values())}")
    for text, n in list(info["faults"].items())[:10]:
        lines.append(f"    {n} x {text}")
    d = info["drops"]
    lines.append(
        "  drops: "
        + ", ".join(
            [
                f"log records dropped {_n(d['log_records_dropped'])}"
                + (
                    f" ({d['log_records_dropped_at_close']} at close)"
                    if d["log_records_dropped_at_close"]
                    else ""
                ),
                f"missed deadlines {d['missed_deadlines']}",
                f"frames rejected {_n(d['frames_rejected'])}",
                f"bytes lost {d['bytes_lost']}",
            ]
        )
    )
    if d["rejections"]:
        lines.append("    rejected: " + ", ".join(f"{k} {n}" for k, n in d["rejections"].items()))
    return "\n".join(lines)


def _s(x: float | None) -> str:
    return "-" if x is None else f"{x:.3f} s"


def _n(x: Any) -> str:
    return "-" if x is None else str(x)


def _cmd_info(args: argparse.Namespace) -> int:
    info = log_info(Path(args.file))
    print(json.dumps(info, indent=2) if args.json else format_info(info))
    return 0


# ---- export ---------------------------------------------------------------------------------


def _cmd_export(args: argparse.Namespace) -> int:
    from semiactive.logtools.export import default_channel, export_file

    src = Path(args.file)
    channel = args.can_channel
    if channel is None:
        bus = read_metadata(src).get("bus", "") if _is_mcap(src) else ""
        channel = default_channel(bus)
    out, n = export_file(
        src,
        args.format,
        Path(args.out) if args.out else None,
        force=args.force,
        allow_truncated=args.allow_truncated,
        channel=channel,
    )
    print(f"log export: {n} frames -> {out}", file=sys.stderr)
    return 0


# ---- cat ------------------------------------------------------------------------------------


def _jsonable(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, bytes):
        return value.hex()
    return value


def _frame_line(fr: RecordedFrame, as_json: bool) -> str:
    if as_json:
        return json.dumps(
            {
                "timestamp": fr.timestamp,
                "direction": fr.direction,
                "id": fr.arbitration_id,
                "extended": fr.is_extended,
                "fd": fr.is_fd,
                "remote": fr.is_remote,
                "data": fr.data.hex(),
            }
        )
    ident = f"{fr.arbitration_id:08X}" if fr.is_extended else f"{fr.arbitration_id:03X}"
    sep = "##0" if fr.is_fd else "#"
    body = f"R{fr.length or ''}" if fr.is_remote else fr.data.hex().upper()
    return f"({fr.timestamp:.6f}) {fr.direction} {ident}{sep}{body}"


def _fmt4(v: Any) -> str:
    if not isinstance(v, list | tuple):
        return str(v)
    return "[" + " ".join("-" if x is None else f"{float(x):.4g}" for x in v) + "]"


def _cycle_line(rec: Mapping[str, Any], as_json: bool) -> str:
    if as_json:
        return json.dumps(_jsonable(dict(rec)))
    return (
        f"cycle {rec.get('cycle')} t={float(rec.get('t') or 0.0):.4f} {rec.get('mode')} "
        f"current {_fmt4(rec.get('current'))} duty {_fmt4(rec.get('duty'))}"
        + (f" alpha {_fmt4(rec.get('alpha'))}" if rec.get("alpha") is not None else "")
    )


def _record_line(rec: Mapping[str, Any], as_json: bool) -> str:
    if as_json:
        return json.dumps(_jsonable(dict(rec)))
    t = int(rec.get("log_time_ns") or 0) / 1e9
    if "kind" in rec:
        return f"{t:.6f} {rec.get('kind')}: {rec.get('message')}"
    rest = {k: v for k, v in rec.items() if k != "log_time_ns"}
    return f"{t:.6f} " + " ".join(f"{k}={v}" for k, v in rest.items())


def cat_lines(
    path: Path, channels: Sequence[str], *, as_json: bool, limit: int | None, allow_truncated: bool
) -> Iterator[str]:
    """The lines ``log cat`` prints, channel after channel in the order asked."""
    for ch in channels:
        source: Iterator[Any]
        if ch in FRAME_TOPICS:
            source = (
                _frame_line(fr, as_json)
                for fr in read_frames(
                    path,
                    directions=[FRAME_TOPICS[ch]],
                    allow_truncated=allow_truncated,
                )
            )
        elif ch == TOPIC_CYCLE:
            source = (
                _cycle_line(r, as_json) for r in read_cycles(path, allow_truncated=allow_truncated)
            )
        elif ch == TOPIC_EVENTS:
            source = (
                _record_line(r, as_json) for r in read_events(path, allow_truncated=allow_truncated)
            )
        else:
            source = (
                _record_line(r, as_json) for r in read_status(path, allow_truncated=allow_truncated)
            )
        for n, line in enumerate(source):
            if limit is not None and n >= limit:
                break
            yield line


def check_cat(path: Path, channels: Sequence[str], allow_truncated: bool) -> None:
    """Refuse before printing anything: unknown channels, a damaged file (unless allowed)."""
    if not _is_mcap(path):
        raise UserError(f"{path}: log cat reads MCAP recordings (log export converts others)")
    ins = inspect(path)
    known = set(ins.channels) | set(CHANNELS)
    unknown = [c for c in channels if c not in known or c not in CHANNELS]
    present = [c for c in unknown if c in ins.channels]
    if present:  # e.g. /can/decoded/*: read them with the mcap CLI or Foxglove
        raise UserError(
            f"{path}: log cat does not print {', '.join(present)} (it prints "
            f"{', '.join(CHANNELS)}; `mcap cat --json --topics TOPIC` prints any channel)"
        )
    if unknown:
        have = ", ".join(f"{k} ({n})" for k, n in sorted(ins.channels.items()))
        raise UserError(f"{path}: no channel {', '.join(unknown)} (channels: {have})")
    if ins.truncated and not allow_truncated:
        raise RecordingError(
            f"{path}: truncated or damaged ({ins.damage}; {ins.bytes_readable} of "
            f"{ins.bytes_total} bytes readable): --allow-truncated prints what is readable"
        )


def _cmd_cat(args: argparse.Namespace) -> int:
    path = Path(args.file)
    if args.limit is not None and args.limit < 0:
        raise UserError(f"--limit {args.limit}: must be >= 0")
    check_cat(path, args.channel, args.allow_truncated)
    out = sys.stdout
    for line in cat_lines(
        path,
        args.channel,
        as_json=args.json,
        limit=args.limit,
        allow_truncated=args.allow_truncated,
    ):
        out.write(line + "\n")
    return 0


# ---- layout ---------------------------------------------------------------------------------


def _cmd_layout(args: argparse.Namespace) -> int:
    from semiactive.atomic import write_text_atomic
    from semiactive.logtools.layout import packaged_layout_path

    text = packaged_layout_path().read_text(encoding="utf-8")
    if args.out is None or args.out == "-":  # "-": standard output, as documented
        sys.stdout.write(text)
        return 0
    out = Path(args.out)
    if out.is_dir():
        raise UserError(f"{out}: is a directory, expected a file name")
    if out.exists() and not args.force:
        raise UserError(f"{out}: exists (--force to replace it)")
    if not out.parent.is_dir():
        raise UserError(f"{out.parent}: directory does not exist")
    write_text_atomic(out, text)
    print(f"log layout: Foxglove layout -> {out} (Layouts -> Import from file)", file=sys.stderr)
    return 0
