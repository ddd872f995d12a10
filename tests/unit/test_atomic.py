"""The one atomic-write helper: whole file or nothing, the replaced file's mode (0644 for a new
one), the file and its directory fsynced (issue 14 item 6, issue 16 item 4)."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from semiactive import atomic
from semiactive.atomic import NEW_FILE_MODE, OutputError, write_text_atomic, write_with


def _mode(p: Path) -> int:
    return stat.S_IMODE(p.stat().st_mode)


def test_a_new_file_is_0644_whatever_the_umask(tmp_path: Path) -> None:
    old = os.umask(0o077)
    try:
        out = write_text_atomic(tmp_path / "new.yaml", "a: 1\n")
    finally:
        os.umask(old)
    assert out.read_text() == "a: 1\n"
    assert _mode(out) == NEW_FILE_MODE == 0o644


@pytest.mark.parametrize("mode", [0o600, 0o640, 0o664])
def test_a_replaced_file_keeps_its_mode(tmp_path: Path, mode: int) -> None:
    target = tmp_path / "damper.yaml"
    target.write_text("old")
    target.chmod(mode)
    write_text_atomic(target, "new")
    assert target.read_text() == "new"
    assert _mode(target) == mode


def test_file_and_directory_are_fsynced(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    synced: list[str] = []
    real_fsync = os.fsync

    def spy(fd: int) -> None:
        synced.append(os.readlink(f"/proc/self/fd/{fd}"))
        real_fsync(fd)

    monkeypatch.setattr(atomic.os, "fsync", spy)
    target = tmp_path / "plan.yaml"
    write_with(target, lambda p: p.write_text("x"))
    assert len(synced) == 2
    assert Path(synced[0]).parent == tmp_path and Path(synced[0]).name.startswith(".plan.yaml.")
    assert synced[1] == str(tmp_path)


def test_a_failing_writer_leaves_the_old_file_and_no_temp(tmp_path: Path) -> None:
    target = tmp_path / "out.png"
    target.write_text("good")

    def broken(p: Path) -> None:
        p.write_text("half")
        raise RuntimeError("plot failed")

    with pytest.raises(RuntimeError, match="plot failed"):
        write_with(target, broken)
    assert target.read_text() == "good"
    assert [p.name for p in tmp_path.iterdir()] == ["out.png"]


def test_bad_targets_are_one_line_errors(tmp_path: Path) -> None:
    with pytest.raises(OutputError, match="does not exist"):
        write_text_atomic(tmp_path / "nowhere" / "x.yaml", "")
    with pytest.raises(OutputError, match="is a directory"):
        write_text_atomic(tmp_path, "")


def test_a_body_that_replaces_the_temp_file_still_gets_the_mode(tmp_path: Path) -> None:
    # calibrate fit writes through save_damper_map, which itself renames a 0600 file onto tmp
    target = tmp_path / "damper.yaml"
    with atomic.atomic_path(target) as tmp:
        other = tmp_path / "other"
        other.write_text("x\n")
        other.chmod(0o600)
        os.replace(other, tmp)
    assert stat.S_IMODE(target.stat().st_mode) == NEW_FILE_MODE
    assert target.read_text() == "x\n"
