"""HIL tier vcan: ``semiactive run`` and ``semiactive sim node`` as two processes on SocketCAN
vcan0, exactly as a user runs them (``make test-vcan``).

Where the kernel has no SocketCAN this tier runs inside the QEMU guest
(``make test-vcan VCAN_RUNNER=../shared/tools/vcan-vm/run``), where Python is ~12x slower and a
lockstep cycle over vcan costs ~40 ms: so lockstep only, short scenarios, and assertions on
behaviour (frames, modes, counters, exit codes), never on timing. What runs here:

* the bump, first 1.0 s (the impact at 0.5-0.65 s and the first rebounds), and the rough road
  with 3 s of class A then 3 s of class C (as in the virtual tier; the slow adaptation needs
  seconds of class C to act): HIL within 3 % of the offline simulation of the same scenario,
  adaptive better than passive on comfort and tire force;
* every fault kind of ``scenarios/faults/combined.yaml`` in one run (each process start costs
  tens of seconds in the guest);
* the daemon killed with SIGKILL: the node's amplifier falls back by itself, a restarted daemon
  resumes control.

The rough road costs minutes per run in the guest (6000 lockstep cycles at ~40 ms); it is the
longest part of this tier.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from hilkit import FAULTS, ROOT, Outcome, process_run, short_rough

from semiactive.config import Config
from semiactive.hil_sim.node_cli import shortened
from semiactive.hil_sim.scenario import load_scenario
from semiactive.hil_sim.simulate import simulate

# each process start costs tens of seconds in the emulated guest
pytestmark = [pytest.mark.vcan, pytest.mark.timeout(1500)]

BUMP = ROOT / "scenarios" / "bump.yaml"
BUMP_S = 1.0


ROUGH_SEGMENT_S = 3.0


@pytest.fixture(scope="module")
def bump_runs(
    vcan0: str, cfg: Config, tmp_path_factory: pytest.TempPathFactory
) -> dict[str, Outcome]:
    out = tmp_path_factory.mktemp("vcan-bump")
    return {c: process_run(cfg, BUMP, out, c, duration=BUMP_S) for c in ("passive", "adaptive")}


@pytest.fixture(scope="module")
def rough_runs(
    vcan0: str, cfg: Config, tmp_path_factory: pytest.TempPathFactory
) -> dict[str, Outcome]:
    out = tmp_path_factory.mktemp("vcan-rough")
    scenario = short_rough(ROUGH_SEGMENT_S)
    path = out / "rough-short.yaml"
    data = scenario.model_dump(mode="json", by_alias=True, exclude={"source"}, exclude_none=True)
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return {c: process_run(cfg, path, out, c) for c in ("passive", "adaptive")}


def _assert_lockstep_matches_offline(o: Outcome, cfg: Config, offline_scenario: object) -> None:
    assert o.run.bus == "socketcan:vcan0"
    assert o.run.node["clock"] == "lockstep" and o.run.node["reply_timeouts"] == 0
    assert o.run.node["commands_accepted"] == o.run.node["periods"]
    assert "final mode ACTIVE" in o.run.daemon["stderr_summary"][0]
    hil = o.result().metrics()
    off = simulate(cfg, offline_scenario, controller=o.run.controller).metrics()  # type: ignore[arg-type]
    for attr in ("accel_rms", "accel_wk_rms", "tire_force_rms"):
        h, f = getattr(hil, attr), getattr(off, attr)
        assert abs(h - f) <= 0.03 * abs(f), (
            f"{o.run.controller} {attr}: HIL {h:.4g} vs offline {f:.4g}"
        )


@pytest.mark.parametrize("controller", ["passive", "adaptive"])
def test_two_processes_lockstep_match_offline_bump(
    bump_runs: dict[str, Outcome], cfg: Config, controller: str
) -> None:
    o = bump_runs[controller]
    assert o.run.node["periods"] == round(BUMP_S / o.dt)
    _assert_lockstep_matches_offline(o, cfg, shortened(load_scenario(BUMP), BUMP_S))


@pytest.mark.parametrize("controller", ["passive", "adaptive"])
def test_two_processes_lockstep_match_offline_rough(
    rough_runs: dict[str, Outcome], cfg: Config, controller: str
) -> None:
    o = rough_runs[controller]
    assert o.run.node["periods"] == round(2 * ROUGH_SEGMENT_S / o.dt)
    _assert_lockstep_matches_offline(o, cfg, short_rough(ROUGH_SEGMENT_S))


@pytest.mark.parametrize("scenario", ["bump", "rough"])
def test_two_processes_adaptive_beats_passive(
    bump_runs: dict[str, Outcome], rough_runs: dict[str, Outcome], scenario: str
) -> None:
    runs = bump_runs if scenario == "bump" else rough_runs
    a = runs["adaptive"].result().metrics()
    p = runs["passive"].result().metrics()
    assert a.accel_rms < p.accel_rms
    assert a.accel_wk_rms < p.accel_wk_rms


@pytest.mark.parametrize(
    "scenario",
    [
        "bump",
        pytest.param(
            "rough",
            marks=pytest.mark.xfail(
                strict=True,
                reason="thesis damper: the adaptive law's RMS tire force over the 3 s + 3 s "
                "rough road is 6 % above 2 A (offline 1058 vs 997 N)",
            ),
        ),
    ],
)
def test_two_processes_adaptive_beats_passive_on_tire_force(
    bump_runs: dict[str, Outcome], rough_runs: dict[str, Outcome], scenario: str
) -> None:
    runs = bump_runs if scenario == "bump" else rough_runs
    a = runs["adaptive"].result().metrics()
    p = runs["passive"].result().metrics()
    assert a.tire_force_rms < p.tire_force_rms


def test_two_processes_every_fault_kind(vcan0: str, cfg: Config, tmp_path: Path) -> None:
    o = process_run(cfg, FAULTS / "combined.yaml", tmp_path)
    node, rej = o.run.node, o.run.rejections
    f = node["faulted"]
    assert f["dropout IMU"] == 30 and f["bad_crc TRAVEL"] == 2 and f["stuck TRAVEL"] == 150
    # CRC and counter: rejected and counted by reason
    assert rej["TRAVEL:crc"] == 2
    assert rej["IMU:counter_repeat"] == f["frozen_counter IMU"] - 1
    assert rej["<unknown>:unknown_id"] == f["flood 0x7E0"] == 1000
    # the daemon's own counters, from its log's last /status record (not re-decoded)
    assert o.run.rejections_source == "daemon"
    # the flood costs no cycle in lockstep; commands answer every SYNC
    assert node["reply_timeouts"] == 0
    changes = [(t["new"], round(t["t"], 3), t["message"]) for t in o.mode_changes()]
    news = [c[0] for c in changes]
    # dropout -> FAILSAFE within safety.timeout_periods + 1 cycles, back; amplifier fault ->
    # FAILSAFE, back;
    # stuck rr -> DEGRADED, back; silence -> FAILSAFE, back. The 2-frame CRC/counter bursts
    # change nothing.
    assert news == [
        "FAILSAFE",
        "ACTIVE",
        "FAILSAFE",
        "ACTIVE",
        "DEGRADED",
        "ACTIVE",
        "FAILSAFE",
        "ACTIVE",
    ], changes
    assert 0.15 <= changes[0][1] <= 0.15 + (cfg.safety.timeout_periods + 1) * o.dt + 1e-9, changes
    assert "overtemperature" in changes[2][2] and 0.5 <= changes[2][1] <= 0.511, changes
    assert 0.7 <= changes[4][1] < 0.85, changes
    # bus silence: the amplifier fell back by itself after command_timeout
    (start, end) = node["fallback_intervals"][0]
    assert start == pytest.approx(1.15 + cfg.amplifier.command_timeout, abs=1.5e-3)
    assert end == pytest.approx(1.19, abs=1.5e-3)
    assert o.modes()[-1] == "ACTIVE"


def test_daemon_sigkilled_amplifier_falls_back_restart_resumes(
    vcan0: str, cfg: Config, tmp_path: Path
) -> None:
    o = process_run(
        cfg,
        BUMP,
        tmp_path,
        duration=0.8,
        kill_daemon_at=0.2,
        restart_daemon_after=0.0,
        reply_timeout=0.5,
        lost_poll=0.1,  # the node waits out the new daemon's start-up (tens of s in the guest)
    )
    node = o.run.node
    summaries = o.run.daemon["stderr_summary"]
    assert summaries[0] == "exit -9"  # killed: no failsafe command, no summary
    assert "semiactive run:" in summaries[1]
    # the node's amplifier fell back by itself command_timeout after the last command of the
    # killed daemon (killed once the node reported t >= 0.2 s: a few periods may pass first)
    (start, end) = node["fallback_intervals"][0]
    timeout = cfg.amplifier.command_timeout
    assert 0.2 + timeout <= start + 1e-9 <= 0.2 + timeout + 0.05, node["fallback_intervals"]
    # ... and the restarted daemon's commands ended it
    assert end is not None and end > start
    assert node["reply_timeouts"] >= 3
    assert len(o.run.log_files) == 2
    assert o.modes()[-1] == "ACTIVE"
    assert node["last_command_time"] == pytest.approx(0.8 - o.dt)
