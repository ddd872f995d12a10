"""Issue 14 item 4: every config rule that ties a field to physics, the control rate, the
amplifier or the bus, one test each: `run --check` refuses (exit 2, one line naming the key)
what `run` would crash on or silently misuse. Each case starts from config/sts.yaml and changes
one thing, so the shipped file itself passing is part of every test."""

from __future__ import annotations

import copy
import os
from pathlib import Path
from typing import Any

import pytest
import yaml

from semiactive.cli import main
from semiactive.config import ConfigError, load_config, parse_config

ROOT = Path(__file__).resolve().parents[2]
STS = ROOT / "config" / "sts.yaml"
BASE: dict[str, Any] = yaml.safe_load(STS.read_text())


def _with(path: str, value: Any) -> dict[str, Any]:
    """config/sts.yaml with ``path`` (dotted, creating mappings) set to ``value``."""
    data = copy.deepcopy(BASE)
    node = data
    *parents, last = path.split(".")
    for p in parents:
        node = node.setdefault(p, {})
    node[last] = value
    return data


# (what, dotted key, value, key named in the message, words in the message)
RULES: list[tuple[str, str, Any, str, str]] = [
    ("negative CPU", "realtime.cpu_affinity", [-1], "realtime.cpu_affinity.0", "start at 0"),
    ("CPU twice", "realtime.cpu_affinity", [0, 0], "realtime.cpu_affinity.1", "twice"),
    ("CPU as true", "realtime.cpu_affinity", [True], "realtime.cpu_affinity.0", "not true"),
    (
        "rate 1e-300 Hz",
        "controller.rate_hz",
        1e-300,
        "controller.estimator.highpass_hz",
        "Nyquist",
    ),
    ("rate 1e12 Hz", "controller.rate_hz", 1e12, "controller.rate_hz", "not even an empty"),
    ("high-pass at 1 GHz", "controller.estimator.highpass_hz", 1e9, "highpass_hz", "Nyquist"),
    ("low-pass at Nyquist", "controller.estimator.lowpass_hz", 500.0, "lowpass_hz", "Nyquist"),
    ("ADD crossover", "controller.add_crossover_hz", 600.0, "add_crossover_hz", "Nyquist"),
    (
        "high-pass at 1e-300 Hz",
        "controller.estimator.highpass_hz",
        1e-300,
        "controller.estimator.highpass_hz",
        "round to those of no filter",
    ),
    (
        "wheel hop above Nyquist",
        "vehicle.corners.rr.unsprung_mass",
        0.01,
        "vehicle.corners.rr.unsprung_mass",
        "0.01 kg is outside 2..1000 kg (a wheel, hub, brake",
    ),
    (
        "rate below the command timeout",
        "controller.rate_hz",
        40.0,
        "lowpass_hz",
        "Nyquist",
    ),
    (
        "command timeout under a period",
        "amplifier.command_timeout",
        0.0005,
        "amplifier.command_timeout",
        "fall back between commands",
    ),
    (
        "handling lead beyond the body period",
        "controller.adaptive.handling_lead",
        5.0,
        "controller.adaptive.handling_lead",
        "body-mode period",
    ),
    (
        "velocity lead beyond the body period",
        "controller.adaptive.velocity_lead",
        5.0,
        "velocity_lead",
        "body-mode period",
    ),
    ("tire horizon", "controller.adaptive.tire_horizon", 5.0, "tire_horizon", "body-mode"),
    (
        "rms window of a million seconds",
        "controller.adaptive.rms_window",
        1e6,
        "controller.adaptive.rms_window",
        "1e+06 s is outside 0.001..600 s",
    ),
    (
        "on/off damping reversed",
        "controller.onoff_max_damping",
        100.0,
        "controller.onoff_max_damping",
        "onoff_min_damping",
    ),
    (
        "failsafe current above max_current",
        "safety.failsafe_current",
        5.0,
        "safety.failsafe_current",
        "amplifier's range",
    ),
    (
        "passive current above max_current",
        "controller.passive_current",
        4.5,
        "controller.passive_current",
        "amplifier's range",
    ),
    (
        "constant current above max_current",
        "controller.constant_current",
        9.0,
        "controller.constant_current",
        "amplifier's range",
    ),
    (
        "schedule current above max_current",
        "controller.schedule",
        [{"current": 7.0, "duration": 1.0}],
        "controller.schedule.0.current",
        "amplifier's range",
    ),
    (
        "schedule step under a period",
        "controller.schedule",
        [{"current": 1.0, "duration": 1e-5}],
        "controller.schedule.0.duration",
        "one control period",
    ),
    (
        "failsafe below the amplifier offset",
        "amplifier.corners",
        {c: {"gain": 3.0, "offset": 2.5} for c in ("fl", "fr", "rl", "rr")},
        "safety.failsafe_current",
        "range on fl (2.5..4.2 A",
    ),
    (
        "amplifier corner missing",
        "amplifier.corners",
        {"fl": {"gain": 4.2, "offset": 0.0}},
        "amplifier.corners",
        "fr, rl, rr missing",
    ),
    (
        "amplifier channel with no current",
        "amplifier.corners",
        {c: {"gain": 1.0, "offset": 5.0} for c in ("fl", "fr", "rl", "rr")},
        "amplifier.corners.fl",
        "no current",
    ),
    ("corner 1000 km ahead", "vehicle.corners.fl.x", 1.478e6, "vehicle.corners.fl.x", "10 m"),
    ("front behind rear", "vehicle.corners.fl.x", -2.0, "vehicle.corners.fl.x", "ahead of rl"),
    ("left right of right", "vehicle.corners.rl.y", -1.0, "vehicle.corners.rl.y", "left of rr"),
    ("bitrate above 1 Mbit/s", "bus.bitrate", 2_000_000, "bus.bitrate", "ISO 11898-1"),
    ("empty channel", "bus.channel", " ", "bus.channel", "empty"),
    ("bitrate as an option", "bus.options", {"bitrate": 5}, "bus.options.bitrate", "itself"),
    ("reopen back-off of a day", "bus.reopen_backoff_max", 86400.0, "reopen_backoff_max", "60"),
    ("rotate every byte", "logging.rotate_bytes", 1, "logging.rotate_bytes", "1 MiB"),
    ("rotate every ms", "logging.rotate_seconds", 0.001, "logging.rotate_seconds", "at least"),
    ("close timeout", "logging.close_timeout", 100.0, "logging.close_timeout", "TimeoutStopSec"),
    ("empty log directory", "logging.directory", "", "logging.directory", "empty"),
    ("empty DBC reference", "dbc", "", "dbc", "is empty"),
    ("empty damper map reference", "vehicle.damper_map", " ", "vehicle.damper_map", "is empty"),
    # booleans never numbers, numbers never booleans, text never numbers
    ("rate true", "controller.rate_hz", True, "controller.rate_hz", "must be a number"),
    ("bitrate true", "bus.bitrate", True, "bus.bitrate", "must be a number"),
    ("rate as text", "controller.rate_hz", "1000", "controller.rate_hz", "not text"),
    ("fd as 1", "bus.fd", 1, "bus.fd", "true or false"),
    ("gc_freeze as 0", "realtime.gc_freeze", 0, "realtime.gc_freeze", "true or false"),
    ("enabled as text", "logging.enabled", "yes", "logging.enabled", "true or false"),
    ("mass true", "vehicle.corners.fl.sprung_mass", True, "sprung_mass", "must be a number"),
    ("inf mass", "vehicle.corners.fl.sprung_mass", float("inf"), "sprung_mass", "finite"),
]


@pytest.mark.parametrize(
    ("path", "value", "key", "words"),
    [r[1:] for r in RULES],
    ids=[r[0] for r in RULES],
)
def test_rule_refused_by_run_check(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], path: str, value: Any, key: str, words: str
) -> None:
    f = tmp_path / "vehicle.yaml"
    f.write_text(yaml.safe_dump(_with(path, value)))
    assert main(["run", "--check", "--config", str(f)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith(f"semiactive: error: {f}: ")
    assert key in err and words in err, err


def test_shipped_config_passes_every_rule(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "--check", "--config", str(STS)]) == 0
    assert "OK" in capsys.readouterr().out


def test_whole_numbers_stay_numbers() -> None:
    """What must keep working: ints for floats, ``1e6``-style floats for ints (YAML 1.2)."""
    cfg = parse_config(_with("controller.rate_hz", 500))
    assert cfg.controller.rate_hz == 500.0
    cfg = parse_config(_with("bus.bitrate", 5e5))
    assert cfg.bus.bitrate == 500_000 and isinstance(cfg.bus.bitrate, int)


def test_fractional_int_refused() -> None:
    with pytest.raises(ConfigError, match=r"safety.stale_cycles: .*fractional"):
        parse_config(_with("safety.stale_cycles", 2.5))


# -- what needs the DBC or the host: the daemon's startup check ------------------------------


def _check_file(tmp_path: Path, data: dict[str, Any]) -> tuple[int, str]:
    f = tmp_path / "vehicle.yaml"
    f.write_text(yaml.safe_dump(data))
    return main(["run", "--check", "--config", str(f)]), str(f)


def test_rate_beyond_the_bus_capacity(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # 8 kHz of 8-byte DAMPER_COMMAND frames alone is 8000 * 135 bit = 108 % of 1 Mbit/s
    rc, f = _check_file(tmp_path, _with("controller.rate_hz", 8000.0))
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1
    assert f"{f}: controller.rate_hz: 8000 Hz needs" in err and "bit/s bus" in err


def test_bitrate_too_low_for_the_matrix(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc, _ = _check_file(tmp_path, _with("bus.bitrate", 125_000))
    assert rc == 2 and "of the 125000 bit/s bus" in capsys.readouterr().err


def test_sync_trigger_counts_the_sync_frame(tmp_path: Path) -> None:
    """SYNC rides along every cycle in lockstep: a rate the timer trigger fits may not."""
    from semiactive.daemon.daemon import startup_problems
    from semiactive.firmware_interface.codec import load_database

    db = load_database()
    rate = 5000.0  # timer: ~96 % of 1 Mbit/s; with SYNC each cycle well over 100 %
    timer = parse_config(_with("controller.rate_hz", rate))
    sync = parse_config(
        _with("controller", {**BASE["controller"], "rate_hz": rate, "trigger": "sync"})
    )
    assert startup_problems(timer, db, realtime=False) == []
    assert "controller.rate_hz" in startup_problems(sync, db, realtime=False)[0]


def test_counter_step_beyond_the_counter(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rc, _ = _check_file(tmp_path, _with("safety.counter_max_step", 16))
    assert rc == 2 and "safety.counter_max_step: 16 must be below" in capsys.readouterr().err


def test_cpu_not_on_this_host(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cpu = max(os.sched_getaffinity(0)) + 1
    rc, _ = _check_file(tmp_path, _with("realtime.cpu_affinity", [cpu]))
    err = capsys.readouterr().err
    assert rc == 2 and f"realtime.cpu_affinity: CPU {cpu} not available" in err


def test_cpu_of_this_host_passes(tmp_path: Path) -> None:
    rc, _ = _check_file(tmp_path, _with("realtime.cpu_affinity", [min(os.sched_getaffinity(0))]))
    assert rc == 0


def test_check_builds_what_run_builds(tmp_path: Path) -> None:
    """--check constructs the Daemon itself: a config it passes constructs for `run`."""
    from semiactive.daemon.daemon import Daemon

    cfg = load_config(STS)
    daemon = Daemon(cfg, record=False, realtime=True)
    assert daemon.controller is not None and daemon.io is not None


def test_unsolvable_kalman_design_is_a_config_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The unsprung mass that made the steady-state Riccati equation unsolvable (scipy's
    LinAlgError traceback before issue 14) is refused as outside the physical ranges first
    (issue 25 item 8): one line naming the key, exit 2."""
    data = _with("controller.estimator.kind", "kalman")
    data["vehicle"]["corners"]["fl"]["unsprung_mass"] = 6.2e13
    rc, f = _check_file(tmp_path, data)
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1, err
    assert f"{f}: vehicle.corners.fl.unsprung_mass: 6.2e+13 kg is outside 2..1000 kg" in err


def test_unknown_bus_interface(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc, f = _check_file(tmp_path, _with("bus.interface", "kvasr"))
    err = capsys.readouterr().err
    assert rc == 2 and f"{f}: bus.interface: unknown python-can interface 'kvasr'" in err


def test_bus_load_counts_the_secoc_variant_instead_of_its_pdu() -> None:
    """With DAMPER_COMMAND authenticated, its 20-byte CAN FD variant goes out each cycle, not
    the 8-byte classic frame: 3 kHz fits the bus without SecOC and does not with it."""
    from semiactive.daemon.daemon import startup_problems
    from semiactive.firmware_interface.codec import load_database

    db = load_database()
    fd = _with("bus.fd", True)
    fd["controller"]["rate_hz"] = 3000.0
    plain = parse_config(fd)
    fd["security"] = {"authenticate": ["DAMPER_COMMAND"]}
    secured = parse_config(fd)
    assert startup_problems(plain, db, realtime=False) == []
    [problem] = startup_problems(secured, db, realtime=False)
    assert problem.startswith("controller.rate_hz: 3000 Hz needs")
