"""Write output files whole or not at all: a temp file in the target directory, then os.replace.

A failed check, a bad input or a crash half-way never leaves a partial calibration, plan or plot
behind, and never clobbers the previous good file.

The replacement keeps the mode of the file it replaces (``0644`` for a new file), not the
``0600`` of :func:`tempfile.mkstemp`: a calibration written by root must stay readable by the
daemon's unprivileged (``DynamicUser=``) service, which reloads it on SIGHUP. The data and the
rename are fsynced, so a power cut leaves the old file or the new one, never an empty one.
"""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

from semiactive.errors import UserError

NEW_FILE_MODE = 0o644
"""Mode of a file that did not exist before (readable by the service user)."""


class OutputError(UserError):
    """An output file cannot be written (missing directory, permissions, ...)."""


def _target_mode(target: Path) -> int:
    try:
        return stat.S_IMODE(target.stat().st_mode)
    except FileNotFoundError:
        return NEW_FILE_MODE


def _fsync_path(path: Path, directory: bool = False) -> None:
    fd = os.open(path, os.O_RDONLY | (os.O_DIRECTORY if directory else 0))
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(target: str | Path) -> Iterator[Path]:
    """Yield a temporary path next to ``target``; on success it replaces ``target`` atomically.

    The body may write the temporary path any way it likes (even replace it). Then it gets the
    mode of the file it replaces (``0644`` if there was none), is fsynced and renamed onto
    ``target``, and the directory is fsynced. If the body raises, the temporary file is removed
    and ``target`` is untouched.
    """
    target = Path(target)
    directory = target.parent if str(target.parent) else Path(".")
    if not directory.is_dir():
        raise OutputError(f"{target}: directory {directory} does not exist")
    if target.is_dir():
        raise OutputError(f"{target}: is a directory, expected a file name")
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=directory)
    except OSError as exc:
        raise OutputError(f"{target}: cannot write in {directory}: {exc.strerror}") from None
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        os.chmod(tmp, _target_mode(target))
        _fsync_path(tmp)
        os.replace(tmp, target)
        _fsync_path(directory, directory=True)
    except OSError as exc:
        raise OutputError(f"{target}: cannot write: {exc.strerror or exc}") from None
    finally:
        tmp.unlink(missing_ok=True)


def write_text_atomic(target: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``target`` atomically; returns ``target``."""
    with atomic_path(target) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(target)


def write_with(target: str | Path, writer: Callable[[Path], object]) -> Path:
    """Call ``writer(temp_path)`` and move its result onto ``target`` atomically."""
    with atomic_path(target) as tmp:
        writer(tmp)
    return Path(target)
