"""HIL tier virtual: the daemon and the vehicle node in one process on python-can's virtual bus.

Lockstep everywhere except where real time is the point (bus flood, counted). Scenario lengths:
the bump is the full thesis scenario (3 s: the body settles); the rough road is
``scenarios/rough.yaml`` with 3 s of class A then 3 s of class C (metrics from 1 s), the
shortest that still holds both road classes and several seconds of each for the RMS figures.
The fault scenarios are ``scenarios/faults/*.yaml`` (1-1.5 s each).
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import pytest
from hilkit import Outcome, fault_scenario, short_rough, virtual_run

from semiactive.config import Config
from semiactive.firmware_interface.codec import Database
from semiactive.hil import logread
from semiactive.hil_sim.scenario import Scenario, load_scenario
from semiactive.hil_sim.simulate import simulate

MATCH_PERCENT = 3.0
COMPARED = ("accel_rms", "accel_wk_rms", "tire_force_rms")


def _first_transition(o: Outcome, new: str, after: float) -> dict:
    for t in o.transitions():
        if t["new"] == new and t["corner"] is None and t["t"] >= after - 1e-9:
            return t
    raise AssertionError(f"no transition to {new} after {after} s: {o.transitions()}")


def _no_bus_alarm(o: Outcome) -> None:
    """The bus monitor raised nothing: no second sender, no implausible heave (issue 14.14)."""
    d = o.run.daemon
    assert d["bus_alarms"] == 0 and d["bus_evidence"] == {}, d["bus_evidence"]
    assert d["heave_residual_ratio_max"] < 1.0


def _cycles_between(o: Outcome, t0: float, t1: float) -> list[dict]:
    """Cycle records with ``t0 <= t < t1`` on the daemon's (lockstep) clock."""
    eps = o.dt / 2
    out = [c for c in o.data.cycles if t0 - eps <= c["t"] < t1 - eps]
    assert out, f"no cycles in [{t0}, {t1})"
    return out


# ---- rough and bump: HIL == offline within 3 %, adaptive beats passive ---------------------


@pytest.fixture(scope="module", params=["bump", "rough"])
def road_runs(
    request: pytest.FixtureRequest, cfg: Config, tmp_path_factory: pytest.TempPathFactory
) -> tuple[Scenario, dict[str, Outcome]]:
    scenario = load_scenario("bump") if request.param == "bump" else short_rough(3.0)
    out = tmp_path_factory.mktemp(f"hil-{request.param}")
    return scenario, {c: virtual_run(cfg, scenario, out, c) for c in ("passive", "adaptive")}


@pytest.mark.parametrize("controller", ["passive", "adaptive"])
def test_lockstep_metrics_match_the_offline_simulation(
    road_runs: tuple[Scenario, dict[str, Outcome]], cfg: Config, controller: str
) -> None:
    scenario, runs = road_runs
    o = runs[controller]
    assert o.run.node["reply_timeouts"] == 0
    assert o.run.node["commands_accepted"] == o.run.node["periods"]
    _no_bus_alarm(o)
    hil = o.result().metrics()
    off = simulate(cfg, scenario, controller=controller).metrics()
    for attr in COMPARED:
        h, f = getattr(hil, attr), getattr(off, attr)
        assert abs(h - f) <= MATCH_PERCENT / 100 * abs(f), (
            f"{scenario.name} {controller} {attr}: HIL {h:.4g} vs offline {f:.4g}"
        )


def test_adaptive_beats_passive_on_comfort(
    road_runs: tuple[Scenario, dict[str, Outcome]],
) -> None:
    scenario, runs = road_runs
    a, p = runs["adaptive"].result().metrics(), runs["passive"].result().metrics()
    assert a.accel_wk_rms < p.accel_wk_rms, f"{scenario.name}: {a} vs passive {p}"


ROUGH_HANDLING = (
    "on the thesis damper (2 A a medium setting) the adaptive law's RMS tire force over the "
    "3 s + 3 s rough road is 6 % above 2 A (1074 vs 1013 N; the 20 s road of "
    "test_sim_closed_loop: 2.3 % below); it was below against the earlier, firmer damper"
)


def test_adaptive_beats_passive_on_handling(
    road_runs: tuple[Scenario, dict[str, Outcome]], request: pytest.FixtureRequest
) -> None:
    scenario, runs = road_runs
    if scenario.name != "bump":
        request.applymarker(pytest.mark.xfail(strict=True, reason=ROUGH_HANDLING))
    a, p = runs["adaptive"].result().metrics(), runs["passive"].result().metrics()
    assert a.tire_force_rms < p.tire_force_rms, (
        f"{scenario.name}: adaptive RMS dynamic tire force {a.tire_force_rms:.0f} N vs passive "
        f"{p.tire_force_rms:.0f} N"
    )


# ---- faults ----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def out_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("hil-faults")


def test_sensor_dropout_failsafe_within_the_timeout_no_current_step_and_recovery(
    cfg: Config, out_dir: Path
) -> None:
    """FAILSAFE once a message has had no valid frame for safety.timeout_periods (10 periods,
    10 ms for IMU and TRAVEL: the frame before the dropout came 1 period before it starts, so
    the change is at most timeout_periods + 1 cycles after the start); commands keep flowing;
    the currents ramp (no step, no i_max pulse on recovery: issue 14.1); back to ACTIVE after
    valid_after good frames and recover_cycles valid cycles."""
    o = virtual_run(cfg, fault_scenario("dropout"), out_dir / "dropout")
    safety = cfg.safety
    ramp = safety.current_ramp_rate * o.dt
    assert o.run.node["faulted"] == {"dropout IMU": 50, "dropout TRAVEL": 30}
    for start, length in ((0.5, 0.05), (1.0, 0.03)):
        fs = _first_transition(o, "FAILSAFE", start)
        assert start + safety.hold_periods * o.dt < fs["t"]  # bridged by the hold first
        assert fs["t"] <= start + (safety.timeout_periods + 1) * o.dt + 1e-9, fs
        assert "lost: not valid for" in fs["reason"] and "stale: no frame arrived" in fs["reason"]
        back = _first_transition(o, "ACTIVE", start)
        recover = (safety.valid_after + safety.recover_cycles + 1) * o.dt
        assert start + length < back["t"] <= start + length + recover + 1e-9, back
    # commands kept flowing: one accepted per period, none missing
    assert o.run.node["commands_accepted"] == o.run.node["periods"]
    assert o.run.node["fallback_periods"] == 0
    during = _cycles_between(o, 0.51, 0.55)
    _no_bus_alarm(o)
    assert all(c["mode"] == "FAILSAFE" and c["sent"] for c in during)
    # at the failsafe current once the ramp from wherever control left it is over
    n_ramp = math.ceil(cfg.amplifier.max_current / ramp)
    settled = _cycles_between(o, 0.5 + (safety.hold_periods + n_ramp) * o.dt, 0.55)
    assert all(c["current"] == [safety.failsafe_current] * 4 for c in settled)
    # no mode change is a step: from the pause of control until the failsafe current, and from
    # each recovery through the estimator's warm-up (the 4.2 A pulses at 0.020, 0.552
    # and 1.032 s) into the ramp
    cycles = o.data.cycles
    warm = math.ceil(safety.estimator_warmup / o.dt - 1e-9)
    for t in [*o.mode_changes(), _first_transition(o, "ACTIVE", 0.0)]:
        k = t["cycle_index"]
        lo, hi = (
            (k - (safety.timeout_periods - safety.hold_periods) - 2, k + n_ramp)
            if t["new"] == "FAILSAFE"
            else (k - 1, k + warm + 3)
        )
        currents = [c["current"] for c in cycles[lo:hi]]
        steps = [
            max(abs(a - b) for a, b in zip(x, y, strict=True))
            for x, y in itertools.pairwise(currents)
        ]
        assert max(steps) <= ramp + 1e-9, (t, currents)
        if t["new"] == "ACTIVE":
            assert all(c == [safety.failsafe_current] * 4 for c in currents[1 : warm + 1])
    assert o.modes()[-1] == "ACTIVE"


def test_stuck_travel_degrades_that_corner_only(cfg: Config, out_dir: Path) -> None:
    o = virtual_run(cfg, fault_scenario("stuck"), out_dir / "stuck")
    assert o.run.node["faulted"]["stuck TRAVEL"] == 200
    corner = [t for t in o.transitions() if t["corner"] == "fl"]
    assert corner and 0.5 <= corner[0]["t"] < 0.7, o.transitions()
    during = _cycles_between(o, 0.65, 0.7)
    assert all(c["failsafe"] == [True, False, False, False] for c in during)
    assert all(c["mode"] == "DEGRADED" for c in during)
    assert o.modes()[-1] == "ACTIVE"
    assert o.mode_changes() == [t for t in o.mode_changes() if t["new"] in ("DEGRADED", "ACTIVE")]
    _no_bus_alarm(o)


def test_crc_and_counter_faults_rejected_and_counted_no_flapping(
    cfg: Config, db: Database, out_dir: Path
) -> None:
    o = virtual_run(cfg, fault_scenario("crc_counter"), out_dir / "crc")
    node, rej = o.run.node["faulted"], o.run.rejections
    assert node["bad_crc IMU"] == 2 and node["bad_crc TRAVEL"] == 20
    # every corrupted frame is rejected and counted as such, nothing else is
    assert rej["IMU:crc"] == 2 and rej["TRAVEL:crc"] == 20
    # a frozen counter: the first frame is legit, the repeats are rejected (until the message
    # goes stale and the receiver takes a new counter reference)
    assert rej["TRAVEL:counter_repeat"] == node["frozen_counter TRAVEL"] - 1
    assert 1 <= rej["IMU:counter_repeat"] < node["frozen_counter IMU"]
    assert set(rej) == {"IMU:crc", "TRAVEL:crc", "IMU:counter_repeat", "TRAVEL:counter_repeat"}
    # what two-process runs use: the daemon's own counters from the log's last /status record
    # (the contract hil.twoprocess reads first), and the same counts re-checked from the frames
    assert logread.rejections_from_status(o.run.log_files) == rej
    assert logread.replay_rejections(o.data, db, cfg, lockstep=True) == rej
    # the 2-frame bursts change nothing; each 20 ms burst: one FAILSAFE, one recovery
    changes = [(t["new"], round(t["t"], 3)) for t in o.mode_changes()]
    assert [c[0] for c in changes] == ["FAILSAFE", "ACTIVE", "FAILSAFE", "ACTIVE"], changes
    assert 0.7 <= changes[0][1] < 0.72 and 1.0 <= changes[2][1] < 1.02, changes
    # the reasons say what happened (issue 14.2), not "stale" for all
    reasons = [t["reason"] for t in o.mode_changes() if t["new"] == "FAILSAFE"]
    assert "travel lost: not valid for" in reasons[0] and "rejected (crc " in reasons[0]
    assert "IMU lost: not valid for" in reasons[1] and "rejected (counter_repeat " in reasons[1]
    _no_bus_alarm(o)


def test_amplifier_fault_bit_failsafe(cfg: Config, out_dir: Path) -> None:
    o = virtual_run(cfg, fault_scenario("amplifier"), out_dir / "amp")
    fs = _first_transition(o, "FAILSAFE", 0.5)
    assert "overtemperature" in fs["message"] and fs["t"] <= 0.5 + 0.011, fs
    assert all(c["mode"] == "FAILSAFE" for c in _cycles_between(o, 0.51, 0.6))
    assert _first_transition(o, "ACTIVE", 0.6)["t"] <= 0.62
    _no_bus_alarm(o)
    assert o.modes()[-1] == "ACTIVE"


def test_bus_silence_amplifier_falls_back_by_itself(cfg: Config, out_dir: Path) -> None:
    o = virtual_run(cfg, fault_scenario("silence"), out_dir / "silence")
    node = o.run.node
    # no SYNC for 40 periods: no commands, the amplifier falls back after command_timeout
    (start, end) = node["fallback_intervals"][0]
    assert start == pytest.approx(0.5 + cfg.amplifier.command_timeout, abs=1.5e-3)
    assert end == pytest.approx(0.54, abs=1.5e-3)
    assert node["fallback_periods"] == round((end - start) / o.dt)
    assert _first_transition(o, "FAILSAFE", 0.5)["t"] >= 0.54  # first cycle after the silence
    _no_bus_alarm(o)
    assert o.modes()[-1] == "ACTIVE"


def test_bus_flood_lockstep_no_missed_cycle(cfg: Config, out_dir: Path) -> None:
    o = virtual_run(cfg, fault_scenario("flood"), out_dir / "flood-lockstep")
    node = o.run.node
    assert node["faulted"]["flood 0x7E0"] == 5000  # 10 kHz for 0.5 s
    assert o.run.rejections == {"<unknown>:unknown_id": 5000}
    assert node["reply_timeouts"] == 0 and node["commands_accepted"] == node["periods"]
    assert len(o.data.cycles) == node["periods"]
    assert set(o.modes()[50:]) == {"ACTIVE"}
    _no_bus_alarm(o)


def test_bus_flood_real_time_counted(cfg: Config, out_dir: Path) -> None:
    o = virtual_run(cfg, fault_scenario("flood"), out_dir / "flood-rt", lockstep=False)
    node, daemon = o.run.node, o.run.daemon
    assert node["clock"] == "realtime" and node["ticks"] > 0
    # every foreign frame the daemon received is rejected and counted (frames still queued
    # when the run stopped were never received)
    received = sum(1 for f in o.data.rx_frames if f[1] == 0x7E0)
    assert daemon["log_dropped"] == 0
    assert o.run.rejections["<unknown>:unknown_id"] == received
    assert 0 < received <= node["faulted"]["flood 0x7E0"]
    # whatever this machine manages, the misses are counted and reported, never hidden
    assert node["late_ticks"] >= 0 and node["missed_periods"] >= node["late_ticks"]
    assert daemon["lateness"]["samples"] == daemon["cycles"] > 0
    # every deadline of the run either ran a cycle or is counted as missed
    deadlines = daemon["cycles"] + daemon["missed_deadlines"]
    assert deadlines >= 0.95 * node["wall_time"] / o.dt
    _no_bus_alarm(o)


def test_a_spoofer_is_found_within_a_few_cycles_and_the_daemon_fails_safe(
    cfg: Config, out_dir: Path
) -> None:
    # issue 14.14: one forged IMU frame per period, good CRC, the next counter, before the
    # real one. Before: accepted 200/200, the real frames rejected, mode ACTIVE throughout.
    o = virtual_run(cfg, fault_scenario("spoof"), out_dir / "spoof")
    forged = o.run.node["faulted"]["spoof IMU"]
    assert 200 <= forged <= 201 and o.run.node["frames_sent"]["<spoof>"] == forged
    assert o.run.rejections == {"IMU:counter_repeat": forged}  # the real frames lose...
    fs = _first_transition(o, "FAILSAFE", 0.0)
    assert 0.4 <= fs["t"] <= 0.4 + 10 * o.dt, fs  # ... but the pattern gives the spoofer away
    assert "bus alarm: two senders of IMU" in fs["reason"], fs
    during = _cycles_between(o, fs["t"] + o.dt, 1.6)  # the attack and the 1 s hold after it
    assert all(c["mode"] == "FAILSAFE" for c in during)
    # at the failsafe current once the ramp from wherever control left it is over
    n_ramp = math.ceil(cfg.amplifier.max_current / (cfg.safety.current_ramp_rate * o.dt))
    settled = _cycles_between(o, fs["t"] + (n_ramp + 1) * o.dt, 1.6)
    assert all(c["current"] == [cfg.safety.failsafe_current] * 4 for c in settled)
    d = o.run.daemon
    assert d["bus_alarms"] == 1
    assert set(d["bus_evidence"]) == {"two_senders IMU", "implausible IMU"}
    assert d["heave_residual_ratio_max"] > 5  # 49 m/s^2 against a few m/s^2 of suspension
    back = _first_transition(o, "ACTIVE", 0.6)
    assert 1.6 <= back["t"] < 1.75, back
    assert o.modes()[-1] == "ACTIVE"
    assert [e["message"] for e in o.data.events if e["kind"] == "bus_alarm"][-1] == (
        "bus alarm cleared: no more evidence"
    )


def test_daemon_killed_amplifier_falls_back_and_restart_resumes(cfg: Config, out_dir: Path) -> None:
    scenario = fault_scenario("silence").model_copy(update={"faults": [], "name": "kill"})
    o = virtual_run(
        cfg,
        scenario,
        out_dir / "kill",
        kill_daemon_at=0.3,
        restart_daemon_after=0.2,
        reply_timeout=0.05,
    )
    node = o.run.node
    (start, end) = node["fallback_intervals"][0]
    # the last command came in the period before the kill; fallback after command_timeout
    assert start == pytest.approx(0.3 + cfg.amplifier.command_timeout, abs=2.5e-3)
    # the restarted daemon's commands end the fallback once its sensors are valid again
    assert 0.5 - 1e-9 <= end < 0.6
    assert node["last_command_time"] == pytest.approx(scenario.total_duration - o.dt)
    assert len(o.run.log_files) == 2
    assert o.modes()[-1] == "ACTIVE"


# ---- the command ------------------------------------------------------------------------------


def test_hil_run_command_prints_the_table_and_writes_logs_and_plots(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from semiactive.cli import main

    out = tmp_path / "hil-out"
    argv = [
        "hil",
        "run",
        "--scenario",
        "bump",
        "--lockstep",
        "--duration",
        "1.0",
        "--controllers",
        "passive,adaptive",
        "--out",
        str(out),
    ]
    assert main([*argv, "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["bus"] == "virtual" and data["lockstep"] is True
    ctl = data["metrics"]["controllers"]
    assert set(ctl) == {"passive", "adaptive"} and "percent_change" in ctl["adaptive"]
    for name in ("passive", "adaptive"):
        run = data["runs"][name]
        assert [t["new"] for t in run["transitions"]] == ["WAIT_SENSORS", "ACTIVE"]
        assert run["rejections"] == {} and run["rejections_source"] == "daemon"
        assert all(Path(p).is_file() for p in run["log_files"])
    assert [Path(p).name for p in data["plots"]] == ["bump-quarter-fig4.10.png"]
    assert main([*argv, "--no-plots"]) == 0
    text = capsys.readouterr().out
    assert "Wk-weighted RMS accel" in text and "mode WAIT_SENSORS -> ACTIVE" in text
    # the second run replaced the first one's logs instead of adding to them
    assert len(list((out / "bump" / "adaptive").glob("*.mcap"))) == 1
