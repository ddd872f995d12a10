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

from semiactive.calibration.calibrate import Calibration, FitOptions, calibrate
from semiactive.cli import main
from semiactive.config import builtin_config_path
from semiactive.control.damper_model import (
    MRDamperCharacteristic,
    default_current_grid,
    default_velocity_grid,
    map_from_model,
)
from semiactive.damper_file import load_damper_map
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
    # the stiffest settings reach about +-0.11 m/s in the model: demand 0.08 (default 0.1)
    args = ["calibrate", "fit", str(log), "--config", str(builtin_config_path())]
    args += ["--min-coverage", "0.08"]
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main([*args, "-o", str(out), "--json"])
    summary = json.loads(buf.getvalue())
    assert rc == 0, summary["problems"]
    return Fitted(log, out, summary)


def test_fitted_map_matches_the_true_damper(fitted: Fitted) -> None:
    assert fitted.summary["ok"] and fitted.summary["written"]
    # readable by the daemon's DynamicUser service, which reloads it on SIGHUP (not mkstemp's 0600)
    assert fitted.out.stat().st_mode & 0o777 == 0o644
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


def test_static_load_from_the_config(small_fit: tuple[Path, Calibration]) -> None:
    mcap, a = small_fit
    b = calibrate([mcap], sts_config(), load_database(), FitOptions(static="config"))
    assert b.logs[0].static.source == "config" and a.logs[0].static.source == "quiet_start"
    fstat = sts_config().vehicle.corner("fl").static_tire_force
    assert b.logs[0].static.wheel_load == (fstat,) * 4
    # the model's static load is (ms + mu) g: only the travel sensor's 0.2 mm bias
    # (kp * 0.2 mm = 7 N) and the heave offset separate the two fits
    for ca, cb in zip(a.curves, b.curves, strict=True):
        grid = np.linspace(*ca.covered, 41)
        np.testing.assert_allclose(cb.force(grid), ca.force(grid), atol=15.0)


def test_one_corner_only(small_fit: tuple[Path, Calibration]) -> None:
    mcap, a = small_fit
    b = calibrate([mcap], sts_config(), load_database(), FitOptions(corners=("fl",)))
    assert b.provenance["corners"] == ["fl"]
    assert {s.corner for s in b.logs[0].steps} == {"fl"}
    assert list(b.fit_quality["residual_rms_per_corner"]) == ["fl"]
    assert 0 < b.curves[0].count < a.curves[0].count


def _measure(seed: int, tmp: Path) -> dict[str, Any]:
    """Figures of the round trip for one seed (run this file with python to print them)."""
    log, _ = write_sim_log(tmp / f"run-{seed}.mcap", PLAN, seed)
    cal = calibrate([log], sts_config(), load_database())
    true = MRDamperCharacteristic()
    rows = []
    for c in cal.curves:
        lo, hi = c.covered
        v = np.linspace(lo, hi, 400)
        ref = true.force_array(v, c.current)
        err = cal.dmap.forces(v, np.full_like(v, c.current)) - ref
        rel = float(np.sqrt(np.mean(err**2)) / np.sqrt(np.mean(ref**2)))
        rows.append({"current": c.current, "covered": [lo, hi], "rms_error_percent": 100 * rel})
    return {"seed": seed, "problems": cal.problems, "currents": rows}


if __name__ == "__main__":
    import sys
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        results = [_measure(seed, Path(tmp)) for seed in (3, 7)]
    if "--json" in sys.argv:
        print(json.dumps(results, indent=2))
    else:
        print(f"{'seed':>4}  {'current [A]':>11}  {'covered [m/s]':>17}  {'RMS error [%]':>13}")
        for r in results:
            for row in r["currents"]:
                lo, hi = row["covered"]
                print(
                    f"{r['seed']:4d}  {row['current']:11.2f}  {lo:+8.3f}..{hi:+7.3f}  "
                    f"{row['rms_error_percent']:13.2f}"
                )
