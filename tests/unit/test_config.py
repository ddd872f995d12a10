"""Config loading: the shipped file is good, and each bad case gives one clear message."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from semiactive.cli import main
from semiactive.config import CORNERS, ConfigError, load_config, parse_config

ROOT = Path(__file__).resolve().parents[2]
STS = ROOT / "config" / "sts.yaml"


def _sts() -> dict:
    return yaml.safe_load(STS.read_text())


def test_shipped_config_is_table_4_1_at_all_corners() -> None:
    cfg = load_config(STS)
    for c in CORNERS:
        corner = cfg.vehicle.corner(c)
        assert (corner.sprung_mass, corner.unsprung_mass) == (493, 62)
        assert (corner.spring_stiffness, corner.tire_stiffness) == (35600, 277000)
    assert cfg.vehicle.wheelbase == pytest.approx(2.956)
    assert cfg.vehicle.corner("fl").static_tire_force == pytest.approx(555 * 9.81)


def test_builtin_config_is_the_shipped_file() -> None:
    from semiactive.config import builtin_config_path

    assert builtin_config_path().read_text() == STS.read_text()


def _check(tmp_path: Path, data: object, capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    f = tmp_path / "vehicle.yaml"
    f.write_text(yaml.safe_dump(data) if not isinstance(data, str) else data)
    rc = main(["config", "check", str(f)])
    err = capsys.readouterr().err
    return rc, err


def test_check_good(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["config", "check", str(STS)]) == 0
    assert "OK" in capsys.readouterr().out


def test_unknown_key(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    data = _sts()
    data["controller"]["adaptive"]["tau_fast"] = 0.1
    rc, err = _check(tmp_path, data, capsys)
    assert rc == 2
    assert "vehicle.yaml: controller.adaptive.tau_fast: unknown key" in err
    assert "Traceback" not in err


def test_wrong_type(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    data = _sts()
    data["controller"]["rate_hz"] = "fast"
    rc, err = _check(tmp_path, data, capsys)
    assert rc == 2 and "controller.rate_hz" in err and "'fast'" in err


@pytest.mark.parametrize(
    "key", ["sprung_mass", "unsprung_mass", "spring_stiffness", "tire_stiffness"]
)
@pytest.mark.parametrize("value", [0, -3])
def test_non_positive_mass_or_stiffness(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], key: str, value: float
) -> None:
    data = _sts()
    data["vehicle"]["corners"]["rl"][key] = value
    rc, err = _check(tmp_path, data, capsys)
    assert rc == 2
    assert f"vehicle.corners.rl.{key}: Input should be greater than 0 (got {value})" in err
    assert err.count("\n") == 1  # one problem, one line


@pytest.mark.parametrize("value", [0, -1.5])
def test_non_positive_log_close_timeout(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], value: float
) -> None:
    data = _sts()
    data["logging"]["close_timeout"] = value
    rc, err = _check(tmp_path, data, capsys)
    assert rc == 2
    assert f"logging.close_timeout: Input should be greater than 0 (got {value})" in err
    assert err.count("\n") == 1


def test_missing_corner(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    data = _sts()
    del data["vehicle"]["corners"]["rr"]
    rc, err = _check(tmp_path, data, capsys)
    assert rc == 2 and "vehicle.corners" in err and "rr" in err


def test_missing_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["config", "check", str(tmp_path / "nope.yaml")])
    assert rc == 2
    assert "nope.yaml: file not found" in capsys.readouterr().err


def test_invalid_yaml(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc, err = _check(tmp_path, "vehicle: [unclosed\n", capsys)
    assert rc == 2 and "invalid YAML at line" in err


def test_not_a_mapping(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc, err = _check(tmp_path, "- 1\n- 2\n", capsys)
    assert rc == 2 and "expected a mapping" in err


def test_non_finite(capsys: pytest.CaptureFixture[str]) -> None:
    data = _sts()
    data["vehicle"]["corners"]["fl"]["x"] = float("nan")
    with pytest.raises(ConfigError, match=r"vehicle.corners.fl.x: must be a finite number"):
        parse_config(data, "mem.yaml")


def test_schedule_required_for_current_schedule() -> None:
    data = _sts()
    data["controller"]["kind"] = "current_schedule"
    with pytest.raises(ConfigError, match="non-empty schedule"):
        parse_config(data, "mem.yaml")


def test_cli_exit_code_from_a_real_process(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("vehicle: {corners: {}}\nbogus: 1\n")
    proc = subprocess.run(
        [sys.executable, "-m", "semiactive.cli", "config", "check", str(bad)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    assert "bogus: unknown key" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_relative_paths_resolve_against_the_config_file(tmp_path: Path) -> None:
    data = _sts()
    cfg = parse_config(data, str(tmp_path / "sub" / "v.yaml"))
    assert cfg.resolve_path("maps/d.yaml") == tmp_path / "sub" / "maps" / "d.yaml"
    assert cfg.resolve_path("/abs/d.yaml") == Path("/abs/d.yaml")
