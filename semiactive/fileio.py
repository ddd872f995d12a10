"""Reading files the daemon depends on: regular files only, never blocking on the open.

Why (issue 14 item 11): ``open()`` of a FIFO blocks until a writer appears, and a read from a
character device or a FIFO may never end. A SIGHUP reload of a damper map that had been
replaced by a FIFO blocked its executor thread in ``open()``; asyncio's shutdown then waited for
that thread and SIGTERM never completed. :func:`read_regular_text` opens with ``O_NONBLOCK``
(an open that cannot block: FIFOs open at once, without a writer), checks with ``fstat`` that
it is a regular file and only then reads, at most ``max_bytes`` of it.
"""

from __future__ import annotations

import os
import stat
from collections.abc import Callable
from pathlib import Path

from semiactive.errors import UserError

MAX_READ_BYTES = 4 * 1024 * 1024
"""Largest file :func:`read_regular_text` reads by default [bytes]: a damper map is a few
hundred kB (configs, scenarios and plans go through ``config.read_text`` with its 1 MiB)."""

_KINDS = {
    stat.S_IFIFO: "a FIFO",
    stat.S_IFCHR: "a character device",
    stat.S_IFBLK: "a block device",
    stat.S_IFSOCK: "a socket",
    stat.S_IFDIR: "a directory",
    stat.S_IFREG: "a regular file",
}


def file_kind(mode: int) -> str:
    """What an ``st_mode`` is, in words ("a FIFO", "a directory", ...)."""
    return _KINDS.get(stat.S_IFMT(mode), "not a regular file")


def stat_regular(
    path: str | Path,
    expected: str = "a regular file",
    error: type[UserError] = UserError,
    *,
    not_found: str = "file not found",
) -> os.stat_result:
    """``os.stat`` of ``path`` if it is a regular file, else a one-line ``error`` naming what it
    is. For readers that open the file themselves (cantools, mmap): ``stat`` never opens, so
    it never blocks on a FIFO, and a device is named as one instead of "empty file" or "not
    found" (issue 25 item 9)."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise error(f"{path}: {not_found}") from None
    except (OSError, ValueError) as exc:
        raise error(f"{path}: cannot read: {getattr(exc, 'strerror', None) or exc}") from None
    if stat.S_ISDIR(st.st_mode):
        raise error(f"{path}: is a directory, expected {expected}")
    if not stat.S_ISREG(st.st_mode):
        raise error(f"{path}: is {file_kind(st.st_mode)}, expected {expected} (a regular file)")
    return st


def _limit(max_bytes: int, expected: str) -> str:
    size = f"{max_bytes / 2**20:g} MiB" if max_bytes >= 2**20 else f"{max_bytes} bytes"
    return f"the {size} limit for {expected}"


def read_regular_bytes(
    path: str | Path,
    expected: str = "a regular file",
    error: type[UserError] = UserError,
    *,
    max_bytes: int = MAX_READ_BYTES,
    check: Callable[[os.stat_result], None] | None = None,
    not_found: str = "file not found",
) -> bytes:
    """The contents of the regular file ``path``; anything else is a one-line ``error``.

    The open never blocks (``O_NONBLOCK``; symlinks are followed, so a link to a FIFO is a
    FIFO), a file that is not regular is refused before any read, and a file larger than
    ``max_bytes`` is refused instead of read. ``check`` sees the open file's ``fstat`` before
    any read (the key store refuses a key others may read); ``not_found`` is the message of a
    missing file.
    """
    p = Path(path)
    flags = os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_NOCTTY", 0)
    try:
        fd = os.open(p, flags)
    except FileNotFoundError:
        raise error(f"{p}: {not_found}") from None
    except IsADirectoryError:
        raise error(f"{p}: is a directory, expected {expected}") from None
    except OSError as exc:
        raise error(f"{p}: cannot read: {exc.strerror or exc}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise error(f"{p}: is {file_kind(st.st_mode)}, expected {expected} (a regular file)")
        if st.st_size > max_bytes:
            raise error(f"{p}: {st.st_size} bytes, larger than {_limit(max_bytes, expected)}")
        if check is not None:
            check(st)
        chunks: list[bytes] = []
        total = 0
        while True:
            # a regular file never blocks; the O_NONBLOCK flag does not matter for the reads
            chunk = os.read(fd, 1 << 20)
            if not chunk:
                break
            total += len(chunk)
            if total > max_bytes:  # grew while being read
                raise error(f"{p}: larger than {_limit(max_bytes, expected)}")
            chunks.append(chunk)
    except OSError as exc:
        raise error(f"{p}: cannot read: {exc.strerror or exc}") from None
    finally:
        os.close(fd)
    return b"".join(chunks)


def read_regular_text(
    path: str | Path,
    expected: str = "a regular file",
    error: type[UserError] = UserError,
    *,
    max_bytes: int = MAX_READ_BYTES,
) -> str:
    """:func:`read_regular_bytes` decoded as UTF-8 (a decoding error is ``error`` too)."""
    data = read_regular_bytes(path, expected, error, max_bytes=max_bytes)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(
            f"{path}: not UTF-8 text (byte {exc.start}: {data[exc.start : exc.start + 1]!r}), "
            f"expected {expected}"
        ) from None
