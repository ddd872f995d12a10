"""The simulated amplifier is the firmware interface's AmplifierContract (no second copy)."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from semiactive.config import AmplifierConfig
from semiactive.firmware_interface.amplifier import AmplifierContract
from semiactive.firmware_interface.frames import DamperCommand
from semiactive.hil_sim.amplifier import SimAmplifier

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
