"""Damper map (section 5.3): forward/inverse rules, calibration file checks, the shipped default."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from semiactive.atomic import OutputError
from semiactive.control.damper_map import DamperMap, DamperMapError
from semiactive.control.damper_model import MRDamperCharacteristic, MRDamperParameters
from semiactive.damper_file import (
    BUILTIN_DEFAULT_PATH,
    default_damper_map,
    default_damper_yaml,
    load_damper_map,
    save_damper_map,
)

DMAP = default_damper_map()
MODEL = MRDamperCharacteristic()


# --- the analytic damper ------------------------------------------------------------------


def test_model_looks_like_thesis_fig_5_5() -> None:
    # the default parameters are the "thesis" variant (test_control_damper_variants.py)
    assert 200 < -MODEL.force(1.0, 0.0) < 600
    assert 2700 <= -MODEL.force(1.5, 4.2) <= 3300
    # opposes the velocity, zero at rest
    assert MODEL.force(0.0, 2.0) == 0.0
    assert MODEL.force(-0.5, 2.0) > 0.0 > MODEL.force(0.5, 2.0)
    # force/velocity ratio higher at low speed (not a linear damper)
    assert -MODEL.force(0.05, 2.0) / 0.05 > -MODEL.force(1.0, 2.0) / 1.0
    # symmetric: the thesis gives no rebound/compression difference
    assert -MODEL.force(0.5, 2.0) == pytest.approx(MODEL.force(-0.5, 2.0), rel=1e-12)
    # compression_ratio < 1 makes rebound the stronger side
    asym = MRDamperCharacteristic(MRDamperParameters(compression_ratio=0.85))
    assert -asym.force(0.5, 2.0) > asym.force(-0.5, 2.0) > 0.0


def test_model_strictly_increasing_in_current_and_vectorised() -> None:
    v = np.linspace(-1.5, 1.5, 61)
    i = np.linspace(0, 4.2, 43)
    table = MODEL.force_array(v[None, :], i[:, None])
    mag = np.abs(table[:, v != 0])
    assert np.all(np.diff(mag, axis=0) > 0)
    assert table[7, 13] == MODEL.force(float(v[13]), float(i[7]))


def test_model_parameter_checks() -> None:
    with pytest.raises(ValueError, match="v0"):
        MRDamperParameters(v0=0.0)
    with pytest.raises(ValueError, match="compression_ratio"):
        MRDamperParameters(compression_ratio=1.5)


# --- forward map --------------------------------------------------------------------------


def test_default_map_grid_and_fit_to_the_model() -> None:
    assert DMAP.source == "builtin:default"
    assert DMAP.i_max == 4.2
    assert DMAP.velocity_grid[0] == -1.5 and DMAP.velocity_grid[-1] == 1.5
    assert len(DMAP.velocity_grid) >= 61
    assert np.all(np.diff(DMAP.current_grid) <= 0.42 + 1e-12)
    # at the nodes: the model rounded to the stored 0.001 N
    for v in (-1.2, -0.05, 0.0, 0.13, 0.9):
        for i in (0.0, 0.84, 2.1, 4.2):
            assert DMAP.force(v, i) == pytest.approx(MODEL.force(v, i), abs=6e-4)
    # between nodes: bilinear is within 1.5 % (or 5 N) of the smooth model
    rng = np.random.default_rng(0)
    for v, i in zip(rng.uniform(-1.5, 1.5, 500), rng.uniform(0, 4.2, 500), strict=True):
        exact = MODEL.force(float(v), float(i))
        assert abs(DMAP.force(float(v), float(i)) - exact) <= max(5.0, 0.015 * abs(exact))


def test_forward_clamps_outside_the_grid() -> None:
    assert DMAP.force(3.0, 2.0) == DMAP.force(1.5, 2.0)
    assert DMAP.force(-3.0, 2.0) == DMAP.force(-1.5, 2.0)
    assert DMAP.force(0.5, 9.0) == DMAP.force(0.5, 4.2)
    assert DMAP.force(0.5, -1.0) == DMAP.force(0.5, 0.0)


def test_vectorised_forward_equals_scalar() -> None:
    rng = np.random.default_rng(1)
    v = rng.uniform(-2, 2, 200)
    i = rng.uniform(-0.5, 5, 200)
    got = DMAP.forces(v, i)
    assert np.allclose(got, [DMAP.force(float(a), float(b)) for a, b in zip(v, i, strict=True)])


# --- inverse map --------------------------------------------------------------------------


@pytest.mark.parametrize("v", [-1.3, -0.4, -0.015, 0.007, 0.25, 1.0, 1.5])
def test_round_trip_force_current_force(v: float) -> None:
    f0 = abs(DMAP.force(v, 0.0))
    f1 = abs(DMAP.force(v, DMAP.i_max))
    for frac in np.linspace(0.0, 1.0, 23):
        demand = -math.copysign(f0 + frac * (f1 - f0), v)
        i = DMAP.current_for(v, demand)
        assert 0.0 <= i <= DMAP.i_max
        assert DMAP.force(v, i) == pytest.approx(demand, rel=1e-9, abs=1e-6)


def test_inverse_rules_of_fig_5_7() -> None:
    v = 0.3
    # demand with the sign of the velocity (active) -> 0 A
    assert DMAP.current_for(v, +500.0) == 0.0
    assert DMAP.current_for(-v, -500.0) == 0.0
    # weaker than the zero-current force -> 0 A
    assert DMAP.current_for(v, 0.5 * DMAP.force(v, 0.0)) == 0.0
    assert DMAP.current_for(v, 0.0) == 0.0
    # beyond the i_max force -> i_max; arbitrarily high at a very low speed -> i_max
    assert DMAP.current_for(v, 2.0 * DMAP.force(v, 4.2)) == 4.2
    assert DMAP.current_for(1e-4, -3000.0) == 4.2
    # at rest no current makes any force (issue 14.1: this asked i_max, a 4.2 A pulse on every
    # corner after each estimator reset): nothing is asked for
    for demand in (-100.0, 100.0, -1e9, math.inf, -math.inf):
        assert DMAP.current_for(0.0, demand) == 0.0
        assert DMAP.current_for(-0.0, demand) == 0.0
    # beyond the velocity grid the edge column is used
    assert DMAP.current_for(2.5, -2000.0) == DMAP.current_for(1.5, -2000.0)
    # nan in -> 0 A, never nan out
    assert DMAP.current_for(math.nan, -100.0) == 0.0
    assert DMAP.current_for(0.2, math.nan) == 0.0
    assert DMAP.current_for(0.2, -math.inf) == 4.2


@settings(max_examples=400, deadline=None)
@given(
    v=st.floats(-3.0, 3.0, allow_nan=False),
    f1=st.floats(0.0, 1e5, allow_nan=False),
    f2=st.floats(0.0, 1e5, allow_nan=False),
    sign=st.sampled_from([-1.0, 1.0]),
)
def test_inverse_properties(v: float, f1: float, f2: float, sign: float) -> None:
    lo, hi = sorted((f1, f2))
    i_any = DMAP.current_for(v, sign * f1)
    assert 0.0 <= i_any <= DMAP.i_max and not math.isnan(i_any)
    # monotone non-decreasing in |demand| for demands opposing the velocity
    opposing = -1.0 if v > 0 else 1.0
    assert DMAP.current_for(v, opposing * lo) <= DMAP.current_for(v, opposing * hi)


def _current_by_scanning(dmap: DamperMap, v: float, demand: float) -> float:
    """Reference inverse for a demand strictly between the 0 A and i_max forces at ``v``:
    interpolate the whole |F| column at ``v``, take the last current whose force does not
    exceed the demand and interpolate to the next (what current_for's bracketed bisection
    must find)."""
    col = [abs(dmap.force(v, float(i))) for i in dmap.current_grid]
    lo = max(k for k, f in enumerate(col) if f <= demand)
    f_lo, f_hi = col[lo], col[lo + 1]
    c_lo, c_hi = float(dmap.current_grid[lo]), float(dmap.current_grid[lo + 1])
    return c_lo + (demand - f_lo) / (f_hi - f_lo) * (c_hi - c_lo)


@settings(max_examples=300, deadline=None)
@given(
    v=st.floats(-1.6, 1.6, allow_nan=False).filter(lambda v: abs(v) > 1e-6),
    frac=st.floats(0.001, 0.999),
    steps=st.lists(st.sampled_from([0.0, 0.0, 1.0, 7.5, 40.0]), min_size=6, max_size=6),
)
def test_bracketed_inverse_equals_a_scan_of_the_column(
    v: float, frac: float, steps: list[float]
) -> None:
    # columns with flat stretches (equal forces at neighbouring currents) as a fit can give
    rise = np.cumsum([1.0, *steps])
    vel = np.array([-1.5, -0.5, 0.0, 0.4, 1.5])
    shape = np.array([1.3, 0.6, 0.0, 0.5, 1.1])
    table = -np.sign(vel)[None, :] * (100.0 + rise[:, None] * 50.0 * shape[None, :])
    table[:, 2] = 0.0
    dmap = DamperMap(vel, np.linspace(0.0, 4.2, len(rise)), table)
    f0, f1 = abs(dmap.force(v, 0.0)), abs(dmap.force(v, dmap.i_max))
    demand = f0 + frac * (f1 - f0)
    if not f0 < demand < f1:
        return
    got = dmap.current_for(v, -math.copysign(demand, v))
    assert got == pytest.approx(_current_by_scanning(dmap, v, demand), rel=1e-12, abs=1e-12)


# --- calibration files --------------------------------------------------------------------


def _small_doc() -> dict[str, Any]:
    return {
        "format": "semiactive-damper-map",
        "version": 1,
        "units": {"velocity": "m/s", "current": "A", "force": "N"},
        "sign_convention": "Fd on the sprung mass",
        "velocity_grid": [-1.0, 0.0, 0.5, 1.0],
        "current_grid": [0.0, 2.0, 4.0],
        "force": [
            [100.0, 0.0, -50.0, -100.0],
            [900.0, 0.0, -500.0, -1000.0],
            [1800.0, 0.0, -1000.0, -2000.0],
        ],
        "provenance": {"created": "2026-12-13T10:00:00Z", "tool": "test"},
        "fit_quality": {"residual_rms": [1.0, 2.0, 3.0]},
        "warnings": [],
    }


def _write(tmp_path: Path, doc: Any) -> Path:
    p = tmp_path / "cal.yaml"
    p.write_text(doc if isinstance(doc, str) else yaml.safe_dump(doc), encoding="utf-8")
    return p


def test_small_file_loads(tmp_path: Path) -> None:
    dmap = load_damper_map(_write(tmp_path, _small_doc()))
    assert dmap.i_max == 4.0
    assert dmap.force(0.75, 3.0) == pytest.approx(-0.5 * (750 + 1500))
    assert dmap.provenance["tool"] == "test"


def _set(path: str, value: Any) -> Any:
    def mutate(doc: dict[str, Any]) -> None:
        keys = path.split(".")
        target: Any = doc
        for k in keys[:-1]:
            target = target[int(k)] if isinstance(target, list) else target[k]
        last = keys[-1]
        if isinstance(target, list):
            target[int(last)] = value
        elif value is _DELETE:
            del target[last]
        else:
            target[last] = value

    return mutate


_DELETE = object()

BAD_CASES = [
    ("wrong format", _set("format", "other"), "format: must be 'semiactive-damper-map'"),
    ("wrong version", _set("version", 2), "version: unsupported version 2"),
    ("missing field", _set("force", _DELETE), "force: required key missing"),
    ("missing provenance", _set("provenance", _DELETE), "provenance: required key missing"),
    ("unknown field", _set("extra", 1), "extra: unknown key"),
    ("wrong units", _set("units.force", "kN"), "units: must be"),
    ("nan force", _set("force.1.2", math.nan), "force[1][2]: must be a finite number"),
    ("inf velocity", _set("velocity_grid.3", math.inf), "velocity_grid[3]: must be a finite"),
    ("text value", _set("current_grid.1", "two"), "current_grid[1]: must be a number"),
    ("bool value", _set("current_grid.1", True), "current_grid[1]: must be a number"),
    (
        "velocity not increasing",
        _set("velocity_grid.2", -2.0),
        "velocity_grid[2]: must be strictly",
    ),
    ("current not increasing", _set("current_grid.2", 2.0), "current_grid[2]: must be strictly"),
    ("negative current", _set("current_grid.0", -1.0), "current_grid[0]: negative current"),
    ("no zero current", _set("current_grid.0", 0.5), "current_grid[0]: must start at 0 A"),
    ("no zero velocity", _set("velocity_grid.1", 0.1), "velocity_grid: must contain 0.0"),
    ("one-sided", _set("velocity_grid", [0.0, 0.5, 1.0, 1.5]), "must cover negative and positive"),
    ("too few rows", _set("force", [[100.0, 0.0, -50.0, -100.0]]), "force: shape 1x4"),
    ("ragged row", _set("force.2", [1800.0, 0.0, -1000.0]), "force[2]: has 3 values"),
    ("wrong sign", _set("force.1.2", 500.0), "force[1][2]: 500 N has the sign of the velocity"),
    ("nonzero at rest", _set("force.1.1", -3.0), "force[1][1]: must be 0 at velocity 0"),
    (
        "not monotone",
        _set("force.2.3", -900.0),
        "force[2][3]: |force| must not decrease with current",
    ),
    ("warnings not text", _set("warnings", [1, 2]), "warnings: must be a list of strings"),
    # issue 14.3: grids that load as numbers but resolve nothing (1 / dv overflows -> NaN)
    (
        "subnormal velocity grid",
        _set("velocity_grid", [-1e-320, 0.0, 1e-320, 1.0]),
        "velocity_grid[1]: step 9.99989e-321 m/s from -9.99989e-321 is degenerate",
    ),
    (
        "tiny velocity step",
        _set("velocity_grid", [-1.0, 0.0, 0.5, 0.5 + 1e-9]),
        "velocity_grid[3]: step",
    ),
    (
        "subnormal current grid",
        _set("current_grid", [0.0, 5e-324, 4.0]),
        "current_grid[1]: step 4.94066e-324 A from 0 is degenerate",
    ),
    ("huge velocity", _set("velocity_grid.3", 1e300), "velocity_grid[3]: 1e+300 m/s is beyond"),
    ("huge current", _set("current_grid.2", 1e300), "current_grid[2]: 1e+300 A is beyond"),
    ("huge force", _set("force.2.3", -1e300), "force[2][3]: -1e+300 N is beyond"),
    ("grid not a list", _set("velocity_grid", 3.0), "velocity_grid: must be a list of numbers"),
]


@pytest.mark.parametrize(("case", "mutate", "message"), BAD_CASES, ids=[c[0] for c in BAD_CASES])
def test_bad_calibration_file_is_rejected_clearly(
    tmp_path: Path, case: str, mutate: Any, message: str
) -> None:
    doc = _small_doc()
    mutate(doc)
    path = _write(tmp_path, doc)
    with pytest.raises(DamperMapError) as exc:
        load_damper_map(path)
    assert str(exc.value).startswith(f"{path}: ")
    assert message in str(exc.value)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("- just\n- a list\n", "(top level): expected a mapping"),
        ("format: [unclosed\n", "invalid YAML at line"),
        ("", "(top level): expected a mapping"),
    ],
)
def test_unparseable_files(tmp_path: Path, text: str, message: str) -> None:
    path = _write(tmp_path, text)
    with pytest.raises(DamperMapError, match=message.replace("(", r"\(").replace(")", r"\)")):
        load_damper_map(path)


def test_missing_file_and_unknown_builtin(tmp_path: Path) -> None:
    with pytest.raises(DamperMapError, match="file not found"):
        load_damper_map(tmp_path / "nope.yaml")
    with pytest.raises(DamperMapError, match="is a directory"):
        load_damper_map(tmp_path)
    with pytest.raises(DamperMapError, match="unknown built-in damper map"):
        load_damper_map("builtin:nope")


def test_in_memory_map_is_checked_too() -> None:
    with pytest.raises(DamperMapError, match="<memory>: force: shape"):
        DamperMap([-1.0, 0.0, 1.0], [0.0, 1.0], np.zeros((3, 3)))


def test_save_and_load_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "out.yaml"
    prov = {"created": "2026-12-13T10:00:00Z", "tool": "semiactive calibrate", "inputs": []}
    save_damper_map(
        DMAP, path, provenance=prov, fit_quality={"residual_rms": [0.0]}, warnings=["w"]
    )
    back = load_damper_map(path)
    assert np.array_equal(back.velocity_grid, DMAP.velocity_grid)
    assert np.array_equal(back.current_grid, DMAP.current_grid)
    assert np.allclose(back.force_table, DMAP.force_table, atol=5e-4, rtol=0)
    assert back.provenance == prov and back.warnings == ["w"]
    assert [p.name for p in tmp_path.iterdir()] == ["out.yaml"]  # no temp file left


def test_failed_save_writes_nothing(tmp_path: Path) -> None:
    path = tmp_path / "out.yaml"
    path.write_text("old content", encoding="utf-8")
    with pytest.raises(DamperMapError, match="provenance: must be a mapping"):
        save_damper_map(DMAP, path, provenance=["not", "a", "mapping"], fit_quality={})  # type: ignore[arg-type]
    with pytest.raises(DamperMapError, match="warnings: must be a list of strings"):
        save_damper_map(DMAP, path, provenance={}, fit_quality={}, warnings="oops")
    assert path.read_text(encoding="utf-8") == "old content"
    with pytest.raises(OutputError, match="missing does not exist"):
        save_damper_map(DMAP, tmp_path / "missing" / "x.yaml", provenance={}, fit_quality={})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.yaml"]


def test_shipped_default_map_is_what_the_generator_makes() -> None:
    assert BUILTIN_DEFAULT_PATH.read_text(encoding="utf-8") == default_damper_yaml(), (
        "regenerate with: python -m semiactive.damper_file"
    )
    assert load_damper_map("builtin:default") is DMAP  # loaded once, shared


def test_regenerate_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from semiactive.damper_file import main

    out = tmp_path / "map.yaml"
    assert main(["--check", "--out", str(out)]) == 1  # missing
    assert main(["--out", str(out)]) == 0
    assert main(["--check", "--out", str(out)]) == 0
    assert "up to date" in capsys.readouterr().out
    assert load_damper_map(out).force(0.5, 2.0) == DMAP.force(0.5, 2.0)
