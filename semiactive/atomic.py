"""Write output files whole or not at all: a temp file in the target directory, then os.replace.

The one atomic-write helper of the project (calibrations, plans, plots, the built-in map). A
failed check, a bad input or a crash half-way never leaves a partial file behind and never
clobbers the previous good one.

Two details matter on the vehicle (issue 14 item 6, issue 16 item 4):

* mode: ``mkstemp`` creates the temp file 0600, so a calibration written by root would replace
  a 0644 file with one the service's DynamicUser cannot read. The new file gets the mode of the
  file it replaces, or :data:`NEW_FILE_MODE` (0644) when there was none.
* durability: the file is fsynced before the rename and its directory after it, so a power cut
  right after a write leaves either the old or the new file, never an empty one.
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


def _fsync_path(path: Path, *, directory: bool = False) -> None:
    flags = os.O_RDONLY | (getattr(os, "O_DIRECTORY", 0) if directory else 0)
    fd = os.open(path, flags)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(target: str | Path) -> Iterator[Path]:
    """Yield a temporary path next to ``target``; on success it replaces ``target`` atomically
    (mode of the replaced file or 0644, file and directory fsynced).

    If the body raises, the temporary file is removed and ``target`` is untouched.
    """
    target = Path(target)
    directory = target.parent if str(target.parent) else Path(".")
    if not directory.is_dir():
        raise OutputError(f"{target}: directory {directory} does not exist")
    if target.is_dir():
        raise OutputError(f"{target}: is a directory, expected a file name")
    try:
        mode = stat.S_IMODE(target.stat().st_mode)
    except FileNotFoundError:
        mode = NEW_FILE_MODE
    except OSError as exc:
        raise OutputError(f"{target}: cannot write: {exc.strerror or exc}") from None
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=directory)
    except OSError as exc:
        raise OutputError(f"{target}: cannot write in {directory}: {exc.strerror}") from None
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        os.chmod(tmp, mode)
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
