"""Fuzz over config YAML (issue 14 "Done when"): random mutations of config/sts.yaml. Either
`semiactive run --check` refuses with exit 2 and one line naming the file, or the config builds
everything `run` builds (the Daemon: calibration, DBC, controller, frame codec, health, bus
link) and its control step gives finite currents the amplifier can drive. Never a traceback."""

from __future__ import annotations

import contextlib
import copy
import io
import math
from pathlib import Path
from typing import Any

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from semiactive.cli import main
from semiactive.config import CORNERS, load_config

ROOT = Path(__file__).resolve().parents[2]
STS = ROOT / "config" / "sts.yaml"
BASE: dict[str, Any] = yaml.safe_load(STS.read_text())


def _leaf_paths(node: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out: list[tuple[Any, ...]] = []
    if isinstance(node, dict):
        for k, v in node.items():
            out.append((*prefix, k))
            out.extend(_leaf_paths(v, (*prefix, k)))
    return out


# every key of the shipped file plus the model's keys it leaves at their defaults
EXTRA_KEYS = [
    ("realtime", "cpu_affinity"),
    ("controller", "schedule"),
    ("controller", "constant_current"),
    ("controller", "add_crossover_hz"),
    ("controller", "hybrid_weight"),
    ("controller", "lqr_accel_weight"),
    ("controller", "estimator", "road_speed"),
    ("controller", "estimator", "accel_noise_rms"),
    ("controller", "estimator", "travel_resolution"),
    ("controller", "adaptive", "tire_horizon"),
    ("amplifier", "corners"),
    ("bus", "options"),
    ("bus", "reopen_backoff_max"),
    ("logging", "close_timeout"),
    ("logging", "enabled"),
    ("vehicle", "corners", "fl", "bump_stop_stiffness"),
]
PATHS = _leaf_paths(BASE) + EXTRA_KEYS

NUMBERS = st.one_of(
    st.sampled_from(
        [0, -1, 1, 2, 3, 16, 99, 100, 1e-300, 1e-9, 0.5, 1e3, 1e6, 1e9, 1e12, 1e300, -1e300]
    ),
    st.floats(allow_nan=False, allow_infinity=False, width=64),
    st.integers(min_value=-(2**70), max_value=2**70),
)
SCALARS = st.one_of(
    NUMBERS,
    st.booleans(),
    st.none(),
    st.sampled_from(["", "abc", "1000", "kalman", "sync", "builtin:nope", "timer", "yes"]),
)
VALUES = st.one_of(
    SCALARS,
    st.lists(SCALARS, max_size=4),
    st.dictionaries(st.sampled_from(["fl", "gain", "offset", "x", "bitrate"]), SCALARS, max_size=3),
    st.just(float("inf")),
    st.just(float("nan")),
)
MUTATION = st.tuples(st.sampled_from(PATHS), st.sampled_from(["set", "delete", "scale"]), VALUES)


def _mutate(data: dict[str, Any], path: tuple[Any, ...], how: str, value: Any) -> None:
    node: Any = data
    for key in path[:-1]:
        if not isinstance(node, dict):
            return
        node = node.setdefault(key, {})
    if not isinstance(node, dict):
        return
    last = path[-1]
    if how == "delete":
        node.pop(last, None)
    elif how == "scale" and isinstance(node.get(last), int | float) and isinstance(value, float):
        old = node[last]
        if not isinstance(old, bool):
            node[last] = old * value
    else:
        node[last] = value


def _dump(data: dict[str, Any]) -> str:
    try:
        return yaml.safe_dump(data, sort_keys=False)
    except (OverflowError, ValueError):  # pragma: no cover - yaml cannot write it: no case
        return ""


def _assert_runnable(path: Path) -> None:
    """What --check passed must build and step: the daemon's parts and finite currents."""
    from semiactive.daemon.daemon import Daemon

    cfg = load_config(path)
    daemon = Daemon(cfg, record=False, realtime=True)
    dt = daemon.dt
    amp = cfg.amplifier
    for k in range(5):
        results = daemon.controller.step(0.0, 0.0, 0.0, (0.0,) * len(CORNERS), k * dt)
        for r in results:
            assert math.isfinite(r.current), (k, r)
            assert -1e-9 <= r.current <= amp.max_current + 1e-9, (k, r)


@settings(
    max_examples=150,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
    derandomize=True,  # the same examples every run: `make test` stays reproducible
)
@given(mutations=st.lists(MUTATION, min_size=1, max_size=3))
def test_run_check_refuses_or_run_builds(tmp_path: Path, mutations: list[Any]) -> None:
    data = copy.deepcopy(BASE)
    for path, how, value in mutations:
        _mutate(data, path, how, value)
    text = _dump(data)
    f = tmp_path / "fuzz.yaml"
    f.write_text(text)
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(["run", "--check", "--config", str(f)])
    message = err.getvalue().strip()
    if rc == 0:
        assert message == ""
        _assert_runnable(f)
    else:
        assert rc == 2, (rc, message)
        # the config's own problems name it; a referenced file (dbc, damper_map) names itself
        assert message.startswith("semiactive: error: "), message
        # one line per problem (several keys wrong at once: several lines, each naming one)
        more = message.splitlines()[1:]
        assert all(line.startswith(f"{f}: ") for line in more), message
        assert "Traceback" not in message
