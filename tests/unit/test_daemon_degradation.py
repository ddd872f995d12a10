"""Issue 14.1-14.3 in the daemon (lockstep, deterministic): no current pulse on recovery, no
step at any mode change, failsafe reasons that say what happened, WAIT_SENSORS notes, the
write-phase guard. Faults (lost, late, corrupted, short frames) are scripted frame by frame by
the feeder of test_daemon_run, never timed."""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any

import can
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_daemon_run import Feeder, make_cfg, run, running

from semiactive.config import Config, load_config
from semiactive.daemon.frames_io import FrameIO
from semiactive.firmware_interface.codec import load_database
from semiactive.firmware_interface.frames import ControllerMode, ImuSample, TravelSample
from semiactive.recording import read_cycles, read_events

DT = 1e-3


@pytest.fixture
def cfg(sts_config_path: Path, tmp_path: Path) -> Config:
    return make_cfg(load_config(sts_config_path), tmp_path)


def _steps(currents: list[list[float]]) -> list[float]:
    return [
        max(abs(a - b) for a, b in zip(x, y, strict=True)) for x, y in itertools.pairwise(currents)
    ]


def test_no_current_pulse_or_step_when_control_resumes(cfg: Config) -> None:
    """The IMU drops out for 30 steps twice: every cycle-to-cycle current change from the start
    of each change-over until the controller has it back is within the ramp (on main: 4.2 A on
    every corner in the first cycle after recovery, the map's old v == 0 -> i_max rule)."""
    ramp = cfg.safety.current_ramp_rate * DT
    warm = math.ceil(cfg.safety.estimator_warmup / DT - 1e-9)

    async def main() -> Any:
        async with running(cfg) as (_, feeder, finish):
            k = 0
            for n, imu in ((60, True), (30, False), (120, True), (30, False), (120, True)):
                for _ in range(n):
                    await feeder.step(k, imu=imu)
                    k += 1
            return await finish()

    summary = run(main())
    cycles = list(read_cycles(summary.log_files[0]))
    modes = [c["mode"] for c in cycles]
    currents = [c["current"] for c in cycles]
    changes = [k for k in range(1, len(modes)) if modes[k] != modes[k - 1]]
    assert [modes[k] for k in changes] == ["ACTIVE", "FAILSAFE", "ACTIVE", "FAILSAFE", "ACTIVE"]
    pause = cfg.safety.timeout_periods - cfg.safety.hold_periods
    for k in changes:
        if modes[k] == "FAILSAFE":
            # control paused at hold_periods, the mode changed at timeout_periods: from the
            # last controlled cycle (the law's own cycle-to-cycle changes before it are the
            # law's: the clipped-optimal default drives the coil at its limits) until the
            # failsafe current is reached
            window = currents[k - pause - 1 : k + math.ceil(4.2 / ramp)]
        else:
            # through the estimator's warm-up into the first ramp steps (once the ramp has
            # caught up with the demand, the control law's own changes are the law's)
            window = currents[k - 1 : k + warm + 3]
        assert max(_steps(window)) <= ramp + 1e-9, (k, modes[k], window)
    for k in (changes[0], changes[2], changes[4]):
        # the restarted estimator's first outputs (rattle velocity exactly 0) drive nothing:
        # the failsafe current is held while it warms up
        assert all(c == [2.0] * 4 for c in currents[k : k + warm]), currents[k : k + warm]
        assert all(max(c) < 4.2 for c in currents[k : k + warm + 10])
    # FAILSAFE reaches the failsafe current within ceil(2.2 A / ramp) cycles of the change
    for k in (changes[1], changes[3]):
        assert currents[k + math.ceil(2.2 / ramp)] == [2.0] * 4


def _corrupt(msg: can.Message) -> can.Message:
    data = bytearray(msg.data)
    data[0] ^= 0x5A  # a signal byte: the E2E CRC no longer matches
    return can.Message(arbitration_id=msg.arbitration_id, data=bytes(data), is_extended_id=False)


def _short(msg: can.Message) -> can.Message:
    return can.Message(
        arbitration_id=msg.arbitration_id, data=bytes(msg.data[:-1]), is_extended_id=False
    )


class BadFeeder(Feeder):
    """Sends the IMU frame mangled by ``mangle`` (or on time / late by one step)."""

    mangle: Any = None

    def send(self, sample: Any) -> None:
        msg = self.enc.encode(sample)
        if isinstance(sample, ImuSample) and self.mangle is not None:
            msg = self.mangle(msg)
        self.bus.send(msg)
        self.sent += 1


async def _run_with(cfg: Config, mangle: Any, n_bad: int) -> tuple[list[dict[str, Any]], Any]:
    async with running(cfg, feeder_cls=BadFeeder) as (daemon, feeder, finish):
        assert isinstance(feeder, BadFeeder)
        for k in range(60):
            await feeder.step(k)
        feeder.mangle = mangle
        for k in range(60, 60 + n_bad):
            await feeder.step(k)
        feeder.mangle = None
        for k in range(60 + n_bad, 120 + n_bad):
            await feeder.step(k)
        summary = await finish()
    return list(read_events(summary.log_files[0])), daemon


@pytest.mark.parametrize(
    ("mangle", "text"),
    [
        (_corrupt, "frames rejected (crc 1"),
        (_short, "frames rejected (dlc 1"),
    ],
    ids=["crc", "dlc"],
)
def test_failsafe_reason_names_the_rejected_frames(cfg: Config, mangle: Any, text: str) -> None:
    events, _ = run(_run_with(cfg, mangle, 15))
    [fs] = [e for e in events if e.get("new") == "FAILSAFE"]
    assert fs["reason"].startswith("IMU lost: not valid for 1"), fs["reason"]
    assert text in fs["reason"], fs["reason"]
    assert "stale" not in fs["reason"]
    assert [e["new"] for e in events if e["kind"] == "mode"][-1] == "ACTIVE"


def test_a_short_burst_of_bad_frames_is_held_over(cfg: Config) -> None:
    """Four corrupted IMU frames in a row (< hold_periods): no mode change at all."""
    events, daemon = run(_run_with(cfg, _corrupt, 4))
    modes = [(e["old"], e["new"]) for e in events if e["kind"] == "mode"]
    assert modes == [("INIT", "WAIT_SENSORS"), ("WAIT_SENSORS", "ACTIVE")]
    assert daemon.io.receiver.rejections_by_reason()  # they were rejected, and counted


def _jitter(k: int) -> str:
    """Scripted scheduling trouble: every 20th step the sensor frames of 3 steps come late
    (all at once with the 4th step's), and from step 150 on every 100 steps those of 7 steps
    are lost (control pauses past hold_periods, still within timeout_periods)."""
    if k <= 40:
        return "on time"
    if k % 20 in (0, 1, 2):
        return "late"
    if k >= 150 and k % 100 in range(50, 57):
        return "lost"
    return "on time"


def test_late_and_lost_frames_within_the_timeout_change_no_mode(cfg: Config) -> None:
    """Main went FAILSAFE at each 3-step delay (stale after stale_cycles = 3 periods) and back
    after valid_after frames: 2 transitions per 20 ms, the flapping of issue 14.2."""
    ramp = cfg.safety.current_ramp_rate * DT

    async def main() -> Any:
        async with running(cfg) as (_, feeder, finish):
            pending: list[int] = []
            for k in range(420):
                what = _jitter(k)
                if what == "on time":
                    for j in pending:
                        feeder.sensors(j)
                    pending.clear()
                    await feeder.step(k)
                    continue
                if what == "late":
                    pending.append(k)
                feeder.send(SyncFramer.sync(k))
                await feeder.next_command()
            return await finish()

    summary = run(main())
    events = list(read_events(summary.log_files[0]))
    modes = [(e["old"], e["new"]) for e in events if e["kind"] == "mode"]
    assert modes == [("INIT", "WAIT_SENSORS"), ("WAIT_SENSORS", "ACTIVE")]
    cycles = list(read_cycles(summary.log_files[0]))
    currents = [c["current"] for c in cycles]
    # the 7-step losses paused control: the currents went towards 2 A, at the ramp's rate
    for start in (250, 350):
        window = currents[start + 4 : start + 8]
        assert max(_steps(window)) <= ramp + 1e-9
        assert all(abs(c[0] - 2.0) < abs(window[0][0] - 2.0) + 1e-9 for c in window[1:])
        # past hold_periods the control step did not run (no estimator outputs logged)
        assert "rattle_velocity" not in cycles[start + cfg.safety.hold_periods + 1]


class SyncFramer:
    @staticmethod
    def sync(k: int) -> Any:
        from semiactive.firmware_interface.frames import SyncFrame

        return SyncFrame(k % 256)


def test_wait_sensors_says_every_second_what_is_missing(cfg: Config) -> None:
    async def main() -> Any:
        async with running(cfg) as (daemon, feeder, finish):
            for k in range(2050):
                feeder.send(TravelSample(feeder.travel(k)))  # no IMU, no amplifier status
                feeder.send(SyncFramer.sync(k))
                await feeder.next_command()
            assert daemon.health.mode == ControllerMode.WAIT_SENSORS
            return await finish()

    summary = run(main())
    notes = [e for e in read_events(summary.log_files[0]) if e["kind"] == "waiting"]
    assert len(notes) == 2
    assert notes[0]["message"].startswith("still in WAIT_SENSORS after 1 s, waiting for: ")
    assert "IMU not received yet" in notes[0]["message"]
    assert "amplifier status not received yet" in notes[0]["message"]
    assert "travel" not in notes[0]["message"]
    assert "after 2 s" in notes[1]["message"]


# ---- the write-phase guard (issue 14.3) ---------------------------------------------------


def test_a_bad_command_is_never_sent_the_failsafe_duty_goes_instead(cfg: Config) -> None:
    async def main() -> Any:
        async with running(cfg) as (daemon, feeder, finish):
            for k in range(40):
                await feeder.step(k)
            real = daemon.health.currents
            bad = iter(
                [[math.nan, 0.0, 0.0, 0.0], [0.0, math.inf, 0.0, 0.0], [0.0, 0.0, 9.9, -1.0]]
            )
            daemon.health.currents = lambda *a, **kw: next(bad)  # type: ignore[method-assign]
            cmds = [await feeder.step(k) for k in range(40, 43)]
            daemon.health.currents = real  # type: ignore[method-assign]
            await feeder.step(43)
            return cmds, daemon.io.failsafe_duties, await finish()

    cmds, fs, summary = run(main())
    for c in cmds:
        assert c.duty == pytest.approx(fs, abs=1e-3)
    assert summary.output_guard_trips == 3
    guards = [e for e in read_events(summary.log_files[0]) if e["kind"] == "guard"]
    assert len(guards) == 3 and "fl nan A" in guards[0]["message"]
    assert "failsafe duty 0.476 sent instead" in guards[0]["message"]
    cycles = list(read_cycles(summary.log_files[0]))
    assert all(c["current"] == [2.0] * 4 for c in cycles[40:43])


@pytest.fixture(scope="module")
def frame_io() -> FrameIO:
    return FrameIO(load_database(), load_config(Path(__file__).parents[2] / "config" / "sts.yaml"))


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=0, max_size=6))
def test_safe_duties_are_always_finite_duties(frame_io: FrameIO, currents: list[float]) -> None:
    duties, problem = frame_io.safe_duties(currents)
    assert len(duties) == 4 and all(math.isfinite(d) and 0.0 <= d <= 1.0 for d in duties)
    fine = len(currents) == 4 and all(
        math.isfinite(c) and 0.0 <= c <= frame_io.cfg.amplifier.max_current for c in currents
    )
    assert (problem is None) == fine
    if not fine:
        assert duties == frame_io.failsafe_duties


def test_read_inputs_reports_the_speed_and_fresh_samples() -> None:
    """VEHICLE_SPEED reaches the controller while usable (none before, none once stale); the
    fresh flag says whether an IMU or TRAVEL frame was accepted since the last read."""
    from semiactive.firmware_interface.frames import SpeedSample

    io = FrameIO(load_database(), load_config(Path(__file__).parents[2] / "config" / "sts.yaml"))
    enc = io.encoder
    assert io.read_inputs(0.0).speed is None
    for k in range(5):
        t = 0.02 * k
        io.receiver.receive(enc.encode(SpeedSample(15.0), t), t)
    inputs = io.read_inputs(0.08)
    assert inputs.speed == pytest.approx(15.0, abs=0.01)
    # hold_periods (5) x 20 ms later the sample is no longer usable: no speed, no preview
    assert io.read_inputs(0.08 + 0.02 * io.cfg.safety.hold_periods + 0.001).speed is None
    io.receiver.receive(enc.encode(ImuSample(0.1, 0.0, 0.0), 0.2), 0.2)
    assert io.read_inputs(0.2).fresh
    assert not io.read_inputs(0.201).fresh
    io.receiver.receive(enc.encode(TravelSample((0.0, 0.0, 0.0, 0.0)), 0.202), 0.202)
    assert io.read_inputs(0.202).fresh


def test_a_corner_back_from_degraded_warms_its_estimator_up_again(cfg: Config) -> None:
    """Issue 25 item 12: when one corner came back (DEGRADED -> ACTIVE) its estimator, which
    had run on the stuck travel, drove its current at once; now it restarts and holds the
    failsafe current through safety.estimator_warmup, like all corners after a gap."""
    warm = math.ceil(cfg.safety.estimator_warmup / DT - 1e-9)

    async def main() -> Any:
        async with running(cfg) as (_, feeder, finish):
            for k in range(40):
                await feeder.step(k)
            feeder.frozen[2] = feeder.travel(39)[2]  # rl sticks
            for k in range(40, 200):
                await feeder.step(k)
            del feeder.frozen[2]
            for k in range(200, 320):
                await feeder.step(k)
            return await finish()

    summary = run(main())
    cycles = list(read_cycles(summary.log_files[0]))
    modes = [c["mode"] for c in cycles]
    back = next(
        k for k in range(1, len(modes)) if modes[k - 1] == "DEGRADED" and modes[k] == "ACTIVE"
    )
    rl = [c["current"][2] for c in cycles]
    assert rl[back - 1] == 2.0
    assert all(i == 2.0 for i in rl[back : back + warm]), rl[back : back + warm]
    assert any(i != 2.0 for i in rl[back + warm : back + warm + 60])  # then it is controlled
    # the other corners were controlled throughout (not held at the failsafe current)
    assert all(c["current"][0] != 2.0 for c in cycles[back - 5 : back + warm])
