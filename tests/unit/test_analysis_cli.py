"""``semiactive analyze``: output of every subcommand and the clear errors of bad input."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from semiactive.cli import main

ROOT = Path(__file__).resolve().parents[2]
STS = str(ROOT / "config" / "sts.yaml")


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    try:
        code = main(list(argv))
    except SystemExit as exc:  # argparse errors
        code = int(exc.code or 0)
    out, err = capsys.readouterr()
    return code, out, err


def test_optimize_text(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(capsys, "analyze", "optimize", "--strut", "Y1", "--objective", "comfort")
    assert code == 0
    assert "comfort = 0.5388 m/s^2" in out and "dp = 1081 N s/m" in out


def test_optimize_json_with_options(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = _run(
        capsys,
        "analyze",
        "optimize",
        "--strut",
        "y1",
        "--objective",
        "tire",
        "--kp",
        "40000",
        "--ms",
        "400",
        "--mu",
        "40",
        "--kt",
        "180000",
        "--speed",
        "25",
        "--road",
        "D",
        "--json",
    )
    assert code == 0 and err == ""
    doc = json.loads(out)
    assert doc["strut"] == "Y1" and doc["unit"] == "N"
    assert doc["value"] == pytest.approx(4 * 422.7, rel=1e-3)  # class D = 16x class B PSD
    assert doc["parameters"]["dp"] == pytest.approx(2921.5, rel=1e-3)
    assert doc["setup"]["sg0_m3"] == pytest.approx(256e-6)


def test_optimize_sg0_flags_a_pinned_parameter(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(
        capsys, "analyze", "optimize", "--strut", "Y2", "--objective", "tire", "--sg0", "16e-6"
    )
    assert code == 0 and "at search bound" in out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--strut", "Y9", "--objective", "tire"], "unknown strut 'Y9'"),
        (["--strut", "Y1", "--objective", "tire", "--ms", "-400"], "argument --ms: must be a"),
        (["--strut", "Y1", "--objective", "tire", "--mu", "0"], "argument --mu: must be a"),
        (["--strut", "Y1", "--objective", "tire", "--kp", "abc"], "argument --kp: not a number"),
        (["--strut", "Y1", "--objective", "tire", "--road", "J"], "unknown ISO 8608 road class"),
        (["--strut", "Y1", "--objective", "ride"], "invalid choice: 'ride'"),
        (["--strut", "Y1", "--objective", "tire", "--road", "B", "--sg0", "1e-5"], "not allowed"),
    ],
)
def test_optimize_bad_input_exits_2(
    capsys: pytest.CaptureFixture[str], argv: list[str], message: str
) -> None:
    code, out, err = _run(capsys, "analyze", "optimize", *argv)
    assert code == 2 and out == ""
    assert message in err and "Traceback" not in err


def test_sweep_writes_csv_and_plots(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out_dir = tmp_path / "sweep"
    code, out, _ = _run(
        capsys,
        "analyze",
        "sweep",
        "--struts",
        "Y1,Y3",
        "--objective",
        "tire",
        "--kp",
        "40000",
        "--out",
        str(out_dir),
        "--json",
    )
    assert code == 0
    doc = json.loads(out)
    names = sorted(p.name for p in out_dir.iterdir())
    assert names == ["sweep.csv", "sweep_tire.png", "sweep_tire_params.png"]
    assert len(doc["optima"]) == 2
    rows = list(csv.DictReader((out_dir / "sweep.csv").open(encoding="utf-8")))
    y3 = next(r for r in rows if r["strut"] == "Y3" and r["kp_N_per_m"] == "40000")
    assert float(y3["tire_rms_N"]) == pytest.approx(417.5, rel=1e-3)  # Table 3.2: 417


def test_pareto_writes_csv_and_plot(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    code, out, _err = _run(
        capsys,
        "analyze",
        "pareto",
        "--struts",
        "Y1",
        "--kp",
        "40000",
        "--points",
        "3",
        "--out",
        str(tmp_path),
    )
    assert code == 0
    assert (tmp_path / "pareto_kp40000.png").exists()
    rows = list(csv.DictReader((tmp_path / "pareto.csv").open(encoding="utf-8")))
    assert len(rows) == 3 and "wrote" in out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["sweep", "--struts", "Y1,Q2"], "unknown strut 'Q2'"),
        (["sweep", "--kp", "40000,-5"], "--kp values must be positive"),
        (["sweep", "--road", "X"], "unknown ISO 8608 road class"),
        (["sweep", "--ms", "-1"], "argument --ms"),
        (["pareto", "--points", "1"], "--points must be at least 2"),
        (["pareto", "--struts", ","], "--struts needs at least one"),
    ],
)
def test_bad_sweep_or_pareto_writes_nothing(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, argv: list[str], message: str
) -> None:
    out_dir = tmp_path / "out"
    code, _, err = _run(capsys, "analyze", *argv, "--out", str(out_dir))
    assert code == 2 and message in err
    assert not out_dir.exists()


def test_out_that_is_a_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    f = tmp_path / "taken"
    f.write_text("keep me", encoding="utf-8")
    code, _, err = _run(capsys, "analyze", "sweep", "--kp", "40000", "--out", str(f))
    assert code == 2 and "not a directory" in err
    assert f.read_text(encoding="utf-8") == "keep me"


def test_fallback(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(capsys, "analyze", "fallback", "--config", STS, "--json")
    assert code == 0
    doc = json.loads(out)
    (corner,) = doc["corners"]
    assert corner["comfort_optimum"]["dp"] < corner["balanced_damping_N_s_per_m"]
    assert corner["balanced_damping_N_s_per_m"] < corner["tire_optimum"]["dp"]
    assert doc["suggested_failsafe_current_A"] == pytest.approx(corner["current_A"])
    code, out, _ = _run(capsys, "analyze", "fallback", "--config", STS)
    assert code == 0 and "suggested failsafe current" in out


def test_fallback_bad_config(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    code, _, err = _run(capsys, "analyze", "fallback", "--config", str(tmp_path / "none.yaml"))
    assert code == 2 and "Traceback" not in err and err


def test_help_mentions_every_strut(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(capsys, "analyze", "--help")
    assert code == 0
    for name in ("Y1", "Y5", "YS1", "YS2", "optimize", "sweep", "pareto", "fallback"):
        assert name in out


def _config_with_map(tmp_path: Path, map_ref: str) -> Path:
    text = (
        Path(STS)
        .read_text(encoding="utf-8")
        .replace("damper_map: builtin:default", f"damper_map: {map_ref}")
    )
    cfg = tmp_path / "vehicle.yaml"
    cfg.write_text(text, encoding="utf-8")
    return cfg


def test_fallback_reads_a_map_relative_to_the_config(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    from semiactive.damper_file import BUILTIN_DEFAULT_PATH

    (tmp_path / "maps").mkdir()
    (tmp_path / "maps" / "m.yaml").write_bytes(BUILTIN_DEFAULT_PATH.read_bytes())
    cfg = _config_with_map(tmp_path, "maps/m.yaml")
    code, out, _ = _run(capsys, "analyze", "fallback", "--config", str(cfg), "--json")
    assert code == 0
    code_b, out_b, _ = _run(capsys, "analyze", "fallback", "--config", STS, "--json")
    assert code_b == 0
    key = "suggested_failsafe_current_A"
    assert json.loads(out)[key] == pytest.approx(json.loads(out_b)[key], abs=1e-9)


def test_fallback_missing_map_is_a_clear_error(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    cfg = _config_with_map(tmp_path, "nowhere.yaml")
    code, out, err = _run(capsys, "analyze", "fallback", "--config", str(cfg))
    assert code == 2 and out == ""
    assert "nowhere.yaml" in err and "Traceback" not in err
