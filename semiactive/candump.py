"""candump text: the lines ``candump`` prints and logs, parsed into ``can.Message``s.

Three line shapes are frames (``cantools decode`` reads the same):

* log format (``candump -l`` files, ``candump -L``): ``(1436509052.249713) vcan0 123#DEADBEEF``
  with an optional trailing ``R``/``T`` (python-can's writer marks direction so), FD frames
  ``123##1DEADBEEF`` (``#`` + flags nibble), remote frames ``123#R`` / ``123#R4``, error
  frames with the CAN_ERR_FLAG bit in an 8-digit id;
* screen format: ``  vcan0  123   [4]  DE AD BE EF`` (``[04]`` for FD, ``remote request``);
* screen format with a timestamp (``candump -ta``): ``(1436509052.249713)  vcan0  123  [4] ..``.

Everything else is not a frame: ``candump -d`` writes ``DROPCOUNT: dropped N CAN frames on
'vcan0' socket (total drops M)`` lines, on which python-can's ``CanutilsLogReader`` stops with
"too many values to unpack". :class:`CandumpReader` skips such lines and counts them, and adds
up the frames the DROPCOUNT lines say the kernel dropped.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field

import can

CAN_ERR_FLAG = 0x20000000
CAN_EFF_MASK = 0x1FFFFFFF
CANFD_BRS = 0x01
CANFD_ESI = 0x02

_HEX = re.compile(r"^[0-9A-Fa-f]*$")
_LOG_LINE = re.compile(
    r"^\((?P<ts>\d+(?:\.\d*)?)\)\s+(?P<chan>\S+)\s+(?P<id>[0-9A-Fa-f]{1,8})#(?P<rest>\S*)"
    r"(?:\s+(?P<dir>[RTrt]))?$"
)
_SCREEN_LINE = re.compile(
    r"^(?:\((?P<ts>\d+(?:\.\d*)?)\)\s+)?(?P<chan>\S+)\s+(?P<id>[0-9A-Fa-f]{1,8})\s+"
    r"\[(?P<dlc>\d{1,2})\]\s*(?P<rest>.*)$"
)
_DROPCOUNT = re.compile(r"^DROPCOUNT: dropped (?P<n>\d+) CAN frame")

DLC_TO_LEN = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)
"""CAN FD length code -> payload bytes (ISO 11898-1:2015)."""


def _message(
    ts: str | None,
    chan: str,
    can_id_text: str,
    data: bytes | None,
    *,
    dlc: int,
    remote: bool,
    fd: bool,
    fd_flags: int,
    is_rx: bool,
) -> can.Message:
    can_id = int(can_id_text, 16)
    extended = len(can_id_text) > 3
    timestamp = float(ts) if ts is not None else 0.0
    if extended and can_id & CAN_ERR_FLAG:
        return can.Message(
            timestamp=timestamp,
            is_error_frame=True,
            arbitration_id=can_id & CAN_EFF_MASK,
            data=data or b"",
            channel=chan,
        )
    return can.Message(
        timestamp=timestamp,
        arbitration_id=can_id & CAN_EFF_MASK,
        is_extended_id=extended,
        is_remote_frame=remote,
        is_fd=fd,
        bitrate_switch=bool(fd_flags & CANFD_BRS),
        error_state_indicator=bool(fd_flags & CANFD_ESI),
        is_rx=is_rx,
        dlc=dlc,
        data=data,
        channel=chan,
    )


def _hex_bytes(text: str) -> bytes | None:
    if len(text) % 2 or not _HEX.match(text):
        return None
    return bytes.fromhex(text)


def _parse_log(m: re.Match[str]) -> can.Message | None:
    rest = m["rest"]
    fd = rest.startswith("#")
    flags = 0
    if fd:
        if len(rest) < 2 or rest[1] not in "0123456789ABCDEFabcdef":
            return None
        flags = int(rest[1], 16)
        rest = rest[2:]
    is_rx = (m["dir"] or "R").upper() == "R"
    if rest[:1] in ("R", "r") and not fd:
        dlc_text = rest[1:]
        if dlc_text and not (dlc_text.isdigit() and int(dlc_text) <= 8):
            return None
        dlc = int(dlc_text) if dlc_text else 0
        return _message(
            m["ts"], m["chan"], m["id"], None, dlc=dlc, remote=True, fd=False, fd_flags=0,
            is_rx=is_rx,
        )  # fmt: skip
    data = _hex_bytes(rest)
    if data is None or len(data) > (64 if fd else 8):
        return None
    return _message(
        m["ts"], m["chan"], m["id"], data, dlc=len(data), remote=False, fd=fd, fd_flags=flags,
        is_rx=is_rx,
    )  # fmt: skip


def _parse_screen(m: re.Match[str]) -> can.Message | None:
    dlc = int(m["dlc"])
    fd = len(m["dlc"]) == 2  # candump prints FD lengths as two digits: [08], [64]
    rest = m["rest"].strip()
    if rest.startswith("remote request"):
        if fd or dlc > 8:
            return None
        return _message(
            m["ts"], m["chan"], m["id"], None, dlc=dlc, remote=True, fd=False, fd_flags=0,
            is_rx=True,
        )  # fmt: skip
    # data bytes, then maybe candump -a's ASCII column ('....'): take the first dlc tokens
    tokens = rest.split()
    if len(tokens) < dlc or (dlc > 8 and not fd) or (fd and dlc not in DLC_TO_LEN):
        return None
    data = _hex_bytes("".join(t for t in tokens[:dlc] if len(t) == 2) if dlc else "")
    if data is None or len(data) != dlc:
        return None
    return _message(
        m["ts"], m["chan"], m["id"], data, dlc=dlc, remote=False, fd=fd, fd_flags=0, is_rx=True
    )


def parse_line(line: str) -> can.Message | None:
    """The frame a candump line holds (log or screen format), None for any other line."""
    text = line.strip()
    if not text:
        return None
    m = _LOG_LINE.match(text)
    if m is not None:
        return _parse_log(m)
    m = _SCREEN_LINE.match(text)
    if m is not None:
        return _parse_screen(m)
    return None


@dataclass
class CandumpReader:
    """Frames of candump text, in order; lines that are no frame are skipped and counted.

    ``skipped_lines`` counts non-empty lines that are no frame (DROPCOUNT lines included),
    ``dropped_frames`` adds up what the ``candump -d`` DROPCOUNT lines report, and
    ``first_skipped`` keeps ``(line number, text)`` of the first few for messages.
    """

    lines: Iterable[str]
    skipped_lines: int = 0
    dropcount_lines: int = 0
    dropped_frames: int = 0
    frames: int = 0
    first_skipped: list[tuple[int, str]] = field(default_factory=list)

    def __iter__(self) -> Iterator[can.Message]:
        for lineno, line in enumerate(self.lines, 1):
            msg = parse_line(line)
            if msg is not None:
                self.frames += 1
                yield msg
                continue
            text = line.strip()
            if not text:
                continue
            self.skipped_lines += 1
            drop = _DROPCOUNT.match(text)
            if drop is not None:
                self.dropcount_lines += 1
                self.dropped_frames += int(drop["n"])
            if len(self.first_skipped) < 5:
                self.first_skipped.append((lineno, text[:80]))

    def describe_skipped(self) -> str:
        """One line on what was skipped (empty if nothing)."""
        if not self.skipped_lines:
            return ""
        text = f"{self.skipped_lines} line(s) that are no CAN frame skipped"
        if self.dropcount_lines:
            text += (
                f" ({self.dropcount_lines} DROPCOUNT lines: {self.dropped_frames} frames "
                "dropped by the kernel while recording)"
            )
        return text
