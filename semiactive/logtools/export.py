"""``semiactive log export``: a recording's frames in the formats other CAN tools read.

The frames on ``/can/rx`` and ``/can/tx`` (or those of any log ``read_frames`` reads) go through
python-can's writers: ``candump`` (``candump -l``/``-L`` text, with R/T direction marks, what
``canplayer`` replays), ``asc`` (Vector ASCII), ``blf`` (Vector binary logging format) and
``csv`` (python-can's CSV). The file is written whole or not at all (a temp file renamed at the
end), so a bad input or a truncated recording leaves nothing behind.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import can

from semiactive.atomic import write_with
from semiactive.errors import UserError
from semiactive.recording import RecordedFrame, read_frames

FORMATS: dict[str, str] = {"candump": ".log", "asc": ".asc", "blf": ".blf", "csv": ".csv"}
"""Export format -> file suffix (python-can picks its reader by suffix)."""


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


def export_frames(
    frames: Iterable[RecordedFrame],
    target: Path,
    fmt: str,
    *,
    channel: str = "can0",
) -> int:
    """Write ``frames`` to ``target`` in ``fmt`` (atomically); returns the number written.

    A frame without a timestamp of its own (0: the daemon's sent frames carry none before the
    kernel's) gets the one of the frame before it, so the file's times never run backwards.
    """
    if fmt not in FORMATS:
        raise UserError(f"--format {fmt}: unknown (choose from {', '.join(FORMATS)})")
    count = 0

    def write(tmp: Path) -> None:
        nonlocal count
        writer = _writer(fmt, tmp, channel)
        last = 0.0
        try:
            for fr in frames:
                ts = fr.timestamp if fr.timestamp > 0.0 else last
                last = max(last, ts)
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
    n = export_frames(
        read_frames(source, allow_truncated=allow_truncated), out, fmt, channel=channel
    )
    if progress is not None:
        progress(f"{n} frames -> {out}")
    return out, n
