"""Duty <-> current scaling with clamping, and the amplifier contract state machine."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from semiactive.config import AmplifierConfig, CornerAmplifier
from semiactive.firmware_interface.amplifier import (
    AmplifierContract,
    current_for_duty,
    currents_for_duties,
    duties_for_currents,
    duty_for_current,
)
from semiactive.firmware_interface.codec import FrameEncoder, FrameReceiver, load_database
from semiactive.firmware_interface.frames import AmplifierFault, DamperCommand, ImuSample

AMP = CornerAmplifier(gain=4.0, offset=0.2)
MAX = 4.2
CFG = AmplifierConfig(
    command_timeout=0.02,
    fallback_duty=0.5,
    corners={
        "fl": CornerAmplifier(gain=4.2, offset=0.0),
        "fr": CornerAmplifier(gain=4.0, offset=0.2),
        "rl": CornerAmplifier(gain=4.2, offset=-0.1),
        "rr": CornerAmplifier(gain=4.4, offset=0.0),
    },
)


def test_scaling_is_gain_times_duty_plus_offset() -> None:
    assert current_for_duty(0.5, AMP, MAX) == pytest.approx(2.2)
    assert duty_for_current(2.2, AMP, MAX) == pytest.approx(0.5)
    assert current_for_duty(2.0 / 4.2, CornerAmplifier(), 4.2) == pytest.approx(2.0)


@pytest.mark.parametrize(
    "duty, current",
    [(-0.3, 0.2), (0.0, 0.2), (1.0, 4.2), (1.5, 4.2), (0.99, 4.16)],
)
def test_current_for_duty_clamps(duty: float, current: float) -> None:
    assert current_for_duty(duty, AMP, MAX) == pytest.approx(current)


@pytest.mark.parametrize(
    "current, duty",
    [(-1.0, 0.0), (0.0, 0.0), (0.1, 0.0), (4.2, 1.0), (9.0, 1.0), (2.2, 0.5)],
)
def test_duty_for_current_clamps(current: float, duty: float) -> None:
    assert duty_for_current(current, AMP, MAX) == pytest.approx(duty)


def test_negative_offset_clamps_current_at_zero() -> None:
    neg = CornerAmplifier(gain=4.0, offset=-0.4)
    assert current_for_duty(0.05, neg, MAX) == 0.0
    assert duty_for_current(0.0, neg, MAX) == pytest.approx(0.1)


def test_nan_is_refused() -> None:
    with pytest.raises(ValueError, match="NaN"):
        duty_for_current(math.nan, AMP, MAX)
    with pytest.raises(ValueError, match="NaN"):
        current_for_duty(math.nan, AMP, MAX)


@given(st.floats(0.2, 4.2))
def test_duty_current_round_trip_inside_the_reachable_band(current: float) -> None:
    d = duty_for_current(current, AMP, MAX)
    assert 0.0 <= d <= 1.0
    assert current_for_duty(d, AMP, MAX) == pytest.approx(current, abs=1e-9)


def test_corner_vectors_use_each_corners_gain() -> None:
    duties = duties_for_currents((2.1, 2.2, 2.0, 2.2), CFG)
    assert duties == pytest.approx((0.5, 0.5, 2.1 / 4.2, 0.5))
    assert currents_for_duties(duties, CFG) == pytest.approx((2.1, 2.2, 2.0, 2.2))


# -- contract ---------------------------------------------------------------------------------

CMD = DamperCommand((0.1, 0.2, 0.3, 0.4))
FALLBACK = (0.5, 0.5, 0.5, 0.5)


def test_power_up_is_fallback_with_timeout_bit() -> None:
    a = AmplifierContract(CFG, start_time=0.0)
    out = a.output(0.0)
    assert out.fallback and out.duty == FALLBACK
    assert out.faults == AmplifierFault.COMMAND_TIMEOUT
    assert out.current == pytest.approx(currents_for_duties(FALLBACK, CFG))


def test_command_applied_then_timeout_then_recovery() -> None:
    a = AmplifierContract(CFG)
    a.command(CMD, 1.0)
    out = a.output(1.0)
    assert out.duty == CMD.duty and out.faults == AmplifierFault.NONE and not out.fallback
    assert a.output(1.019).duty == CMD.duty  # within command_timeout: still the command
    late = a.output(1.021)
    assert late.fallback and late.duty == FALLBACK
    assert late.faults & AmplifierFault.COMMAND_TIMEOUT
    a.command(DamperCommand((0.9, 0.9, 0.9, 0.9)), 1.5)  # recovery on the next good command
    back = a.output(1.5)
    assert not back.fallback and back.duty == (0.9,) * 4 and not back.faults


def test_enable_false_switches_outputs_off_not_fallback() -> None:
    a = AmplifierContract(CFG)
    a.command(DamperCommand((0.7,) * 4, enable=False), 0.0)
    out = a.output(0.001)
    assert out.duty == (0.0,) * 4 and out.current == (0.0,) * 4
    assert not out.output_enabled and not out.fallback and out.faults == AmplifierFault.NONE
    st_ = a.status(0.001, (0.01, 0.0, 0.0, 0.0))
    assert not st_.output_enabled and st_.current == (0.01, 0.0, 0.0, 0.0)
    timed_out = a.output(0.05)  # commands stop: the fallback wins over the old enable=0
    assert timed_out.fallback and timed_out.output_enabled and timed_out.duty == FALLBACK


def test_rejected_command_keeps_last_good_and_flags_invalid() -> None:
    a = AmplifierContract(CFG)
    a.command(CMD, 0.0)
    a.command_rejected(0.005)
    out = a.output(0.006)
    assert out.duty == CMD.duty and out.faults == AmplifierFault.COMMAND_INVALID
    assert a.output(0.025).faults & AmplifierFault.COMMAND_INVALID  # held for command_timeout
    later = a.output(0.0251)
    assert later.faults == AmplifierFault.COMMAND_TIMEOUT  # no good command since 0.0


def test_duty_out_of_range_in_a_command_is_clamped() -> None:
    a = AmplifierContract(CFG)
    a.command(DamperCommand((-1.0, 2.0, 0.5, 0.5)), 0.0)
    assert a.output(0.0).duty == (0.0, 1.0, 0.5, 0.5)


def test_power_stage_faults() -> None:
    a = AmplifierContract(CFG)
    a.command(CMD, 0.0)
    a.set_power_stage(open_coil=(False, True, False, False))
    out = a.output(0.0)
    assert out.duty == (0.1, 0.0, 0.3, 0.4) and out.current[1] == 0.0
    assert out.faults == AmplifierFault.OPEN_COIL
    assert out.channel_faults == (False, True, False, False)
    a.set_power_stage(
        overcurrent=(True, False, False, False), open_coil=(False, False, False, True)
    )
    out = a.output(0.0)
    assert out.faults == AmplifierFault.OVERCURRENT | AmplifierFault.OPEN_COIL
    assert out.duty == (0.0, 0.2, 0.3, 0.0)
    for kw, bit in (
        ("overtemperature", AmplifierFault.OVERTEMPERATURE),
        ("undervoltage", AmplifierFault.UNDERVOLTAGE),
    ):
        a.set_power_stage(**{kw: True})
        out = a.output(0.0)
        assert out.faults == bit and out.duty == (0.0,) * 4 and out.current == (0.0,) * 4
    a.set_power_stage()
    assert a.output(0.0).duty == CMD.duty


def test_on_frame_drives_the_contract_through_a_receiver() -> None:
    db = load_database()
    enc = FrameEncoder(db)
    rx = FrameReceiver(db, accept={DamperCommand})
    a = AmplifierContract(CFG)
    a.on_frame(rx, enc.encode(CMD), 0.0)
    assert a.output(0.0).duty == pytest.approx(CMD.duty)
    bad = enc.encode(DamperCommand((0.9,) * 4))
    bad.data[0] ^= 0xFF  # CRC wrong
    a.on_frame(rx, bad, 0.001)
    out = a.output(0.001)
    assert out.duty == pytest.approx(CMD.duty) and out.faults == AmplifierFault.COMMAND_INVALID
    a.on_frame(rx, enc.encode(ImuSample(0, 0, 0)), 0.002)  # not for the amplifier: ignored
    assert a.output(0.002).faults == AmplifierFault.COMMAND_INVALID
    status = a.status(0.002, (0.4, 0.8, 1.3, 1.7))
    assert status.faults == AmplifierFault.COMMAND_INVALID and status.output_enabled
