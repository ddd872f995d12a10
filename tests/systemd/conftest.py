"""The systemd tier (marker ``systemd``, ``make test-systemd``): skipped, with the reason, where
systemd is not PID 1 or no vcan device can be created; prints its figures at the end."""

from __future__ import annotations

import json
import time
from typing import Any

import pytest
from sdkit import FIGURES, ROOT, why_not_here


@pytest.fixture(scope="session")
def systemd_host() -> None:
    reason = why_not_here()
    if reason is not None:
        pytest.skip(
            f"systemd tier skipped: {reason}. On a machine without SocketCAN or with another "
            "init run it in the QEMU guest: make test-systemd SYSTEMD_RUNNER=../shared/tools/"
            "vcan-vm/run"
        )


_T0 = time.monotonic()


def pytest_terminal_summary(terminalreporter: Any) -> None:
    if FIGURES.rows:
        wall = time.monotonic() - _T0
        FIGURES.add(
            "tier wall time",
            round(wall, 1),
            f"{wall:.0f} s",
            "pytest session, guest boot not included",
        )
    table = FIGURES.table()
    if not table:
        return
    terminalreporter.section("systemd tier: measured figures")
    terminalreporter.write_line(table)
    out = ROOT / "systemd-out"
    out.mkdir(exist_ok=True)
    (out / "figures.json").write_text(json.dumps(FIGURES.data, indent=2) + "\n")
    (out / "figures.txt").write_text(table + "\n")
    terminalreporter.write_line(f"(also in {out}/figures.json and figures.txt)")
