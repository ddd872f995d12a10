"""Regenerate tests/data/replay_lockstep.mcap: a short lockstep HIL recording for the replay test.

The daemon (adaptive controller, the shipped config) drives the simulated full car through the
first 0.8 s of scenarios/faults/dropout.yaml (ISO 8608 class B road, the IMU frames missing for
50 ms at 0.5 s, so the log holds FAILSAFE and the recovery too) on python-can's virtual bus in
lockstep (trigger: sync). The daemon stores its effective config,
damper map and DBC in the log's metadata, which is what ``semiactive replay`` runs with.

    .venv/bin/python tests/data/make_replay_log.py
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

from semiactive.config import builtin_config_path, load_config
from semiactive.hil.inprocess import run_virtual
from semiactive.hil_sim.node_cli import shortened
from semiactive.hil_sim.scenario import load_scenario

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
TARGET = HERE / "replay_lockstep.mcap"
DURATION_S = 0.8
"""The first 0.8 s: 800 cycles at 1 kHz, the IMU dropout at 0.5 s and the recovery after it."""


def main() -> int:
    cfg = load_config(builtin_config_path())
    scenario = shortened(load_scenario(ROOT / "scenarios" / "faults" / "dropout.yaml"), DURATION_S)
    with tempfile.TemporaryDirectory() as tmp:
        run = run_virtual(cfg, scenario, "adaptive", Path(tmp), lockstep=True)
        (log,) = run.log_files
        shutil.copyfile(log, TARGET)
    print(f"wrote {TARGET} ({TARGET.stat().st_size} bytes, {run.daemon['cycles']} cycles)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
