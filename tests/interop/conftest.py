"""The interop tier (marker ``interop``, ``make test-interop``): the logs and the live view read
by the clients other tools use, installed from their registries into a throw-away directory.

npm: ``@mcap/core`` (``McapIndexedReader``, what the Foxglove app reads an indexed file with),
``@mcap/support`` (its decompression handlers and Protobuf descriptors), ``@mcap/nodejs`` (file
access), ``protobufjs``, ``@foxglove/ws-protocol`` (the WebSocket client) and ``ws`` (its
socket on Node). PyPI: ``mcap`` and ``mcap-protobuf-support`` (dependencies of the package).
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from interopkit import DECODED, ROOT, install_node_clients, semiactive


@pytest.fixture(scope="session")
def node_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A directory with the npm clients installed: ``$INTEROP_NODE_DIR`` if set, else a fresh
    throw-away one (``npm install`` from the registry)."""
    given = os.environ.get("INTEROP_NODE_DIR")
    if given:
        return Path(given)
    return install_node_clients(tmp_path_factory.mktemp("node-clients"))


@pytest.fixture(scope="session")
def drive_logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Two short daemon recordings of the bump scenario on the virtual bus (``semiactive hil
    run``, adaptive controller, the decoded channels of DECODED on): ``lockstep``
    (SYNC-triggered) and ``realtime`` (the daemon on its own timer, as ``semiactive run`` on a
    vehicle)."""
    # the shipped config with decoded channels on (what Foxglove plots without a DBC)
    text = (ROOT / "config" / "sts.yaml").read_text()
    assert "\nlogging:\n" in text
    cfg = tmp_path_factory.mktemp("config") / "sts-decoded.yaml"
    cfg.write_text(text.replace("\nlogging:\n", f"\nlogging:\n  decoded: [{', '.join(DECODED)}]\n"))
    logs = {}
    for kind, extra in (("lockstep", ["--lockstep"]), ("realtime", [])):
        out = tmp_path_factory.mktemp(f"hil-{kind}")
        proc = semiactive(
            "hil", "run", "--config", str(cfg), "--scenario", "bump",
            "--controllers", "adaptive", "--duration", "1", "--no-plots", "--out", str(out),
            *extra,
        )  # fmt: skip
        assert proc.returncode == 0, proc.stderr
        [log] = sorted(out.rglob("*.mcap"))
        logs[kind] = log
    return logs
