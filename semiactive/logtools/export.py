"""``semiactive log export``: a recording's frames in the formats other CAN tools read.

The frames on ``/can/rx`` and ``/can/tx`` (or those of any log ``read_frames`` reads) go through
python-can's writers: ``candump`` (``candump -l``/``-L`` text, with R/T direction marks, what
``canplayer`` replays), ``asc`` (Vector ASCII), ``blf`` (Vector binary logging format) and
``csv`` (python-can's CSV). The file is written whole or not at all (a temp file renamed at the
end), so a bad input or a truncated recording leaves nothing behind.
"""

from __future__ import annotations

import heapq
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

import can

from semiactive.atomic import write_with
from semiactive.errors import UserError
from semiactive.recording import RecordedFrame, read_frames_with_log_time

FORMATS: dict[str, str] = {"candump": ".log", "asc": ".asc", "blf": ".blf", "csv": ".csv"}
"""Export format -> file suffix (python-can picks its reader by suffix)."""


IFNAMSIZ = 16
"""Linux's interface name buffer, the NUL included: canplayer refuses a log line whose
interface name has IFNAMSIZ characters or more ("log interface name '...' too long!",
can-utils canplayer.c), and reads the name as one whitespace-free token."""


def interface_name_ok(name: str) -> bool:
    """Whether canplayer (and the kernel: ``dev_valid_name``) takes ``name`` as an interface
    name: 1 to 15 characters, no whitespace, no ``/`` or ``:``, not ``.`` or ``..``."""
    return (
        0 < len(name.encode()) < IFNAMSIZ
        and name not in (".", "..")
        and not any(c.isspace() or c in "/:" for c in name)
    )


def check_interface_name(name: str) -> None:
    """A UserError unless ``name`` is an interface name canplayer accepts."""
    if not interface_name_ok(name):
        raise UserError(
            f"--can-channel {name!r}: not an interface name canplayer accepts "
            f"(1-{IFNAMSIZ - 1} characters, no spaces, '/' or ':')"
        )


def default_channel(bus: str) -> str:
    """The interface name for a recording's ``bus`` metadata (``socketcan:vcan0``): its
    channel when canplayer accepts it as an interface name, else ``can0`` (a ``virtual`` bus's
    channel is no interface)."""
    kind, _, name = bus.partition(":")
    return name if kind == "socketcan" and interface_name_ok(name) else "can0"


def _writer(fmt: str, path: Path, channel: str) -> Any:
    if fmt == "candump":
        return can.CanutilsLogWriter(str(path), channel=channel)
    if fmt == "asc":
        return can.ASCWriter(str(path), channel=1)
    if fmt == "blf":
        return can.BLFWriter(str(path), channel=1)
    if fmt == "csv":
        return can.CSVWriter(str(path))
    raise UserError(f"--format {fmt}: unknown (choose from {', '.join(FORMATS)})")


def default_output(source: Path, fmt: str) -> Path:
    """``drive.mcap`` -> ``drive.log`` (etc.) next to it."""
    return source.with_suffix(FORMATS[fmt])


REORDER_WINDOW_S = 1.0
"""How far [s] a frame may come, in the log's order, before one with an earlier time: the
frames are written in time order within this window (a sent frame's log time and the next
received frame's bus timestamp, taken by the kernel before the daemon read it, can be out of
order by a cycle or so); python-can's writers clamp a time that runs backwards."""


def frame_times(
    pairs: Iterable[tuple[RecordedFrame, int | None]],
) -> Iterator[tuple[float, RecordedFrame]]:
    """Each frame with its own time [s]: the bus timestamp, or for a sent frame without one
    (0: the daemon logs it before the kernel stamps it) its MCAP log time; a frame with neither
    gets the time of the frame before it."""
    last = 0.0
    for fr, log_ns in pairs:
        if fr.timestamp > 0.0:
            ts = fr.timestamp
        elif log_ns is not None and log_ns > 0:
            ts = log_ns / 1e9
        else:
            ts = last
        last = ts
        yield ts, fr


def time_ordered(
    timed: Iterable[tuple[float, RecordedFrame]], window_s: float = REORDER_WINDOW_S
) -> Iterator[tuple[float, RecordedFrame]]:
    """``timed`` sorted by time within ``window_s`` (equal times keep the log's order), with a
    bounded buffer: a frame leaves once one ``window_s`` later has come."""
    heap: list[tuple[float, int, RecordedFrame]] = []
    for seq, (ts, fr) in enumerate(timed):
        heapq.heappush(heap, (ts, seq, fr))
        while heap[0][0] < ts - window_s:
            t, _, f = heapq.heappop(heap)
            yield t, f
    while heap:
        t, _, f = heapq.heappop(heap)
        yield t, f


def export_frames(
    frames: Iterable[RecordedFrame | tuple[RecordedFrame, int | None]],
    target: Path,
    fmt: str,
    *,
    channel: str = "can0",
) -> int:
    """Write ``frames`` (or ``(frame, log_time_ns)`` pairs) to ``target`` in ``fmt``
    (atomically), each at its own time (:func:`frame_times`) in time order; returns the number
    written."""
    if fmt not in FORMATS:
        raise UserError(f"--format {fmt}: unknown (choose from {', '.join(FORMATS)})")
    check_interface_name(channel)
    count = 0
    pairs = (f if isinstance(f, tuple) else (f, None) for f in frames)

    def write(tmp: Path) -> None:
        nonlocal count
        writer = _writer(fmt, tmp, channel)
        try:
            for ts, fr in time_ordered(frame_times(pairs)):
                writer.on_message_received(fr.to_message(ts, channel if fmt == "candump" else None))
                count += 1
        finally:
            writer.stop()

    write_with(target, write)
    return count


def export_file(
    source: Path,
    fmt: str,
    target: Path | None = None,
    *,
    force: bool = False,
    allow_truncated: bool = False,
    channel: str = "can0",
    progress: Callable[[str], None] | None = None,
) -> tuple[Path, int]:
    """``semiactive log export``: check the target, then write; returns (target, frames)."""
    if fmt not in FORMATS:
        raise UserError(f"--format {fmt}: unknown (choose from {', '.join(FORMATS)})")
    out = target if target is not None else default_output(source, fmt)
    if out.resolve() == source.resolve():
        raise UserError(f"{out}: is the input file; give another --out")
    if out.is_dir():
        raise UserError(f"{out}: is a directory, expected a file name")
    if out.exists() and not force:
        raise UserError(f"{out}: exists (--force to replace it)")
    check_interface_name(channel)
    n = export_frames(
        read_frames_with_log_time(source, allow_truncated=allow_truncated),
        out,
        fmt,
        channel=channel,
    )
    if progress is not None:
        progress(f"{n} frames -> {out}")
    return out, n
