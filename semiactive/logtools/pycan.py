"""python-can plugin: ``can.LogReader("drive.mcap")`` and ``can.Logger("drive.mcap")``.

python-can finds readers and writers for a file suffix through the entry point groups
``can.io.message_reader`` and ``can.io.message_writer`` (``can/io/player.py``,
``can/io/logger.py``: the entry point's name is the suffix, ``.mcap``); pyproject.toml declares
both, so with this package installed ``python -m can.logconvert drive.mcap drive.asc``,
``python -m can.player drive.mcap`` and every tool built on ``can.LogReader`` take a drive log.

Reading yields every frame of ``/can/rx`` and ``/can/tx`` (error frames included, as python-can's
readers do) as the ``can.Message`` it was on the bus, each at its own time (the bus timestamp;
a sent frame without one: its MCAP log time) in time order (:mod:`.export`), ``is_rx`` from the
channel, ``channel`` the recording's interface name. Writing records each message on ``/can/rx``
or ``/can/tx`` (by ``is_rx``) in format 2, as the daemon does (``bus`` metadata: ``python-can``).
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import can
from can.io.generic import MessageReader, SizedMessageWriter

from semiactive.logtools.export import default_channel, frame_times, time_ordered
from semiactive.recording import McapRecorder, read_frames_with_log_time, read_metadata


def _path(file: Any, what: str) -> Path:
    if not isinstance(file, str | Path):
        raise TypeError(f"{what} takes a file name (got {type(file).__name__}): MCAP is seekable")
    return Path(file)


class McapReader(MessageReader):
    """The frames of a semiactive MCAP recording, for python-can (``can.LogReader``)."""

    def __init__(self, file: Any, **kwargs: Any) -> None:
        self.path = _path(file, "McapReader")
        self.channel = default_channel(read_metadata(self.path).get("bus", ""))

    def __iter__(self) -> Iterator[can.Message]:
        pairs = read_frames_with_log_time(self.path, include_error_frames=True)
        for ts, fr in time_ordered(frame_times(pairs)):
            yield fr.to_message(ts, self.channel)

    def stop(self) -> None:
        """Nothing held open between iterations (each one reads the file afresh)."""


class McapWriter(SizedMessageWriter):
    """Records python-can messages as a semiactive MCAP recording (``can.Logger``)."""

    def __init__(self, file: Any, **kwargs: Any) -> None:
        self.path = _path(file, "McapWriter")
        meta = {"program": "python-can", "bus": "python-can"}
        self._recorder = McapRecorder(self.path, meta)

    def on_message_received(self, msg: can.Message) -> None:
        ts = float(msg.timestamp)
        log_time_ns = round(ts * 1e9) if ts > 0.0 else time.time_ns()
        self._recorder.message("rx" if msg.is_rx else "tx", msg, log_time_ns)

    def file_size(self) -> int:
        return self._recorder.bytes_written

    def stop(self) -> None:
        self._recorder.close()
