"""``semiactive sim front``: the command a suspension engineer runs, bad inputs first."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from semiactive.cli import main

BUMP = {"kind": "bump", "height": 0.06, "bump_length": 1.5, "at": 1.0, "length": 8.0}


@pytest.fixture
def tiny(tmp_path: Path) -> Path:
    path = tmp_path / "tiny-bump.yaml"
    path.write_text(
        yaml.safe_dump(
            {
                "name": "tiny-bump",
                "speed": 10.0,
                "duration": 0.6,
                "seed": 3,
                "road": {"segments": [BUMP]},
            }
        )
    )
    return path


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--current-step", "0.2"], "at most 0.1 A"),
        (["--controllers", "adaptive,magic"], "unknown controller magic"),
        (["--damper", "rubber"], "unknown damper variant 'rubber'"),
        (["--scenario", "no-such-road"], "no-such-road"),
        (["--config", "/nonexistent/v.yaml"], "file not found"),
    ],
)
def test_bad_inputs_are_one_line_errors_and_nothing_is_written(
    argv: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "figs"
    store = tmp_path / "store"
    args = ["sim", "front", "--scenario", "bump", "--out", str(out), "--store", str(store)]
    assert main([*args, *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not out.exists() and not store.exists()


def test_bad_option_values_are_argparse_errors(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["sim", "front", "--dampings", "500,-3"])
    assert exc.value.code == 2
    assert "positive numbers" in capsys.readouterr().err


def test_a_front_through_the_dask_engine(
    tiny: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "figs"
    rc = main(
        [
            "sim", "front", "--scenario", str(tiny), "--seeds", "2", "--workers", "2",
            "--controllers", "adaptive,passive", "--dampings", "1000,2500",
            "--out", str(out), "--json",
        ]
    )  # fmt: skip
    assert rc == 0
    data = json.loads(capsys.readouterr().out)
    assert data["runs"] == 2 * (43 + 2 + 2) and data["failed"] == 0
    (rep,) = data["reports"]
    assert rep["seeds"] == [1, 2]
    assert len(rep["passive"]) == 45
    assert set(rep["controllers"]) == {"adaptive", "passive"}
    # 2 A is one of the passive settings: on or behind each seed's front, never beyond it
    assert rep["controllers"]["passive"]["comfort_gain"]["max"] <= 1e-9
    assert [Path(p).name for p in data["plots"]] == [
        "front-" + tiny.name.replace(".yaml", "") + "-quarter-default.png"
    ] or all(Path(p).is_file() for p in data["plots"])
