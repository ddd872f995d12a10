"""The vehicle node's pure core (semiactive.hil_sim.node) and its fault timeline, no bus."""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any

import can
import pytest
import yaml

from semiactive.cli import main
from semiactive.config import Config, load_config
from semiactive.firmware_interface.codec import FrameEncoder, FrameReceiver, RejectReason
from semiactive.firmware_interface.frames import (
    AmplifierFault,
    AmplifierStatus,
    ControllerMode,
    DamperCommand,
    ImuSample,
    SyncFrame,
    TravelSample,
)
from semiactive.hil.vcan import socketcan_status
from semiactive.hil_sim.faults import FaultTimeline
from semiactive.hil_sim.node import LockstepClock, NodeError, VehicleNodeCore
from semiactive.hil_sim.scenario import ScenarioError, parse_scenario

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def cfg() -> Config:
    return load_config(ROOT / "config" / "sts.yaml")


def scenario(faults: list[dict[str, Any]] | None = None, vehicle: str = "full", t: float = 0.1):
    return parse_scenario(
        {
            "name": "unit",
            "vehicle": vehicle,
            "speed": 10.0,
            "duration": t,
            "seed": 5,
            "road": {"segments": [{"kind": "iso8608", "class": "B", "duration": t}]},
            "faults": faults or [],
        },
        source="unit.yaml",
    )


def names(core: VehicleNodeCore, frames: list[can.Message]) -> list[str]:
    out = []
    for m in frames:
        spec = core.db.spec_by_id(m.arbitration_id)
        out.append(spec.name if spec else f"0x{m.arbitration_id:X}")
    return out


def run_periods(core: VehicleNodeCore, n: int) -> list[list[can.Message]]:
    out = [core.start()] if core.k == 0 else []
    while len(out) < n:
        out.append(core.step())
    return out


def command(core: VehicleNodeCore, enc: FrameEncoder, duty: float, cycle: int | None) -> None:
    msg = enc.encode(DamperCommand((duty,) * 4, True, ControllerMode.ACTIVE, cycle))
    assert core.receive(msg) is not None


# ---- schema ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("fault", "message"),
    [
        ({"kind": "explode", "at": 0, "duration": 1}, "faults.0"),
        ({"kind": "dropout", "target": "imu", "at": 0, "duration": 0}, "greater than 0"),
        ({"kind": "dropout", "target": "gps", "at": 0, "duration": 1}, "faults.0.dropout.target"),
        ({"kind": "stuck", "target": "imu", "corner": "fl", "at": 0, "duration": 1}, "per-corner"),
        ({"kind": "amplifier_fault", "fault": "open_coil", "at": 0, "duration": 1}, "corner"),
        ({"kind": "amplifier_fault", "corner": "fl", "at": 0, "duration": 1}, "every channel"),
        ({"kind": "flood", "rate_hz": 1e6, "at": 0, "duration": 1}, "rate_hz"),
        ({"kind": "bus_silence", "at": -1, "duration": 1}, "faults.0.bus_silence.at"),
        ({"kind": "spoof", "at": 0, "duration": 1, "every": 0}, "faults.0.spoof.every"),
        ({"kind": "spoof", "at": 0, "duration": 1, "heave_accel": 60}, "spoof.heave_accel"),
    ],
)
def test_bad_fault_entries_are_refused_naming_the_key(fault: dict, message: str) -> None:
    with pytest.raises(ScenarioError) as err:
        scenario([fault])
    assert "unit.yaml: faults.0" in str(err.value) and message in str(err.value)


def test_speed_profile_interpolates_and_must_increase() -> None:
    import numpy as np

    sc = scenario().model_copy(
        update={
            "speed_profile": parse_scenario(
                {
                    **scenario().model_dump(by_alias=True, exclude={"source"}),
                    "speed_profile": [{"t": 0, "speed": 10}, {"t": 1, "speed": 20}],
                }
            ).speed_profile
        }
    )
    assert sc.speed_at(np.array([0.0, 0.5, 2.0])).tolist() == [10.0, 15.0, 20.0]
    with pytest.raises(ScenarioError, match="speed_profile times must increase"):
        parse_scenario(
            {
                **scenario().model_dump(by_alias=True, exclude={"source"}),
                "speed_profile": [{"t": 1, "speed": 10}, {"t": 1, "speed": 20}],
            }
        )


def test_frame_faults_on_unprotected_messages_or_dbc_ids_are_refused(cfg: Config) -> None:
    with pytest.raises(ScenarioError, match="WHEEL_LOAD has no counter/CRC"):
        VehicleNodeCore(
            cfg, scenario([{"kind": "bad_crc", "target": "wheel_load", "at": 0, "duration": 1}])
        )
    with pytest.raises(ScenarioError, match="0x030 is a DBC message"):
        VehicleNodeCore(cfg, scenario([{"kind": "flood", "can_id": 0x30, "at": 0, "duration": 1}]))


def test_fault_window_is_half_open() -> None:
    tl = FaultTimeline(scenario([{"kind": "bus_silence", "at": 0.01, "duration": 0.02}]).faults)
    assert [tl.silent(t) for t in (0.0099, 0.01, 0.0299, 0.03)] == [False, True, True, False]


# ---- frames and cycle times -----------------------------------------------------------------


def test_frames_follow_the_dbc_cycle_times(cfg: Config) -> None:
    core = VehicleNodeCore(cfg, scenario())
    periods = run_periods(core, 21)
    first = names(core, periods[0])
    assert first == ["IMU", "TRAVEL", "WHEEL_LOAD", "AMPLIFIER_STATUS", "VEHICLE_SPEED"]
    assert names(core, periods[1]) == ["IMU", "TRAVEL"]
    assert names(core, periods[10]) == ["IMU", "TRAVEL", "WHEEL_LOAD", "AMPLIFIER_STATUS"]
    assert names(core, periods[20]) == first
    rx = FrameReceiver(core.db, cfg.safety)
    for k, frames in enumerate(periods):
        for m in frames:
            assert rx.receive(m, k * core.dt) is not None, rx.last_rejection


def test_quarter_car_is_one_corner_seen_four_times(cfg: Config) -> None:
    core = VehicleNodeCore(cfg, scenario(vehicle="quarter"))
    rx = FrameReceiver(core.db, cfg.safety)
    for frames in run_periods(core, 30):
        for m in frames:
            rx.receive(m, core.t)
    travel = rx.latest(TravelSample)
    assert travel is not None and len(set(travel.travel)) == 1 and travel.travel[0] != 0.0


# ---- faults on the frames -------------------------------------------------------------------


def test_dropout_and_silence_remove_frames(cfg: Config) -> None:
    core = VehicleNodeCore(
        cfg,
        scenario(
            [
                {"kind": "dropout", "target": "imu", "at": 0.0105, "duration": 0.005},
                {"kind": "bus_silence", "at": 0.0305, "duration": 0.003},
            ]
        ),
    )
    periods = run_periods(core, 40)
    imu_periods = [k for k, fr in enumerate(periods) if "IMU" in names(core, fr)]
    assert [k for k in range(40) if k not in imu_periods] == [11, 12, 13, 14, 15, 31, 32, 33]
    assert all(periods[k] == [] for k in (31, 32, 33))
    assert core.stats.faulted["dropout IMU"] == 5
    assert core.stats.faulted["bus_silence TRAVEL"] == 3


def test_bad_crc_and_frozen_counter_are_what_the_receiver_rejects(cfg: Config) -> None:
    core = VehicleNodeCore(
        cfg,
        scenario(
            [
                {"kind": "bad_crc", "target": "imu", "at": 0.0095, "duration": 0.002},
                {"kind": "frozen_counter", "target": "travel", "at": 0.0195, "duration": 0.003},
            ]
        ),
    )
    rx = FrameReceiver(core.db, cfg.safety)
    for k, frames in enumerate(run_periods(core, 30)):
        for m in frames:
            rx.receive(m, k * core.dt)
    assert rx.rejections == {
        ("IMU", RejectReason.CRC): 2,
        ("TRAVEL", RejectReason.COUNTER_REPEAT): 2,
    }
    assert core.stats.faulted["bad_crc IMU"] == 2
    assert core.stats.faulted["frozen_counter TRAVEL"] == 3


def test_stuck_holds_one_corner_and_releases_it(cfg: Config) -> None:
    core = VehicleNodeCore(
        cfg,
        scenario(
            [
                {
                    "kind": "stuck",
                    "target": "travel",
                    "corner": "rl",
                    "at": 0.0195,
                    "duration": 0.0205,
                },
            ],
            t=0.2,
        ),
    )
    rx = FrameReceiver(core.db, cfg.safety)
    seen: list[tuple[float, ...]] = []
    for k, frames in enumerate(run_periods(core, 60)):
        for m in frames:
            s = rx.receive(m, k * core.dt)
            if isinstance(s, TravelSample):
                seen.append(s.travel)
    stuck = [s[2] for s in seen[20:40]]
    assert len(set(stuck)) == 1
    assert len({s[0] for s in seen[20:40]}) > 1  # the others move on
    assert len({s[2] for s in seen[40:60]}) > 1  # released
    assert rx.stats.rejected == 0  # a stuck value is a good frame


def test_flood_sends_rate_times_period_foreign_frames(cfg: Config) -> None:
    core = VehicleNodeCore(
        cfg,
        scenario(
            [
                {"kind": "flood", "at": 0.0, "duration": 0.0095, "rate_hz": 2500, "can_id": 0x7E0},
            ]
        ),
    )
    periods = run_periods(core, 12)
    foreign = [sum(m.arbitration_id == 0x7E0 for m in fr) for fr in periods]
    assert sum(foreign) == 25 and max(foreign) == 3 and foreign[10:] == [0, 0]


# ---- amplifier contract on the node ---------------------------------------------------------


def _status(core: VehicleNodeCore, rx: FrameReceiver, frames: list[can.Message]) -> Any:
    for m in frames:
        s = rx.receive(m, core.t)
        if isinstance(s, AmplifierStatus):
            return s
    return None


def test_amplifier_falls_back_without_commands_and_applies_them(cfg: Config) -> None:
    core = VehicleNodeCore(cfg, scenario(t=0.2))
    enc = FrameEncoder(core.db)
    rx = FrameReceiver(core.db, cfg.safety)
    first = _status(core, rx, core.start())
    assert first.faults & AmplifierFault.COMMAND_TIMEOUT
    fallback = cfg.amplifier.fallback_duty * cfg.amplifier.corners["fl"].gain
    assert core.amplifier.output(core.t).current[0] == pytest.approx(fallback)
    status = None
    for _ in range(30):  # commands every period for 30 ms: applied, no timeout bit
        command(core, enc, 0.25, None)
        s = _status(core, rx, core.step())
        status = s or status
    assert status is not None and not status.faults
    assert core.amplifier.output(core.t).current[0] == pytest.approx(0.25 * 4.2)
    for _ in range(round(cfg.amplifier.command_timeout / core.dt) + 1):
        core.step()  # silence from the controller
    assert core.amplifier.output(core.t).fallback
    assert core.stats.fallback_intervals[-1][1] is None
    bad = bytearray(enc.encode(DamperCommand((0.5,) * 4)).data)
    bad[0] ^= 1
    assert (
        core.receive(can.Message(arbitration_id=0x20, data=bytes(bad), is_extended_id=False))
        is None
    )
    assert core.stats.commands_rejected == {"crc": 1}
    assert core.amplifier.output(core.t).faults & AmplifierFault.COMMAND_INVALID


def test_amplifier_fault_switches_the_coils_off(cfg: Config) -> None:
    core = VehicleNodeCore(
        cfg,
        scenario(
            [
                {
                    "kind": "amplifier_fault",
                    "fault": "open_coil",
                    "corner": "fr",
                    "at": 0.0,
                    "duration": 0.05,
                },
            ]
        ),
    )
    rx = FrameReceiver(core.db, cfg.safety)
    s = _status(core, rx, core.start())
    assert s.faults & AmplifierFault.OPEN_COIL and s.channel_faults == (False, True, False, False)
    core.step()
    assert core.plant.coil.current[1] == 0.0 and core.plant.coil.current[0] > 0.0


# ---- lockstep clock over a fake bus ---------------------------------------------------------


class _Bus:
    """Answers each SYNC with a command echoing it (or not, when ``deaf``)."""

    def __init__(self, core: VehicleNodeCore, answer_until: int | None = None) -> None:
        self.enc = FrameEncoder(core.db)
        self.rx = FrameReceiver(core.db, accept={SyncFrame, ImuSample})
        self.inbox: list[can.Message] = []
        self.answer_until = answer_until
        self.syncs = 0
        self.channel_info = "fake"

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        s = self.rx.receive(msg, 0.0)
        if isinstance(s, SyncFrame):
            self.syncs += 1
            if self.answer_until is None or self.syncs <= self.answer_until:
                self.inbox.append(self.enc.encode(DamperCommand((0.3,) * 4, sync_cycle=s.cycle)))

    def recv(self, timeout: float | None = None) -> can.Message | None:
        return self.inbox.pop(0) if self.inbox else None


def test_lockstep_answers_each_sync_and_counts_the_unanswered(cfg: Config) -> None:
    core = VehicleNodeCore(cfg, scenario(t=0.06))
    bus = _Bus(core, answer_until=30)
    stats = LockstepClock(core, bus, reply_timeout=0.001, lost_after=3, lost_poll=0.0001).run()
    assert stats.periods == 60 and stats.commands_accepted == 30
    assert stats.reply_timeouts == 30 and stats.sync_sent == 60
    # the amplifier falls back once more than command_timeout passed since the last answered
    # cycle (29 ms): at the first period after 49 ms
    assert stats.fallback_intervals == [[pytest.approx(0.050), None]]


def test_lockstep_without_a_daemon_says_so(cfg: Config) -> None:
    core = VehicleNodeCore(cfg, scenario(t=0.05))
    clock = LockstepClock(
        core, _Bus(core, answer_until=0), reply_timeout=0.01, startup_timeout=0.05
    )
    with pytest.raises(NodeError, match="is the daemon running on this bus with --trigger sync"):
        clock.run(threading.Event())


# ---- CLI and SocketCAN detection ------------------------------------------------------------


def test_cli_refuses_a_virtual_bus_for_a_separate_node(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sim", "node", "--scenario", "bump", "--bus", "virtual:x"]) == 2
    assert "virtual bus only reaches this process" in capsys.readouterr().err


def test_cli_hil_run_refuses_a_socketcan_bus_that_is_not_there(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    assert (
        main(
            [
                "hil",
                "run",
                "--scenario",
                "bump",
                "--bus",
                "socketcan:nosuch9",
                "--out",
                str(tmp_path / "o"),
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert "--bus socketcan:nosuch9:" in err and "use --bus virtual" in err
    assert not (tmp_path / "o").exists()


def test_cli_bad_scenario_file_is_a_clear_error(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(
        yaml.safe_dump(
            {
                **scenario().model_dump(by_alias=True, exclude={"source"}),
                "faults": [
                    {"kind": "stuck", "target": "speed", "at": 0, "duration": 1, "corner": "fl"}
                ],
            }
        )
    )
    assert main(["hil", "run", "--scenario", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "faults.0.stuck" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_socketcan_detection_reports_why_not() -> None:
    status = socketcan_status("nosuch9")
    assert not status.ok and status.reason
    assert ("no SocketCAN" in status.reason) or ("nosuch9" in status.reason)


def test_substeps_refine_the_same_trajectory(cfg: Config) -> None:
    one = VehicleNodeCore(cfg, scenario(t=0.2))
    four = VehicleNodeCore(cfg, scenario(t=0.2), substeps=4)
    run_periods(one, 150)
    run_periods(four, 150)
    a, b = one.plant.travel, four.plant.travel
    assert a != b  # really integrated differently ...
    assert max(abs(x - y) for x, y in zip(a, b, strict=True)) < 0.02 * max(map(abs, a))  # same
    with pytest.raises(ValueError, match="substeps must be >= 1"):
        VehicleNodeCore(cfg, scenario(), substeps=0)


class _CountingBus(_Bus):
    """The answering fake bus that also counts the frames it was really handed, by message."""

    def __init__(self, core: VehicleNodeCore) -> None:
        super().__init__(core)
        self.core = core
        self.seen: dict[str, int] = {}

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        spec = self.core.db.spec_by_id(msg.arbitration_id)
        name = spec.name if spec is not None else "<flood>"
        self.seen[name] = self.seen.get(name, 0) + 1
        super().send(msg, timeout)


@pytest.mark.parametrize("clock", ["lockstep", "realtime"])
def test_frames_sent_counts_exactly_the_frames_put_on_the_bus(cfg: Config, clock: str) -> None:
    # issue 14.15: the lockstep clock counted the frames of the last period, never sent
    flood = [{"kind": "flood", "at": 0.0, "duration": 0.05, "rate_hz": 2000, "can_id": 0x7E0}]
    core = VehicleNodeCore(cfg, scenario(flood, t=0.03))
    bus = _CountingBus(core)
    if clock == "lockstep":
        stats = LockstepClock(core, bus, reply_timeout=0.01).run()
    else:
        from semiactive.hil_sim.node import RealtimeClock

        stats = RealtimeClock(core, bus).run()
    assert stats.periods == 30
    assert dict(stats.frames_sent) == bus.seen
    assert bus.seen["IMU"] == (31 if clock == "realtime" else 30)


def test_spoof_forges_the_next_counter_with_a_good_crc_before_the_real_frame(cfg: Config) -> None:
    fault = {"kind": "spoof", "target": "imu", "at": 0.002, "duration": 0.003, "heave_accel": 49}
    core = VehicleNodeCore(cfg, scenario([fault], t=0.01))
    rx = FrameReceiver(core.db, cfg.safety, accept={ImuSample})
    imu_id = core.db.spec_for(ImuSample).frame_id
    outcomes = []
    for frames in run_periods(core, 8):
        for m in frames:
            if m.arbitration_id == imu_id:
                s = rx.receive(m, 0.0)
                outcomes.append(s.heave_accel if s else rx.last_rejection.reason)  # type: ignore[union-attr]
    forged = pytest.approx(49.0)
    rep = RejectReason.COUNTER_REPEAT
    # periods 2, 3, 4: the forged frame wins, the real one is a counter repeat
    assert outcomes[2:8] == [forged, rep, forged, rep, forged, rep]
    assert all(isinstance(x, float) and abs(x) < 5 for x in outcomes[:2] + outcomes[8:])
    assert core.stats.faulted["spoof IMU"] == 3


def test_spoof_needs_a_protected_target(cfg: Config) -> None:
    with pytest.raises(ScenarioError, match="spoof"):
        parse_scenario(
            {
                "name": "x",
                "vehicle": "full",
                "speed": 10.0,
                "duration": 0.1,
                "road": {"segments": [{"kind": "iso8608", "class": "B", "duration": 0.1}]},
                "faults": [{"kind": "spoof", "target": "speed", "at": 0, "duration": 1}],
            },
            source="unit.yaml",
        )
