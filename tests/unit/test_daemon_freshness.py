"""SecOC freshness across daemon restarts (semiactive.daemon.freshness, docs/security.md).

The state file round trip, damaged files (ignored with a warning, never fatal), the reserve
bookkeeping, where the file is, and the daemon: it records a reserve before its first frame
and the exact values at a clean stop, and a second daemon goes on above them.
"""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

import can
import pytest

from semiactive.config import Config, SecurityConfig, load_config
from semiactive.daemon.daemon import Daemon
from semiactive.daemon.freshness import (
    RESERVE,
    RX_RECORD_S,
    FreshnessKeeper,
    FreshnessState,
    load_state,
    save_state,
    state_path,
)
from semiactive.firmware_interface.codec import load_database
from semiactive.firmware_interface.secoc import Authenticator, SecOCKey, Verifier
from semiactive.recording import read_events

DB = load_database()
KEY = SecOCKey(bytes(range(1, 17)), "test")


def test_state_round_trip(tmp_path: Path) -> None:
    p = tmp_path / "f.json"
    st = FreshnessState({"DAMPER_COMMAND": 2**64 - 1}, {"IMU": 12345})
    save_state(p, st)
    assert load_state(p) == (st, "")
    assert load_state(tmp_path / "missing.json") == (FreshnessState(), "")


@pytest.mark.parametrize(
    "text",
    [
        "",
        "{",
        "[]",
        '{"tx": {}}',
        '{"tx": {"X": -1}, "rx": {}}',
        '{"tx": {"X": true}, "rx": {}}',
        '{"tx": {"X": 1.5}, "rx": {}}',
        '{"tx": {}, "rx": {"X": 18446744073709551616}}',
        '{"tx": [], "rx": {}}',
    ],
)
def test_damaged_state_is_ignored_with_a_warning(tmp_path: Path, text: str) -> None:
    p = tmp_path / "f.json"
    p.write_text(text)
    state, warning = load_state(p)
    assert state == FreshnessState()
    assert str(p) in warning and "\n" not in warning
    assert p.read_text() == text  # left as it was for a post-mortem


def test_keeper_reserve_and_final() -> None:
    cmd, imu = DB.secured["DAMPER_COMMAND"], DB.secured["IMU"]
    a, v = Authenticator(cmd, KEY), Verifier(imu, KEY)
    k = FreshnessKeeper(
        {"DAMPER_COMMAND": a}, {"IMU": v}, FreshnessState({"DAMPER_COMMAND": 500}, {"IMU": 70})
    )
    assert (a.freshness, v.freshness) == (500, 70)
    assert k.due(0.0)
    assert k.reserve(0.0) == FreshnessState({"DAMPER_COMMAND": 500 + RESERVE}, {"IMU": 70})
    assert not k.due(0.0)
    a.freshness += RESERVE // 2 - 1
    assert not k.due(1.0)
    a.freshness += 1
    assert k.due(1.0)
    k.reserve(1.0)
    v.freshness += 3
    assert not k.due(1.0 + RX_RECORD_S - 0.1) and k.due(1.0 + RX_RECORD_S)
    assert k.final() == FreshnessState({"DAMPER_COMMAND": a.freshness}, {"IMU": 73})


def test_state_path_precedence(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, sts_config_path: Path
) -> None:
    cfg = load_config(sts_config_path)
    monkeypatch.delenv("STATE_DIRECTORY", raising=False)
    assert state_path(cfg) is None
    monkeypatch.setenv("STATE_DIRECTORY", f"{tmp_path}:/other")
    assert state_path(cfg) == tmp_path / "secoc-freshness.json"
    sec = cfg.security.model_copy(update={"freshness_file": "state/f.json"})
    assert (
        state_path(cfg.model_copy(update={"security": sec}))
        == sts_config_path.parent / "state/f.json"
    )


def _cfg(sts_config_path: Path, tmp_path: Path, state: Path) -> Config:
    key = tmp_path / "k.key"
    key.write_bytes(KEY.material)
    key.chmod(0o600)
    base = load_config(sts_config_path)
    sec = SecurityConfig(
        authenticate=["IMU", "DAMPER_COMMAND"], key_file=str(key), freshness_file=str(state)
    )
    bus = base.bus.model_copy(
        update={"interface": "virtual", "channel": f"fresh-{tmp_path.name}", "fd": True}
    )
    ctl = base.controller.model_copy(update={"trigger": "timer"})
    logging = base.logging.model_copy(update={"directory": str(tmp_path / "logs")})
    return base.model_copy(
        update={"security": sec, "bus": bus, "controller": ctl, "logging": logging}
    )


def _run(cfg: Config) -> Daemon:
    d = Daemon(cfg, bus_factory=lambda b: can.Bus(b.channel, interface="virtual"))
    asyncio.run(d.run(duration=0.1))
    return d


def test_daemon_records_its_freshness_and_the_next_one_goes_on_above(
    sts_config_path: Path, tmp_path: Path
) -> None:
    state = tmp_path / "secoc-freshness.json"
    cfg = _cfg(sts_config_path, tmp_path, state)
    first = _run(cfg)
    sent = first.io.authenticators["DAMPER_COMMAND"].freshness
    assert sent > 10  # it sent (failsafe) commands every cycle, secured
    data = json.loads(state.read_text())
    assert data["tx"] == {"DAMPER_COMMAND": sent} and data["rx"] == {"IMU": 0}
    second = Daemon(cfg, bus_factory=lambda b: can.Bus(b.channel, interface="virtual"))
    assert second.io.authenticators["DAMPER_COMMAND"].freshness == sent
    events = [e["message"] for p in first.runlog.files for e in read_events(p)]  # type: ignore[union-attr]
    assert any(f"SecOC freshness from {state}: DAMPER_COMMAND from 1" in m for m in events)


def test_daemon_starts_with_a_damaged_state_and_says_so(
    sts_config_path: Path, tmp_path: Path
) -> None:
    state = tmp_path / "secoc-freshness.json"
    state.write_text("not json")
    d = _run(_cfg(sts_config_path, tmp_path, state))
    events = [e["message"] for p in d.runlog.files for e in read_events(p)]  # type: ignore[union-attr]
    assert any("damaged SecOC freshness state ignored" in m for m in events)
    assert json.loads(state.read_text())["tx"]["DAMPER_COMMAND"] > 0


def test_unwritable_state_is_a_warning_not_a_stop(sts_config_path: Path, tmp_path: Path) -> None:
    state = tmp_path / "no-such-dir" / "f.json"
    d = _run(_cfg(sts_config_path, tmp_path, state))
    events = [e["message"] for p in d.runlog.files for e in read_events(p)]  # type: ignore[union-attr]
    assert any("SecOC freshness not recorded" in m for m in events)
    assert d.summary.cycles > 0
