"""``semiactive calibrate plan``: the run plan is a ready controller.schedule (or a whole daemon
config), bad options give one clear error and no file."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml
from test_calibration_simlog import run_cli

from semiactive.calibration.plan import PlanError, build_plan, parse_currents, plan_document
from semiactive.config import (
    ControllerConfig,
    builtin_config_path,
    load_config,
    load_yaml,
    parse_config,
)


def test_default_currents_are_the_thesis_sweep() -> None:
    assert parse_currents("0:4.2:0.42") == pytest.approx([0.42 * k for k in range(11)])
    assert parse_currents("0, 1.26,3.36") == [0.0, 1.26, 3.36]


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("0:4.2", "expected START:STOP:STEP"),
        ("0:4.2:0", "STEP must be > 0"),
        ("0:5:1", "5 A is outside 0..4.2 A"),
        ("1.0", "at least two currents"),
        ("0,x", "not numbers"),
        ("0,1,1", "listed twice"),
    ],
)
def test_bad_currents(spec: str, message: str) -> None:
    with pytest.raises(PlanError, match=message):
        parse_currents(spec)


def test_plan_is_a_valid_controller_schedule() -> None:
    doc = plan_document([0.0, 2.1, 4.2], 20.0, 5.0)
    assert doc["schedule"][0] == {"current": 0.0, "duration": 5.0}  # the quiet start
    assert [s["current"] for s in doc["schedule"][1:]] == [0.0, 2.1, 4.2]
    assert doc["total_seconds"] == 65.0
    ctl = ControllerConfig(kind="current_schedule", schedule=doc["schedule"])
    assert sum(s.duration for s in ctl.schedule) == 65.0
    assert len(build_plan([0.0, 1.0], 10.0, 0.0)) == 2  # no quiet start asked


def test_cli_plan_file_drops_into_a_config(tmp_path: Path) -> None:
    out = tmp_path / "plan.yaml"
    rc, stdout, _ = run_cli(["calibrate", "plan", "-o", str(out)])
    assert rc == 0 and "11 currents" in stdout
    doc = yaml.safe_load(out.read_text())
    assert doc["format"] == "semiactive-calibration-plan"
    assert len(doc["schedule"]) == 12 and doc["schedule"][1]["duration"] == 20.0
    assert "pitching" in doc["instructions"]
    base = load_yaml(builtin_config_path())
    base["controller"] = {"kind": "current_schedule", "schedule": doc["schedule"]}
    cfg = parse_config(base)
    assert cfg.controller.schedule[-1].current == pytest.approx(4.2)


def test_cli_plan_with_config_writes_a_daemon_config(tmp_path: Path) -> None:
    base = load_yaml(builtin_config_path())
    base["vehicle"]["damper_map"] = "maps/old.yaml"  # relative to the base config
    src_dir = tmp_path / "src"
    src_dir.mkdir()
    (src_dir / "vehicle.yaml").write_text(yaml.safe_dump(base))
    out = tmp_path / "elsewhere" / "run.yaml"
    out.parent.mkdir()
    args = ["--config", str(src_dir / "vehicle.yaml"), "--currents", "0,2.1", "--seconds", "10"]
    rc, stdout, err = run_cli(["calibrate", "plan", *args, "-o", str(out), "--json"])
    assert rc == 0, err
    assert json.loads(stdout)["kind"] == "config"
    cfg = load_config(out)
    assert cfg.controller.kind == "current_schedule"
    assert [(s.current, s.duration) for s in cfg.controller.schedule] == [
        (0.0, 5.0),
        (0.0, 10.0),
        (2.1, 10.0),
    ]
    assert cfg.vehicle.damper_map == str((src_dir / "maps" / "old.yaml").resolve())
    assert cfg.controller.estimator == load_config(builtin_config_path()).controller.estimator
    assert out.read_text().startswith("# semiactive daemon config for a damper calibration run")


def test_cli_plan_bad_option_writes_nothing(tmp_path: Path) -> None:
    out = tmp_path / "plan.yaml"
    rc, _, err = run_cli(["calibrate", "plan", "--currents", "0:9:1", "-o", str(out)])
    assert rc == 2 and "outside 0..4.2 A" in err
    assert not out.exists()
    rc, _, err = run_cli(["calibrate", "plan", "-o", str(tmp_path / "no" / "plan.yaml")])
    assert rc == 2 and "does not exist" in err
