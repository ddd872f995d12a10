"""Is there a SocketCAN interface to run on? Detected for real: a raw CAN socket bound to it.

The vcan tier of the HIL suite and ``hil demo`` ask :func:`socketcan_status`. It opens an
``AF_CAN``/``CAN_RAW`` socket (fails with errno 97 on a kernel without SocketCAN) and binds it to
the interface (fails when the interface does not exist). :func:`ensure_vcan` creates a missing
``vcan`` interface with ``ip link`` where that is permitted (root, vcan module available).
Nothing here pretends: when the answer is no, the reason says why.
"""

from __future__ import annotations

import shutil
import socket
import subprocess
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class SocketCanStatus:
    """Whether ``channel`` can be used, and the reason when it cannot."""

    channel: str
    ok: bool
    reason: str = ""

    def describe(self) -> str:
        return f"SocketCAN {self.channel}: " + ("available" if self.ok else self.reason)


def _af_can_socket() -> socket.socket:
    af_can = getattr(socket, "AF_CAN", None)
    can_raw = getattr(socket, "CAN_RAW", None)
    if af_can is None or can_raw is None:
        raise OSError(0, "this Python has no AF_CAN support (not Linux)")
    return socket.socket(af_can, socket.SOCK_RAW, can_raw)


def socketcan_status(channel: str = "vcan0") -> SocketCanStatus:
    """Try a raw CAN socket on ``channel``: ok, or why not (no AF_CAN, no such interface)."""
    try:
        sock = _af_can_socket()
    except OSError as exc:
        why = exc.strerror or str(exc)
        return SocketCanStatus(
            channel,
            False,
            f"this kernel has no SocketCAN (socket(AF_CAN, SOCK_RAW, CAN_RAW) failed: {why}"
            + (f", errno {exc.errno}" if exc.errno else "")
            + ")",
        )
    try:
        sock.bind((channel,))
    except OSError as exc:
        return SocketCanStatus(
            channel, False, f"cannot bind a CAN socket to {channel}: {exc.strerror or exc}"
        )
    finally:
        sock.close()
    return SocketCanStatus(channel, True)


def ensure_vcan(channel: str = "vcan0") -> SocketCanStatus:
    """:func:`socketcan_status`, creating ``channel`` as a vcan interface if it is missing.

    Creation needs AF_CAN, the ``ip`` tool and the right to add links (root); any failure is
    reported in the returned reason, never raised.
    """
    status = socketcan_status(channel)
    if status.ok or "no SocketCAN" in status.reason:
        return status
    ip = shutil.which("ip")
    if ip is None:
        return SocketCanStatus(channel, False, f"{status.reason}; no 'ip' tool to create it")
    for cmd in (
        [ip, "link", "add", "dev", channel, "type", "vcan"],
        [ip, "link", "set", "up", channel],
    ):
        try:
            done = subprocess.run(cmd, capture_output=True, text=True, timeout=10, check=False)
        except (OSError, subprocess.TimeoutExpired) as exc:
            return SocketCanStatus(channel, False, f"{status.reason}; {' '.join(cmd)}: {exc}")
        if done.returncode != 0 and "File exists" not in done.stderr:
            err = done.stderr.strip() or f"exit {done.returncode}"
            return SocketCanStatus(
                channel, False, f"{status.reason}; could not create it ({' '.join(cmd)}: {err})"
            )
    return socketcan_status(channel)
