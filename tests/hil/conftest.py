"""HIL suite fixtures (helpers in hilkit.py): the config, its DBC, and vcan0 for the vcan tier."""

from __future__ import annotations

import pytest
from hilkit import ROOT, VCAN

from semiactive.config import Config, load_config
from semiactive.firmware_interface.codec import Database, database_for


@pytest.fixture(scope="session")
def cfg() -> Config:
    return load_config(ROOT / "config" / "sts.yaml")


@pytest.fixture(scope="session")
def db(cfg: Config) -> Database:
    return database_for(cfg)


@pytest.fixture(scope="session")
def vcan0() -> str:
    """vcan0 usable here (created if missing and permitted), else the tier is skipped."""
    from semiactive.hil.vcan import ensure_vcan

    status = ensure_vcan(VCAN)
    if not status.ok:
        pytest.skip(
            f"vcan tier skipped: {status.reason}. On a kernel without SocketCAN run it in the "
            "QEMU guest: make test-vcan VCAN_RUNNER=../shared/tools/vcan-vm/run"
        )
    return VCAN
