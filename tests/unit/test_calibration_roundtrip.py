"""Round trip of thesis section 5.3: the simulated full car runs the calibration plan (pitching
at each current, noisy sensors, frames at the DBC rates in an MCAP like the daemon's), the CLI
fits a map, and the map matches the simulator's true damper (MRDamperCharacteristic) and drives
the adaptive controller as well as the true map does.

The plan is shorter than the CLI default (4 currents x 10 s instead of 11 x 20 s) to keep the
test at tens of seconds; the harshness cycle of the simulated driver is 10 s, so every step sees
soft and harsh pitching.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can
import numpy as np
import pytest
from test_calibration_simlog import SMALL_PLAN, sts_config, write_sim_log

from semiactive.calibration.calibrate import Calibration, calibrate
from semiactive.cli import main
from semiactive.config import builtin_config_path
from semiactive.control.damper_map import load_damper_map
from semiactive.control.damper_model import (
    MRDamperCharacteristic,
    default_current_grid,
    default_velocity_grid,
    map_from_model,
)
from semiactive.firmware_interface.codec import load_database
from semiactive.hil_sim.metrics import percent_change
from semiactive.hil_sim.scenario import parse_scenario
from semiactive.hil_sim.simulate import simulate
from semiactive.recording import read_frames

PLAN = ((0.0, 10.0), (1.4, 10.0), (2.8, 10.0), (4.2, 10.0))


@dataclass
class Fitted:
    log: Path
    out: Path
    summary: dict[str, Any]


@pytest.fixture(scope="module")
def fitted(tmp_path_factory: pytest.TempPathFactory) -> Fitted:
    """The plan simulated, logged and fitted once through the CLI (``--json`` summary)."""
    d = tmp_path_factory.mktemp("roundtrip")
    log, _ = write_sim_log(d / "calibration.mcap", PLAN)
    out = d / "damper.yaml"
    args = ["calibrate", "fit", str(log), "--config", str(builtin_config_path())]
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main([*args, "-o", str(out), "--json"])
    summary = json.loads(buf.getvalue())
    assert rc == 0, summary["problems"]
    return Fitted(log, out, summary)


def test_fitted_map_matches_the_true_damper(fitted: Fitted) -> None:
    assert fitted.summary["ok"] and fitted.summary["written"]
    dmap = load_damper_map(fitted.out)
    assert dmap.current_grid.tolist() == pytest.approx([c for c, _ in PLAN], abs=0.02)
    true = MRDamperCharacteristic()
    covered = dmap.fit_quality["velocity_range_per_current"]
    for i in dmap.current_grid:
        lo, hi = covered[f"{i:g}"]
        assert lo < -0.08 and hi > 0.08  # the manoeuvre reached real speeds at every current
        v = np.linspace(lo, hi, 400)
        ref = true.force_array(v, i)
        err = dmap.forces(v, np.full_like(v, i)) - ref
        rel = float(np.sqrt(np.mean(err**2)) / np.sqrt(np.mean(ref**2)))
        assert rel < 0.05, f"{i:g} A: {100 * rel:.1f} % RMS off the true damper"


def test_provenance_names_the_input(fitted: Fitted) -> None:
    log = fitted.log
    prov = load_damper_map(fitted.out).provenance
    (entry,) = prov["inputs"]
    assert entry["file"] == str(log)
    assert entry["sha256"] == hashlib.sha256(log.read_bytes()).hexdigest()
    assert entry["samples"]["imu"] > 40_000  # 43 s of 1 kHz IMU frames
    assert entry["static_reference"]["source"] == "quiet_start"
    # the quiet start's static load is the model's (ms + mu) g within the sensor resolution
    fstat = sts_config().vehicle.corner("fl").static_tire_force
    assert entry["static_reference"]["wheel_load"]["fl"] == pytest.approx(fstat, abs=6.0)
    assert entry["frames"]["rejected"] == {}
    t0, t1 = entry["time_range"]
    assert t1 - t0 == pytest.approx(43.0, abs=0.1)


def test_adaptive_controller_with_the_fitted_map_performs_like_with_the_true_map(
    fitted: Fitted,
) -> None:
    out = fitted.out
    cfg = sts_config()
    road = parse_scenario(
        {
            "name": "short-rough",
            "vehicle": "quarter",
            "speed": 15.0,
            "seed": 2,
            "road": {"segments": [{"kind": "iso8608", "class": "C", "duration": 8.0}]},
            "metrics": {"start": 1.0},
        }
    )
    true_map = map_from_model(
        MRDamperCharacteristic(), default_velocity_grid(), default_current_grid()
    )
    base = simulate(cfg, road, controller="passive").metrics()
    changes = {}
    for name, dmap in (("true", true_map), ("fitted", load_damper_map(out))):
        m = simulate(cfg, road, controller="adaptive", damper_map=dmap).metrics()
        changes[name] = {
            a: percent_change(getattr(m, a), getattr(base, a))
            for a in ("accel_rms", "accel_wk_rms", "tire_force_rms")
        }
    # the adaptive controller does change things (else the comparison says nothing)
    assert changes["true"]["accel_wk_rms"] < -10.0
    for metric in ("accel_rms", "accel_wk_rms", "tire_force_rms"):
        gap = abs(changes["fitted"][metric] - changes["true"][metric])
        assert gap < 2.0, f"{metric}: {changes}"


@pytest.fixture(scope="module")
def small_fit(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Calibration]:
    mcap, _ = write_sim_log(tmp_path_factory.mktemp("small") / "run.mcap", SMALL_PLAN)
    return mcap, calibrate([mcap], sts_config(), load_database())


@pytest.mark.parametrize("suffix", [".log", ".asc", ".blf"])
def test_python_can_logs_give_the_same_map_as_the_mcap(
    tmp_path: Path, suffix: str, small_fit: tuple[Path, Calibration]
) -> None:
    mcap, a = small_fit
    other = tmp_path / f"run{suffix}"
    with can.Logger(str(other)) as logger:
        for fr in read_frames(mcap):
            logger.on_message_received(
                can.Message(
                    timestamp=fr.timestamp,
                    arbitration_id=fr.arbitration_id,
                    data=fr.data,
                    is_extended_id=False,
                    is_rx=True,
                    channel=0,
                )
            )
    b = calibrate([other], sts_config(), load_database())
    assert b.logs[0].samples == a.logs[0].samples
    assert b.dmap.current_grid.tolist() == a.dmap.current_grid.tolist()
    # time stamps are stored to a microsecond (or better) in these formats
    np.testing.assert_allclose(b.dmap.force_table, a.dmap.force_table, atol=2.0)
