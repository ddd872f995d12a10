"""atomic.py: whole-or-nothing writes that keep the replaced file's mode (0644 when new).

Why it matters: the daemon runs as a DynamicUser and reloads the calibration that root wrote
with ``semiactive calibrate fit``; a 0600 file (mkstemp's mode) made that reload fail.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from semiactive.calibration.atomic import NEW_FILE_MODE, OutputError, atomic_path
from semiactive.calibration.atomic import write_text_atomic as write


def _mode(p: Path) -> int:
    return stat.S_IMODE(p.stat().st_mode)


def test_new_file_is_0644_whatever_the_umask(tmp_path: Path) -> None:
    old = os.umask(0o077)
    try:
        out = write(tmp_path / "damper.yaml", "a: 1\n")
    finally:
        os.umask(old)
    assert _mode(out) == NEW_FILE_MODE == 0o644
    assert out.read_text() == "a: 1\n"


@pytest.mark.parametrize("mode", [0o640, 0o600, 0o664])
def test_replacing_keeps_the_old_files_mode(tmp_path: Path, mode: int) -> None:
    target = tmp_path / "damper.yaml"
    target.write_text("old\n")
    target.chmod(mode)
    write(target, "new\n")
    assert target.read_text() == "new\n" and _mode(target) == mode
    assert [p.name for p in tmp_path.iterdir()] == ["damper.yaml"]  # no temp file left


def test_a_body_that_replaces_the_temp_file_still_gets_the_mode(tmp_path: Path) -> None:
    # calibrate fit writes through save_damper_map, which itself renames a 0600 file onto tmp
    target = tmp_path / "damper.yaml"
    with atomic_path(target) as tmp:
        other = tmp_path / "other"
        other.write_text("x\n")
        other.chmod(0o600)
        os.replace(other, tmp)
    assert _mode(target) == 0o644 and target.read_text() == "x\n"


def test_a_failing_body_leaves_the_old_file_and_no_temp(tmp_path: Path) -> None:
    target = tmp_path / "damper.yaml"
    target.write_text("old\n")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("boom")
    assert target.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["damper.yaml"]


def test_missing_directory_is_a_one_line_error(tmp_path: Path) -> None:
    with pytest.raises(OutputError, match="does not exist"):
        write(tmp_path / "nope" / "damper.yaml", "x")
