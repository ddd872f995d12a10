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

And an output never replaces an input (issue 14 item 7: ``calibrate fit in.mcap -o in.mcap
--force`` replaced the recording with YAML): :func:`refuse_overwriting_inputs` checks a
command's outputs against its inputs before any work (same file by device and inode, so also
through symlinks and hard links), and while :func:`protect_inputs` is active (``semiactive``'s
``main`` wraps every command in it) :func:`atomic_path` refuses to write over any of them,
which covers the files a command writes into an output directory too.

Nor does an output ever replace a file that is not a regular one (issue 25 item 1: ``calibrate
plan -o X`` with X a character device or a FIFO replaced it with a regular file, and run as root
``-o /dev/null`` would have replaced the system's ``/dev/null``): :func:`atomic_path` refuses
an existing target that is a device node, a FIFO or a socket (also through a symlink), and
``cli.main`` checks every output option the same way before any work
(:func:`refuse_special_outputs`).
"""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

from semiactive.errors import UserError
from semiactive.fileio import file_kind

NEW_FILE_MODE = 0o644
"""Mode of a file that did not exist before (readable by the service user)."""


class OutputError(UserError):
    """An output file cannot be written (missing directory, permissions, ...)."""


class OutputIsInputError(OutputError):
    """An output names a file the command reads."""


_protected: dict[tuple[int, int], Path] = {}
"""(st_dev, st_ino) -> the input path as given, while :func:`protect_inputs` is active."""


def _identity(path: Path) -> tuple[int, int] | None:
    try:
        st = path.stat()  # follows symlinks: a link to an input is that input
    except (OSError, ValueError):
        return None
    if stat.S_ISDIR(st.st_mode):
        return None  # a directory input (a results directory) may also receive outputs
    return (st.st_dev, st.st_ino)


def input_paths(values: Iterable[object]) -> list[Path]:
    """The file paths among command-line values (str, Path or lists of them); ``builtin:``
    references, ``-`` and None are no files."""
    out: list[Path] = []
    for v in values:
        if v is None:
            continue
        if isinstance(v, list | tuple):
            out.extend(input_paths(v))
            continue
        if not isinstance(v, str | os.PathLike):
            continue  # numbers, flags: no file names
        text = os.fspath(v)
        if not text or text == "-" or text.startswith("builtin:"):
            continue
        out.append(Path(text))
    return out


class OutputNotRegularError(OutputError):
    """An output names an existing device node, FIFO or socket."""


def refuse_special_target(target: str | Path) -> None:
    """Raise :class:`OutputNotRegularError` if ``target`` exists and is neither a regular file
    nor a directory (a directory is an output directory's business). Symlinks are followed:
    a link to ``/dev/null`` is ``/dev/null``."""
    try:
        st = os.stat(target)
    except (OSError, ValueError):
        return  # missing (a new file) or unreadable: the write itself says why
    if stat.S_ISREG(st.st_mode) or stat.S_ISDIR(st.st_mode):
        return
    raise OutputNotRegularError(
        f"{target}: is {file_kind(st.st_mode)}; refusing to replace a file that is not a "
        f"regular file, choose another path"
    )


def refuse_special_outputs(outputs: Iterable[object]) -> None:
    """:func:`refuse_special_target` for every path among a command's output values."""
    for out in input_paths(outputs):
        refuse_special_target(out)


def _refusal(output: Path, inp: Path) -> OutputIsInputError:
    how = "" if output == inp else " (the same file: a link or another name of it)"
    return OutputIsInputError(
        f"{output}: is the input {inp}{how}; refusing to overwrite an input, choose another output"
    )


def refuse_overwriting_inputs(outputs: Iterable[object], inputs: Iterable[object]) -> None:
    """Raise :class:`OutputIsInputError` if an output is the same file as an input (device and
    inode: also through symlinks and hard links). Outputs that do not exist yet are new files."""
    ins = [(p, _identity(p)) for p in input_paths(inputs)]
    for out in input_paths(outputs):
        ident = _identity(out)
        if ident is None:
            continue
        for inp, inp_ident in ins:
            if inp_ident == ident:
                raise _refusal(out, inp)


@contextlib.contextmanager
def protect_inputs(inputs: Iterable[object]) -> Iterator[None]:
    """While active, :func:`atomic_path` refuses every target that is one of ``inputs``."""
    added = []
    for p in input_paths(inputs):
        ident = _identity(p)
        if ident is not None and ident not in _protected:
            _protected[ident] = p
            added.append(ident)
    try:
        yield
    finally:
        for ident in added:
            _protected.pop(ident, None)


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
    refuse_special_target(target)
    ident = _identity(target)
    if ident is not None and ident in _protected:
        raise _refusal(target, _protected[ident])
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


def save_figure(fig: Any, target: str | Path, **savefig_kw: Any) -> Path:
    """``fig.savefig`` onto ``target`` atomically; the format comes from ``target``'s suffix
    (the temporary file's is ``.tmp``, which matplotlib would not know)."""
    path = Path(target)
    fmt = path.suffix.lstrip(".").lower() or "png"
    return write_with(path, lambda tmp: fig.savefig(tmp, format=fmt, **savefig_kw))
