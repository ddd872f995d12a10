"""``semiactive sim``: table, JSON, plots, and clean errors that write nothing."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from semiactive.cli import main

SHORT = """
name: tiny
description: short bump for the CLI test
speed: 10.0
duration: 1.2
road:
  segments:
    - {kind: bump, height: 0.06, bump_length: 1.5, at: 2.0, length: 15.0}
"""


@pytest.fixture
def scenario(tmp_path: Path) -> Path:
    p = tmp_path / "tiny.yaml"
    p.write_text(SHORT, encoding="utf-8")
    return p


def test_compare_json_and_plots(
    scenario: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "plots"
    rc = main(
        [
            "sim",
            "compare",
            "--scenario",
            str(scenario),
            "--vehicle",
            "quarter",
            "--json",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    data = json.loads(capsys.readouterr().out)
    assert set(data["controllers"]) == {
        "passive",
        "skyhook",
        "groundhook",
        "adaptive",
        "adaptive_literal",
    }
    assert data["controllers"]["skyhook"]["percent_change"]["accel_rms"] < 0
    assert all(Path(p).is_file() and Path(p).suffix == ".png" for p in data["plots"])
    assert [Path(p).name for p in data["plots"]] == ["tiny-quarter-fig4.10.png"]
    fr = data["front"]
    assert fr["seeds"] == [data_seed(scenario)]
    assert set(fr["controllers"]) == {
        "passive",
        "skyhook",
        "groundhook",
        "adaptive",
        "adaptive_literal",
    }
    # the thesis's 2 A baseline is a passive setting: on or behind the front, never beyond it
    assert fr["controllers"]["passive"]["comfort_gain"]["mean"] <= 1e-9
    assert fr["controllers"]["passive"]["handling_gain"]["mean"] <= 1e-9


def test_compare_table(scenario: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sim", "compare", "--scenario", str(scenario), "--no-plots"]) == 0
    text = capsys.readouterr().out
    assert "RMS sprung accel [m/s^2]" in text and "% change" in text
    assert "distance to the passive front" in text
    assert "passive = constant 2 A" in text


def test_run_one_controller(scenario: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert (
        main(["sim", "run", "--scenario", str(scenario), "--controller", "skyhook", "--json"]) == 0
    )
    data = json.loads(capsys.readouterr().out)
    assert data["controller"] == "skyhook" and data["metrics"]["accel_rms"] > 0


def test_errors_are_clean_and_write_nothing(
    tmp_path: Path, scenario: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "never"
    assert main(["sim", "compare", "--scenario", "nope", "--out", str(out)]) == 2
    assert "unknown scenario 'nope'" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text("speed: 10\nroad: {segments: [{kind: flat}]}\n", encoding="utf-8")
    assert main(["sim", "compare", "--scenario", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{bad}: road.segments.0.flat: give exactly one of length" in err
    assert main(["sim", "run", "--scenario", str(scenario), "--controller", "bogus"]) == 2
    assert "unknown controller 'bogus'" in capsys.readouterr().err
    assert (
        main(
            [
                "sim",
                "compare",
                "--scenario",
                str(scenario),
                "--config",
                str(tmp_path / "x.yaml"),
                "--out",
                str(out),
            ]
        )
        == 2
    )
    assert "file not found" in capsys.readouterr().err
    assert not out.exists()
    with pytest.raises(SystemExit) as exc:
        main(["sim", "compare", "--scenario", "bump", "--vehicle", "bus"])
    assert exc.value.code == 2


def data_seed(path: Path) -> int:
    import yaml

    return int(yaml.safe_load(path.read_text()).get("seed", 0))
