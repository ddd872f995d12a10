"""Shared fixtures: paths of the shipped files."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def repo_root() -> Path:
    return ROOT


@pytest.fixture
def sts_config_path() -> Path:
    return ROOT / "config" / "sts.yaml"
