"""CLI of semiactive.calibration (filled in by its issue)."""

from __future__ import annotations

import argparse
from typing import Any


def register(sub: Any) -> None:
    """Add this layer's subcommands to the top-level parser (none yet)."""
    _ = (sub, argparse)
