"""The simulated amplifier is the firmware interface's AmplifierContract (no second copy)."""

from __future__ import annotations

import math
from collections.abc import Callable

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from semiactive.config import CORNERS, AmplifierConfig, CornerAmplifier
from semiactive.firmware_interface.amplifier import (
    AmplifierContract,
    current_for_duty,
    duty_for_current,
)
from semiactive.firmware_interface.frames import DamperCommand
from semiactive.hil_sim.amplifier import SimAmplifier, _Channels

CFG = AmplifierConfig()

duty = st.floats(min_value=0.0, max_value=1.0)
event = st.one_of(
    st.tuples(st.just("cmd"), st.tuples(duty, duty, duty, duty), st.booleans()),
    st.tuples(st.just("wait"), st.floats(min_value=0.0, max_value=0.05)),
    st.tuples(st.just("fault"), st.booleans(), st.booleans()),
)


@settings(max_examples=150, deadline=None)
@given(st.lists(event, max_size=40))
def test_output_equals_the_contract_for_any_sequence(events: list[tuple]) -> None:
    sim = SimAmplifier(CFG)
    ref = AmplifierContract(CFG)
    t = 0.0
    for ev in events:
        if ev[0] == "cmd":
            cmd = DamperCommand(duty=ev[1], enable=ev[2])
            sim.command(t, cmd)
            ref.command(cmd, t)
        elif ev[0] == "wait":
            t += ev[1]
        else:
            flags = (ev[2], False, False, False)
            sim.set_power_stage(overtemperature=ev[1], open_coil=flags)
            ref.set_power_stage(overtemperature=ev[1], open_coil=flags)
        assert sim.output(t) == list(ref.output(t).current)


def test_fallback_current_at_power_up_and_after_the_timeout() -> None:
    amp = SimAmplifier(CFG, ["fl"])
    fallback = CFG.fallback_duty * CFG.corners["fl"].gain
    assert amp.output(0.0) == [pytest.approx(fallback)]
    amp.command_currents(0.0, [3.0])
    assert amp.output(0.001) == [pytest.approx(3.0)]
    assert amp.output(CFG.command_timeout + 0.001) == [pytest.approx(fallback)]


def test_quarter_car_channel_uses_its_corner_gain_and_offset() -> None:
    cfg = AmplifierConfig(
        corners={
            "fl": {"gain": 4.2},
            "fr": {"gain": 4.2},
            "rl": {"gain": 4.0, "offset": 0.1},
            "rr": {"gain": 4.2},
        }
    )
    amp = SimAmplifier(cfg, ["rl"])
    amp.command_duties(0.0, [0.5])
    assert amp.output(0.0) == [pytest.approx(2.1)]
    amp.command_currents(0.0, [1.0])
    assert amp.output(0.0) == [pytest.approx(1.0)]
    with pytest.raises(ValueError, match="subset"):
        SimAmplifier(cfg, ["xx"])


any_float = st.floats(allow_nan=True, allow_infinity=True)


def _same_or_both_raise(fast: Callable[[], float], ref: Callable[[], float]) -> None:
    try:
        want = ref()
    except ValueError:
        with pytest.raises(ValueError, match="NaN"):
            fast()
        return
    assert fast() == want


@settings(max_examples=300, deadline=None)
@given(any_float, any_float, st.floats(0.5, 8.0), st.floats(-0.5, 0.5))
def test_fast_channel_mapping_equals_the_firmware_interface(
    current: float, duty: float, gain: float, offset: float
) -> None:
    corner = CornerAmplifier(gain=gain, offset=offset)
    ch = _Channels([corner], CFG.max_current)
    m = CFG.max_current
    _same_or_both_raise(
        lambda: ch.duties([current])[0], lambda: duty_for_current(current, corner, m)
    )
    _same_or_both_raise(lambda: ch.currents([duty])[0], lambda: current_for_duty(duty, corner, m))


currents4 = st.tuples(*[st.floats(min_value=-1.0, max_value=6.0)] * 4)
drive_event = st.one_of(
    event,
    st.tuples(st.just("drive"), currents4, st.floats(min_value=0.0, max_value=0.03)),
)


@settings(max_examples=150, deadline=None)
@given(st.lists(drive_event, max_size=60))
def test_drive_equals_command_then_output_of_the_contract(events: list[tuple]) -> None:
    """drive() (which skips the contract while it follows the commands) gives what the
    contract gives for the same commands, and the contract sees every command."""
    sim = SimAmplifier(CFG)
    ref = AmplifierContract(CFG)
    amps = [CFG.corners[c] for c in CORNERS]
    t = 0.0
    for ev in events:
        if ev[0] == "drive":
            t += ev[2]
            duties = tuple(
                duty_for_current(i, a, CFG.max_current) for i, a in zip(ev[1], amps, strict=True)
            )
            ref.command(DamperCommand(duty=duties), t)  # type: ignore[arg-type]
            assert sim.drive(t, list(ev[1])) == list(ref.output(t).current)
        elif ev[0] == "cmd":
            cmd = DamperCommand(duty=ev[1], enable=ev[2])
            sim.command(t, cmd)
            ref.command(cmd, t)
        elif ev[0] == "wait":
            t += ev[1]
            # output() refreshes the cached state: only here, so that drives also follow
            # waits (past the timeout too) and faults without one in between
            assert sim.output(t) == list(ref.output(t).current)
        else:
            flags = (ev[2], False, False, False)
            sim.set_power_stage(overtemperature=ev[1], open_coil=flags)
            ref.set_power_stage(overtemperature=ev[1], open_coil=flags)
        assert sim.contract.output(t) == ref.output(t)
    assert sim.output(t) == list(ref.output(t).current)


def test_drive_of_a_quarter_car_and_wrong_lengths() -> None:
    amp = SimAmplifier(CFG, ["rl"])
    assert amp.drive(0.0, [1.5]) == [pytest.approx(1.5)]
    assert amp.drive(0.001, [9.0]) == [CFG.max_current]  # the demand is clamped
    assert amp.contract.output(0.001).duty[2] == 1.0  # rl is channel 2 of the contract
    with pytest.raises(ValueError, match="expected 1 currents"):
        amp.drive(0.002, [1.0, 2.0])
    with pytest.raises(ValueError, match="NaN"):
        amp.drive(0.003, [math.nan])
