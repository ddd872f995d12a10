"""Bad inputs of the degradation (issue 14.2/14.3): the SafetyConfig fields and degenerate
damper maps are one-line errors with exit 2 from ``semiactive run --check``, and nothing is
written; any map that loads has an inverse that is always a finite current in [0, i_max]."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from test_calibration_simlog import run_cli

from semiactive.config import ConfigError, SafetyConfig, builtin_config_path
from semiactive.control.damper_map import (
    MAX_ABS_FORCE,
    MIN_CURRENT_STEP,
    MIN_VELOCITY_STEP,
    DamperMap,
    DamperMapError,
)


def test_shipped_defaults_are_the_documented_ones() -> None:
    s = SafetyConfig()
    assert (s.hold_periods, s.timeout_periods, s.recover_cycles) == (5, 10, 10)
    assert s.current_ramp_rate == 100.0 and s.estimator_warmup == 0.025
    shipped = yaml.safe_load(builtin_config_path().read_text(encoding="utf-8"))["safety"]
    keys = (
        "hold_periods",
        "timeout_periods",
        "recover_cycles",
        "current_ramp_rate",
        "estimator_warmup",
    )
    for key in keys:
        assert shipped[key] == getattr(s, key), key


BAD_SAFETY = [
    ({"timeout_periods": 4, "hold_periods": 5}, "timeout_periods (4) must be >= hold_periods (5)"),
    ({"hold_periods": 0}, "safety.hold_periods"),
    ({"timeout_periods": 0}, "safety.timeout_periods"),
    ({"recover_cycles": 0}, "safety.recover_cycles"),
    ({"current_ramp_rate": 0.0}, "safety.current_ramp_rate"),
    ({"current_ramp_rate": -5.0}, "safety.current_ramp_rate"),
    ({"current_ramp_rate": ".inf"}, "safety.current_ramp_rate"),
    ({"current_ramp_rate": ".nan"}, "safety.current_ramp_rate"),
    # the stop ramp across the amplifier's 4.2 A would take 4.2 s (config.MAX_STOP_RAMP_S 1 s)
    ({"current_ramp_rate": 1.0}, "safety.current_ramp_rate: 1 A/s takes 4.2 s"),
    ({"estimator_warmup": -0.001}, "safety.estimator_warmup"),
    ({"estimator_warmup": 1e9}, "safety.estimator_warmup"),
]


def _config_with(tmp_path: Path, safety: dict[str, Any], damper_map: str | None = None) -> Path:
    text = builtin_config_path().read_text(encoding="utf-8")
    lines = "".join(f"  {k}: {v}\n" for k, v in safety.items())
    text = text.replace("safety:\n", "safety:\n" + lines, 1)
    # later keys win in the shipped file's block otherwise: drop the shipped ones we override
    out = []
    seen: set[str] = set()
    for line in text.splitlines(keepends=True):
        key = line.strip().split(":")[0]
        if line.startswith("  ") and key in safety:
            if key in seen:
                continue
            seen.add(key)
        out.append(line)
    text = "".join(out)
    if damper_map is not None:
        text = text.replace("damper_map: builtin:default", f"damper_map: {damper_map}")
    p = tmp_path / "cfg.yaml"
    p.write_text(text, encoding="utf-8")
    return p


@pytest.mark.parametrize(("safety", "message"), BAD_SAFETY, ids=[str(c[0]) for c in BAD_SAFETY])
def test_bad_degradation_settings_are_a_one_line_error(
    tmp_path: Path, safety: dict[str, Any], message: str
) -> None:
    cfg = _config_with(tmp_path, safety)
    before = sorted(tmp_path.iterdir())
    rc, out, err = run_cli(["run", "--check", "--config", str(cfg)])
    assert rc == 2, (out, err)
    assert message in err and len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in err
    assert sorted(tmp_path.iterdir()) == before  # nothing written


def test_bad_degradation_settings_in_python_are_config_errors() -> None:
    from semiactive.config import parse_config

    data = yaml.safe_load(builtin_config_path().read_text(encoding="utf-8"))
    data["safety"]["timeout_periods"] = 2
    with pytest.raises(ConfigError, match="must be >= hold_periods"):
        parse_config(data, "mem.yaml")


def _degenerate_map(tmp_path: Path) -> Path:
    doc = {
        "format": "semiactive-damper-map",
        "version": 1,
        "units": {"velocity": "m/s", "current": "A", "force": "N"},
        "sign_convention": "Fd on the sprung mass",
        "velocity_grid": [-1e-320, 0.0, 1e-320],
        "current_grid": [0.0, 4.2],
        "force": [[100.0, 0.0, -100.0], [1000.0, 0.0, -1000.0]],
        "provenance": {"tool": "test"},
        "fit_quality": {},
    }
    p = tmp_path / "degenerate.yaml"
    p.write_text(yaml.safe_dump(doc), encoding="utf-8")
    return p


def test_a_degenerate_map_is_refused_by_run_check(tmp_path: Path) -> None:
    """Issue 14.3: this map loaded on main and its inverse returned NaN at v = 0."""
    cfg = _config_with(tmp_path, {}, damper_map=str(_degenerate_map(tmp_path)))
    before = sorted(tmp_path.iterdir())
    rc, out, err = run_cli(["run", "--check", "--config", str(cfg)])
    assert rc == 2, (out, err)
    assert "degenerate.yaml: velocity_grid[1]: step" in err and "is degenerate" in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert sorted(tmp_path.iterdir()) == before


# ---- any map that loads: the inverse is a finite current in [0, i_max] ---------------------


@st.composite
def maps(draw: st.DrawFn) -> DamperMap:
    """Maps at the edges of what the loader accepts: tiny and huge steps, flat and steep
    columns, forces up to MAX_ABS_FORCE."""
    step_v = st.floats(MIN_VELOCITY_STEP, 10.0)
    neg = draw(st.lists(step_v, min_size=1, max_size=4))
    pos = draw(st.lists(step_v, min_size=1, max_size=4))
    vel = [*[-sum(neg[: k + 1]) for k in range(len(neg))][::-1], 0.0]
    vel += [sum(pos[: k + 1]) for k in range(len(pos))]
    cur_steps = draw(st.lists(st.floats(MIN_CURRENT_STEP, 5.0), min_size=1, max_size=4))
    cur = [0.0] + [sum(cur_steps[: k + 1]) for k in range(len(cur_steps))]
    rows = []
    base = [draw(st.floats(0.0, MAX_ABS_FORCE / 4)) for _ in vel]
    rows.append(base)
    for _ in cur[1:]:
        rows.append([b + draw(st.floats(0.0, MAX_ABS_FORCE / 4)) for b in rows[-1]])
    sign = -np.sign(np.array(vel))
    table = np.array(rows) * sign[None, :]
    try:
        return DamperMap(vel, cur, table)
    except DamperMapError:  # rounding made a grid step fall just under the minimum
        from hypothesis import assume

        assume(False)
        raise


@settings(max_examples=300, deadline=None)
@given(
    dmap=maps(),
    v=st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.just(0.0), st.just(-0.0)),
    force=st.floats(allow_nan=True, allow_infinity=True),
)
def test_the_inverse_of_any_loadable_map_is_a_finite_current(
    dmap: DamperMap, v: float, force: float
) -> None:
    i = dmap.current_for(v, force)
    assert math.isfinite(i) and 0.0 <= i <= dmap.i_max, (dmap, v, force, i)
    if v == 0.0:
        assert i == 0.0  # no current makes force at rest: none is asked for
