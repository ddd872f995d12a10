"""The import direction of docs/architecture.md, checked on the source (no module reaches around
a layer)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[2] / "semiactive"

BASE = {"config", "errors", "cli_args"}
ALLOWED: dict[str, set[str]] = {
    "standards": BASE | {"standards"},
    "control": BASE | {"control", "standards"},
    "firmware_interface": BASE | {"firmware_interface", "control"},
    "recording": BASE | {"recording", "firmware_interface"},
    "hil_sim": BASE | {"hil_sim", "control", "standards", "firmware_interface", "recording"},
    "daemon": BASE | {"daemon", "control", "firmware_interface", "recording"},
    "calibration": BASE
    | {"calibration", "control", "standards", "firmware_interface", "recording"},
    "analysis": BASE | {"analysis", "control", "standards"},
    # the batch layer above the vehicle: Dask, pyarrow (nothing below imports it)
    "campaign": BASE
    | {"campaign", "hil_sim", "control", "standards", "firmware_interface", "recording"},
}


def _layer_of(path: Path) -> str:
    rel = path.relative_to(PKG)
    return rel.parts[0].removesuffix(".py")


def _project_imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    found: set[str] = set()
    for node in ast.walk(tree):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module]
        for name in names:
            parts = name.split(".")
            if parts[0] == "semiactive" and len(parts) > 1:
                found.add(parts[1])
    return found


SOURCES = sorted(p for p in PKG.rglob("*.py") if _layer_of(p) in ALLOWED)


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(PKG)))
def test_imports_follow_the_layers(path: Path) -> None:
    layer = _layer_of(path)
    bad = _project_imports(path) - ALLOWED[layer]
    assert not bad, f"{path.relative_to(PKG)} ({layer}) imports {sorted(bad)}"


def test_the_checker_sees_a_violation(tmp_path: Path) -> None:
    src = tmp_path / "x.py"
    src.write_text("from semiactive.daemon import loop\nimport semiactive.hil_sim.vehicle\n")
    assert _project_imports(src) == {"daemon", "hil_sim"}
