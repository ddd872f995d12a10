"""``calibrate plot`` (Fig 5.5-5.7 as PNG) and ``calibrate diff`` (force differences)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from test_calibration_simlog import run_cli

from semiactive.calibration.compare import diff_maps, diff_table
from semiactive.control.damper_map import DamperMap
from semiactive.damper_file import default_damper_map, save_damper_map

PNG = b"\x89PNG\r\n\x1a\n"


def _scaled(dmap: DamperMap, factor: float, path: Path) -> Path:
    scaled = DamperMap(dmap.velocity_grid, dmap.current_grid, dmap.force_table * factor)
    save_damper_map(scaled, path, provenance={"tool": "test"}, fit_quality={}, warnings=[])
    return path


def test_plot_writes_the_three_figures(tmp_path: Path) -> None:
    rc, stdout, err = run_cli(
        ["calibrate", "plot", "builtin:default", "--out", str(tmp_path / "f")]
    )
    assert rc == 0, err
    names = sorted(p.name for p in (tmp_path / "f").iterdir())
    assert names == ["fig5_5_characteristic.png", "fig5_6_surface.png", "fig5_7_inverse.png"]
    for p in (tmp_path / "f").iterdir():
        assert p.read_bytes()[:8] == PNG and p.stat().st_size > 10_000
    assert stdout.count("wrote") == 3


def test_plot_of_a_missing_map(tmp_path: Path) -> None:
    rc, _, err = run_cli(["calibrate", "plot", str(tmp_path / "none.yaml"), "--out", str(tmp_path)])
    assert rc == 2 and "none.yaml: file not found" in err
    assert list(tmp_path.iterdir()) == []


def test_diff_of_a_map_with_itself_is_zero() -> None:
    d = diff_maps(default_damper_map(), default_damper_map())
    assert d.rms == 0.0 and d.max_abs == 0.0
    assert all(r.rms == 0.0 for r in d.rows)


def test_diff_of_a_scaled_map(tmp_path: Path) -> None:
    a = default_damper_map()
    b_path = _scaled(a, 1.1, tmp_path / "b.yaml")
    rc, stdout, err = run_cli(["calibrate", "diff", "builtin:default", str(b_path), "--json"])
    assert rc == 0, err
    data = json.loads(stdout)
    assert len(data["per_current"]) == len(a.current_grid)
    for row in data["per_current"]:
        if row["current"] > 0 or row["relative_rms"] is not None:
            # bilinear interpolation is linear in the table: B - A = 0.1 A everywhere
            assert row["relative_rms"] == pytest.approx(0.1, rel=2e-3)
    i_max = a.current_grid[-1]
    v = np.linspace(a.velocity_grid[0], a.velocity_grid[-1], 201)
    assert data["max_abs"] == pytest.approx(0.1 * np.abs(a.forces(v, i_max)).max(), rel=2e-3)


def test_diff_table_and_plot(tmp_path: Path) -> None:
    b_path = _scaled(default_damper_map(), 0.9, tmp_path / "b.yaml")
    rc, stdout, err = run_cli(
        ["calibrate", "diff", "builtin:default", str(b_path), "--out", str(tmp_path / "d")]
    )
    assert rc == 0, err
    assert "RMS [N]" in stdout and "B - A" in stdout
    assert (tmp_path / "d" / "diff.png").read_bytes()[:8] == PNG
    text = diff_table(diff_maps(default_damper_map(), default_damper_map()), "a", "b")
    assert text.splitlines()[-1].split()[1] == "0.0"
