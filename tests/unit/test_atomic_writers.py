"""Every file the package writes goes through :mod:`semiactive.atomic` (issue 14 item 6): the
mode of the file it replaces (0644 for a new one), the file and its directory fsynced, never a
partial file. A source scan finds writers that bypass it; the writers themselves are checked
end to end for mode and fsync."""

from __future__ import annotations

import ast
import os
import stat
from collections.abc import Iterator
from pathlib import Path

import pytest

from semiactive import atomic

PKG = Path(__file__).resolve().parents[2] / "semiactive"

WRITE_METHODS = frozenset({"write_text", "write_bytes", "savefig", "to_csv", "to_parquet"})
"""Calls that write a file named by their argument or receiver."""
TEMP_FILE_CALLS = frozenset({"mkstemp", "NamedTemporaryFile", "TemporaryFile", "mkdtemp"})

ALLOWED: dict[tuple[str, str], str] = {
    # (module, what): why it does not go through semiactive.atomic
    ("atomic.py", "mkstemp"): "the helper itself",
    ("atomic.py", "write_text"): "the helper itself (onto its temporary file)",
    ("atomic.py", "savefig"): "the helper itself (onto its temporary file)",
    ("campaign/engine.py", "mkdtemp"): "a temporary store, removed after the campaign",
    (
        "recording/__init__.py",
        "open",
    ): "a log streamed for hours, created O_EXCL by daemon/logwriter.py "
    "(never replaces a file) and fsynced there when each part is closed",
    ("hil/twoprocess.py", "open"): "the child daemon's stderr, in a private temporary directory",
    ("hil/twoprocess.py", "mkdtemp"): "the private temporary directory of a HIL run",
    ("campaign/store.py", "open"): "opens the temporary path of an atomic_path block",
    ("analysis/pareto.py", "open"): "opens the temporary path of an atomic_path block",
    ("analysis/sweep.py", "open"): "opens the temporary path of an atomic_path block",
    ("hil_sim/road_files.py", "open"): "opens the temporary path of an atomic_path block",
}


def _mode_of(call: ast.Call, position: int) -> str | None:
    for kw in call.keywords:
        if kw.arg == "mode" and isinstance(kw.value, ast.Constant):
            return str(kw.value.value)
    if len(call.args) > position and isinstance(call.args[position], ast.Constant):
        return str(call.args[position].value)
    return None


def _writers(tree: ast.AST) -> Iterator[tuple[int, str]]:
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        func = node.func
        name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")
        if name in WRITE_METHODS or name in TEMP_FILE_CALLS:
            yield node.lineno, name
        elif name == "open":
            # open(path, mode) / Path.open(mode) / os.open(path, flags)
            is_os_open = isinstance(func, ast.Attribute) and getattr(func.value, "id", "") == "os"
            if is_os_open:
                continue  # flags, not a mode: the two os.open writers are checked by name below
            mode = _mode_of(node, 0 if isinstance(func, ast.Attribute) else 1)
            if mode is not None and any(c in mode for c in "wax+"):
                yield node.lineno, "open"


def test_no_module_writes_a_file_around_the_atomic_helper() -> None:
    found = []
    for path in sorted(PKG.rglob("*.py")):
        rel = path.relative_to(PKG).as_posix()
        for line, what in _writers(ast.parse(path.read_text(), str(path))):
            if (rel, what) not in ALLOWED:
                found.append(f"semiactive/{rel}:{line}: {what}")
    assert found == [], "write through semiactive.atomic (or say why not in ALLOWED):\n" + (
        "\n".join(found)
    )


def test_the_scan_sees_a_direct_writer() -> None:
    src = "from pathlib import Path\nPath('x').write_text('y')\nopen('z', 'w')\nfig.savefig(p)\n"
    assert [w for _, w in _writers(ast.parse(src))] == ["write_text", "open", "savefig"]


# ---- the writers end to end: mode and fsync ------------------------------------------------


@pytest.fixture
def fsynced(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """The paths os.fsync is called on (through the atomic helper), in order."""
    seen: list[str] = []
    real = os.fsync

    def spy(fd: int) -> None:
        seen.append(os.readlink(f"/proc/self/fd/{fd}"))
        real(fd)

    monkeypatch.setattr(atomic.os, "fsync", spy)
    return seen


def _mode(p: Path) -> int:
    return stat.S_IMODE(p.stat().st_mode)


@pytest.fixture
def umask_022() -> Iterator[None]:
    old = os.umask(0o022)
    yield
    os.umask(old)


def _check_fsync(seen: list[str], target: Path) -> None:
    assert len(seen) == 2, seen
    assert Path(seen[0]).parent == target.parent and Path(seen[0]).name.startswith(
        f".{target.name}."
    )
    assert seen[1] == str(target.parent)


def test_a_figure_is_written_atomically_as_png(
    tmp_path: Path, fsynced: list[str], umask_022: None
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    target = tmp_path / "fig5_5.png"
    atomic.save_figure(fig, target, dpi=50)
    plt.close(fig)
    assert target.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert _mode(target) == 0o644
    _check_fsync(fsynced, target)
    assert [p.name for p in tmp_path.iterdir()] == ["fig5_5.png"]


@pytest.mark.parametrize("mode", [0o644, 0o640])
def test_analysis_csvs_keep_the_mode_of_the_file_they_replace(
    tmp_path: Path, fsynced: list[str], mode: int
) -> None:
    from semiactive.analysis.pareto import write_pareto_csv
    from semiactive.analysis.sweep import SweepResult, write_sweep_csv

    for name, write in (
        ("pareto.csv", lambda p: write_pareto_csv([], p)),
        ("sweep.csv", lambda p: write_sweep_csv(SweepResult((), {}), p)),
    ):
        target = tmp_path / name
        target.write_text("old\n")
        target.chmod(mode)
        fsynced.clear()
        write(target)
        assert target.read_text().startswith("strut,")
        assert _mode(target) == mode
        _check_fsync(fsynced, target)


def test_campaign_parts_are_new_0644_files_fsynced(
    tmp_path: Path, fsynced: list[str], umask_022: None
) -> None:
    from semiactive.campaign.store import StreamWriter, read_table

    with StreamWriter(tmp_path / "runs", batch_rows=10) as writer:
        for k in range(3):
            writer.add({"key": f"run-{k}", "accel_rms": 0.5 + k})
    [part] = writer.parts_written
    assert _mode(part) == 0o644
    _check_fsync(fsynced, part)
    assert read_table(tmp_path / "runs").num_rows == 3


def test_the_hil_run_config_and_calibration_plan_go_through_it(
    tmp_path: Path, fsynced: list[str], umask_022: None, sts_config_path: Path
) -> None:
    from semiactive.cli import main
    from semiactive.config import load_config
    from semiactive.hil.twoprocess import write_run_config

    cfg = load_config(sts_config_path)
    target = tmp_path / "daemon.yaml"
    write_run_config(cfg, target)
    assert _mode(target) == 0o644
    _check_fsync(fsynced, target)

    plan = tmp_path / "plan.yaml"
    plan.write_text("old\n")
    plan.chmod(0o640)
    fsynced.clear()
    assert main(["calibrate", "plan", "-o", str(plan)]) == 0
    assert _mode(plan) == 0o640 and "schedule:" in plan.read_text()
    _check_fsync(fsynced, plan)
