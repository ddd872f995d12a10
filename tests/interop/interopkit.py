"""Interop tier helpers (fixtures: conftest.py): the npm clients, the scripts here, the CLI."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent

NPM_PACKAGES = [
    "@mcap/core@^2",
    "@mcap/support@^1",
    "@mcap/nodejs@^1",
    "protobufjs@^8",
    "@foxglove/ws-protocol@^0.8",
    "ws@^8",
]
"""The npm clients (major versions pinned: a new major is a new client to check)."""
NPM_TIMEOUT_S = 300.0
DECODED = ["AMPLIFIER_STATUS", "WHEEL_LOAD", "VEHICLE_SPEED", "CONTROLLER_STATUS"]
"""The messages the interop logs and live view also carry decoded (/can/decoded/*)."""


def install_node_clients(d: Path) -> Path:
    """``npm install`` the clients into ``d`` (from the registry); returns ``d``."""
    for tool in ("node", "npm"):
        if shutil.which(tool) is None:
            pytest.fail(f"the interop tier needs {tool} (Node.js >= 18) on PATH")
    (d / "package.json").write_text('{"name": "semiactive-interop", "private": true}\n')
    proc = subprocess.run(
        ["npm", "install", "--no-audit", "--no-fund", "--loglevel=error", *NPM_PACKAGES],
        cwd=d,
        capture_output=True,
        text=True,
        timeout=NPM_TIMEOUT_S,
    )
    if proc.returncode != 0:
        pytest.fail(f"npm install failed: {proc.stderr.strip()[-2000:]}")
    return d


def run_node(node_dir: Path, script: str, *args: str, timeout: float = 120.0) -> str:
    """Run one of the scripts here with the clients of ``node_dir``; its stdout."""
    proc = subprocess.run(
        ["node", str(HERE / script), *args],
        env={**os.environ, "INTEROP_NODE_DIR": str(node_dir)},
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert proc.returncode == 0, f"{script} {' '.join(args)}: {proc.stderr.strip()[-3000:]}"
    return proc.stdout


def semiactive(*args: str, timeout: float = 300.0) -> subprocess.CompletedProcess[str]:
    """The CLI as a user runs it (this checkout's package)."""
    return subprocess.run(
        [sys.executable, "-m", "semiactive.cli", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
