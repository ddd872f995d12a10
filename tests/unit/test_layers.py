"""The import direction of docs/architecture.md, checked on the source (no module reaches around
a layer).

``ALLOWED`` is the set of edges that exist, no wider: a layer that starts to import another one
extends it here (and docs/architecture.md), so the picture stays true. Every module of the
package belongs to a declared layer, and so does ``bench/``. Relative imports count like
absolute ones. ``control`` (pure: numbers in, numbers out) may in addition not import the
standard-library or third-party modules of time, I/O and concurrency.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PKG = ROOT / "semiactive"
BENCH = ROOT / "bench"

BASE = {"config", "errors"}
CLI = BASE | {"cli_args"}
"""The base of a layer that has subcommands (the shared argparse number types)."""

ALLOWED: dict[str, set[str]] = {
    # the base: the package (its version), typed settings and the error type
    "__init__": set(),
    "errors": set(),
    "config": {"errors", "fileio"},
    "cli_args": {"errors"},
    "cli": {"atomic", "errors"},
    "atomic": {"errors", "fileio"},
    "fileio": {"errors"},
    "standards": {"errors"},
    # control may use standards (docs/architecture.md; e.g. road models in an estimator)
    "control": BASE | {"standards"},
    # its `dbc` subcommands use the shared number types (cli_args)
    "firmware_interface": CLI | {"candump", "fileio"},
    "candump": set(),
    "recording": {"candump", "errors", "fileio"},
    # the SecOC key from a file or a systemd credential (docs/security.md)
    "keystore": BASE | {"fileio", "firmware_interface"},
    "damper_file": {"atomic", "config", "control", "fileio"},
    # hil_sim: the clipped-optimal reference takes its design weight from analysis.ride_bound
    "hil_sim": CLI
    | {
        "analysis",
        "atomic",
        "control",
        "damper_file",
        "firmware_interface",
        "keystore",
        "standards",
    },
    "daemon": CLI
    | {"atomic", "control", "damper_file", "fileio", "firmware_interface", "keystore", "recording"},
    "calibration": CLI | {"atomic", "control", "damper_file", "firmware_interface", "recording"},
    # the ride bound designs the LQR with control.controllers.lqr_gain (one design for the
    # bound and the simulator's clipped-optimal reference)
    "analysis": CLI | {"atomic", "control", "damper_file", "standards"},
    "hil": CLI | {"atomic", "daemon", "firmware_interface", "hil_sim", "recording"},
    # replay and the log tools: the daemon's cycle code on recorded frames
    "logtools": BASE | {"atomic", "candump", "daemon", "fileio", "recording"},
    # the batch layer above the vehicle: Dask, pyarrow (nothing below imports it)
    "campaign": CLI | {"atomic", "control", "hil_sim"},
    "bench": {
        "analysis",
        "campaign",
        "config",
        "control",
        "daemon",
        "damper_file",
        "firmware_interface",
        "hil",
        "hil_sim",
        "recording",
    },
}

# Edges ALLOWED keeps although no module uses them today (a rule of docs/architecture.md).
KEPT_UNUSED: set[tuple[str, str]] = set()

CONTROL_FORBIDDEN = frozenset(
    {"asyncio", "time", "socket", "can", "os", "tempfile", "threading", "subprocess", "yaml"}
)
"""What ``control`` may not import: clocks, I/O, concurrency and file formats stay outside."""


def _layer_of(path: Path) -> str:
    if path.is_relative_to(BENCH):
        return "bench"
    return path.relative_to(PKG).parts[0].removesuffix(".py")


def _package_of(path: Path) -> list[str]:
    """The dotted package a module's relative imports start from."""
    if path.is_relative_to(BENCH):
        return []
    parts = list(path.relative_to(PKG.parent).with_suffix("").parts)
    return parts if path.name == "__init__.py" else parts[:-1]


def _imports(path: Path) -> set[str]:
    """Every module ``path`` imports (absolute names; relative imports resolved)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level == 0:
                assert node.module is not None
                found.add(node.module)
                continue
            package = _package_of(path)
            base = package[: len(package) - (node.level - 1)] if node.level > 1 else package
            if node.module:
                found.add(".".join([*base, node.module]))
            else:  # from . import x, y: each name may be a module
                found.update(".".join([*base, a.name]) for a in node.names)
    return found


def _project_imports(path: Path) -> set[str]:
    """The layers (``semiactive.X``) ``path`` imports, its own layer excluded."""
    layers = set()
    for name in _imports(path):
        parts = name.split(".")
        if parts[0] == "semiactive" and len(parts) > 1:
            layers.add(parts[1])
    return layers - {_layer_of(path)}


SOURCES = sorted([*PKG.rglob("*.py"), *BENCH.glob("*.py")])


def _id(p: Path) -> str:
    return str(p.relative_to(ROOT))


@pytest.mark.parametrize("path", SOURCES, ids=_id)
def test_imports_follow_the_layers(path: Path) -> None:
    layer = _layer_of(path)
    assert layer in ALLOWED, f"{_id(path)}: layer {layer!r} is not declared in ALLOWED"
    bad = _project_imports(path) - ALLOWED[layer]
    assert not bad, f"{_id(path)} ({layer}) imports {sorted(bad)}"


@pytest.mark.parametrize("path", [p for p in SOURCES if _layer_of(p) == "control"], ids=_id)
def test_control_does_no_io_and_reads_no_clock(path: Path) -> None:
    tops = {name.split(".")[0] for name in _imports(path)}
    bad = tops & CONTROL_FORBIDDEN
    assert not bad, f"{_id(path)} (control, pure) imports {sorted(bad)}"


def test_allowed_is_no_wider_than_the_imports() -> None:
    used: dict[str, set[str]] = {layer: set() for layer in ALLOWED}
    for path in SOURCES:
        used[_layer_of(path)] |= _project_imports(path)
    unused = {
        (layer, dep)
        for layer, deps in ALLOWED.items()
        for dep in deps - used[layer]
        if (layer, dep) not in KEPT_UNUSED
    }
    assert not unused, f"ALLOWED edges no module uses (narrow them): {sorted(unused)}"


def test_the_checker_sees_a_violation(tmp_path: Path) -> None:
    src = tmp_path / "x.py"
    src.write_text(
        "from semiactive.daemon import loop\nimport semiactive.hil_sim.vehicle\nimport os\n"
    )
    assert _imports(src) == {"semiactive.daemon", "semiactive.hil_sim.vehicle", "os"}


def test_the_checker_counts_relative_imports(monkeypatch: pytest.MonkeyPatch) -> None:
    # a module at semiactive/control/x.py: "from ..daemon import bus" reaches the daemon
    fake = PKG / "control" / "x.py"
    code = "from ..daemon import bus\nfrom . import filters\nfrom .estimator import Position\n"
    monkeypatch.setattr(Path, "read_text", lambda self, *a, **k: code)
    assert _imports(fake) == {
        "semiactive.daemon",
        "semiactive.control.filters",
        "semiactive.control.estimator",
    }
    assert _project_imports(fake) == {"daemon"}
