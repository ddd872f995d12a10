"""Receive path: each rejection reason, the validity state machine, and 10^5 random frames."""

from __future__ import annotations

import random
from typing import Any

import can
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from semiactive.config import SafetyConfig
from semiactive.firmware_interface.codec import (
    UNKNOWN,
    FrameEncoder,
    FrameReceiver,
    RejectReason,
    load_database,
)
from semiactive.firmware_interface.crc import e2e_crc
from semiactive.firmware_interface.frames import (
    AmplifierFault,
    AmplifierStatus,
    BusAlarm,
    BusHealth,
    ControllerMode,
    ControllerStatus,
    DamperCommand,
    ImuSample,
    SpeedSample,
    SyncFrame,
    TravelSample,
    WheelLoadSample,
)

DB = load_database()
IMU = ImuSample(1.0, 0.1, -0.1)
IMU_ID = DB.spec_for(ImuSample).frame_id
IMU_DLC = DB.spec_for(ImuSample).dlc
CYCLE = DB.spec_for(ImuSample).cycle_time
assert CYCLE is not None


def _copy(msg: can.Message, **changes: Any) -> can.Message:
    fields = dict(
        arbitration_id=msg.arbitration_id,
        data=bytes(msg.data),
        is_extended_id=msg.is_extended_id,
        is_fd=msg.is_fd,
        is_remote_frame=msg.is_remote_frame,
        is_error_frame=msg.is_error_frame,
        dlc=msg.dlc,
    )
    fields.update(changes)
    if "data" in changes and "dlc" not in changes:
        fields["dlc"] = len(changes["data"])
    return can.Message(check=False, **fields)


def _fix_crc(data: bytes, sample_type: type[Any] = ImuSample) -> bytes:
    e2e = DB.spec_for(sample_type).compiled.e2e
    assert e2e is not None
    return bytes([e2e_crc(e2e.data_id, data[1:])]) + data[1:]


def _only(rx: FrameReceiver) -> tuple[str, RejectReason]:
    assert sum(rx.rejections.values()) == 1, rx.rejections
    return next(iter(rx.rejections))


def test_good_frame_is_accepted() -> None:
    rx = FrameReceiver(DB)
    assert rx.receive(FrameEncoder(DB).encode(IMU), 0.0) == IMU
    assert rx.stats.accepted == 1 and not rx.rejections and rx.last_rejection is None


@pytest.mark.parametrize(
    "mutate, key",
    [
        (lambda m: _copy(m, arbitration_id=0x7FF), (UNKNOWN, RejectReason.UNKNOWN_ID)),
        (lambda m: _copy(m, is_extended_id=True), ("IMU", RejectReason.EXTENDED_ID)),
        (lambda m: _copy(m, is_fd=True), ("IMU", RejectReason.FD_FRAME)),
        (lambda m: _copy(m, is_remote_frame=True, data=b""), ("IMU", RejectReason.REMOTE_FRAME)),
        (lambda m: _copy(m, is_error_frame=True), ("IMU", RejectReason.ERROR_FRAME)),
        (lambda m: _copy(m, data=bytes(m.data) + b"\0"), ("IMU", RejectReason.DLC)),
        (lambda m: _copy(m, data=bytes(m.data)[:-1]), ("IMU", RejectReason.DLC)),
        (lambda m: _copy(m, dlc=IMU_DLC + 1), ("IMU", RejectReason.DLC)),
        (
            lambda m: _copy(m, data=bytes([m.data[0] ^ 0x01]) + bytes(m.data[1:])),
            ("IMU", RejectReason.CRC),
        ),
        (
            lambda m: _copy(
                m, data=bytes(m.data[:3]) + bytes([m.data[3] ^ 0x10]) + bytes(m.data[4:])
            ),
            ("IMU", RejectReason.CRC),
        ),
    ],
)
def test_each_frame_level_rejection(mutate: Any, key: tuple[str, RejectReason]) -> None:
    rx = FrameReceiver(DB)
    assert rx.receive(mutate(FrameEncoder(DB).encode(IMU)), 0.0) is None
    assert _only(rx) == key
    assert rx.last_rejection is not None and rx.last_rejection.reason == key[1]
    assert rx.stats.rejected == 1 and rx.stats.accepted == 0
    assert rx.latest(ImuSample) is None


def test_masquerade_with_another_messages_crc_fails() -> None:
    # a TRAVEL payload (valid for TRAVEL's data id) sent under DAMPER_COMMAND's ID (same DLC)
    travel = FrameEncoder(DB).encode(TravelSample((0.0, 0.0, 0.0, 0.0)))
    cmd_id = DB.spec_for(DamperCommand).frame_id
    rx = FrameReceiver(DB)
    assert rx.receive(_copy(travel, arbitration_id=cmd_id), 0.0) is None
    assert _only(rx) == ("DAMPER_COMMAND", RejectReason.CRC)


def test_counter_repeat_and_jump() -> None:
    enc = FrameEncoder(DB)
    frames = [enc.encode(IMU) for _ in range(16)]
    rx = FrameReceiver(DB, SafetyConfig(counter_max_step=2))
    t = 0.0
    assert rx.receive(frames[0], t) is not None
    assert rx.receive(frames[0], t) is None  # repeat
    assert rx.rejections[("IMU", RejectReason.COUNTER_REPEAT)] == 1
    assert rx.receive(frames[2], t) is not None  # step 2 == max step: one frame lost is fine
    assert rx.receive(frames[5], t) is None  # step 3 > 2
    assert rx.rejections[("IMU", RejectReason.COUNTER_JUMP)] == 1
    assert rx.receive(frames[6], t) is not None  # the jump re-synchronised the reference
    assert rx.receive(frames[5], t) is None  # going back is a jump of 15 (mod 16)
    assert rx.rejections[("IMU", RejectReason.COUNTER_JUMP)] == 2
    assert sum(rx.rejections.values()) == rx.stats.rejected == 3


def test_counter_wraps_modulo_16() -> None:
    enc = FrameEncoder(DB, first_counter=14)
    rx = FrameReceiver(DB, SafetyConfig(counter_max_step=1))
    for k in range(5):  # 14, 15, 0, 1, 2
        assert rx.receive(enc.encode(IMU), k * 0.001) is not None


def test_out_of_range_value_with_valid_crc() -> None:
    c = DB.spec_for(DamperCommand).compiled
    good = FrameEncoder(DB).encode(DamperCommand((0.5,) * 4))
    bits = int.from_bytes(good.data, "little") | (1023 << 16)  # duty FL raw 1023 > 1000
    data = _fix_crc(bits.to_bytes(c.dlc, "little"), DamperCommand)
    rx = FrameReceiver(DB)
    assert rx.receive(_copy(good, data=data), 0.0) is None
    assert _only(rx) == ("DAMPER_COMMAND", RejectReason.OUT_OF_RANGE)
    mode7 = (int.from_bytes(good.data, "little") | (7 << 13)).to_bytes(c.dlc, "little")
    rx2 = FrameReceiver(DB)
    assert rx2.receive(_copy(good, data=_fix_crc(mode7, DamperCommand)), 0.0) is None
    assert _only(rx2) == ("DAMPER_COMMAND", RejectReason.OUT_OF_RANGE)


def test_untracked_known_message_is_ignored_not_rejected() -> None:
    rx = FrameReceiver(DB, accept={ImuSample})
    assert rx.receive(FrameEncoder(DB).encode(SpeedSample(3.0)), 0.0) is None
    assert rx.stats.ignored == 1 and rx.stats.rejected == 0 and not rx.rejections
    with pytest.raises(KeyError):
        rx.latest(SpeedSample)
    with pytest.raises(TypeError):
        FrameReceiver(DB, accept={int})


# -- validity ---------------------------------------------------------------------------------


def test_valid_after_n_good_frames() -> None:
    enc = FrameEncoder(DB)
    rx = FrameReceiver(DB, SafetyConfig(valid_after=3))
    for k in range(3):
        assert not rx.is_valid(ImuSample, k * CYCLE)
        rx.receive(enc.encode(IMU), k * CYCLE)
    assert rx.is_valid(ImuSample, 2 * CYCLE)


def test_invalid_after_n_bad_frames_and_recovery() -> None:
    enc = FrameEncoder(DB)
    rx = FrameReceiver(DB, SafetyConfig(valid_after=2, invalid_after=3))
    t = 0.0
    for _ in range(2):
        rx.receive(enc.encode(IMU), t)
        t += CYCLE
    assert rx.is_valid(ImuSample, t)
    bad = _copy(enc.encode(IMU), data=b"\0" * IMU_DLC)  # CRC wrong
    for k in range(3):
        assert rx.is_valid(ImuSample, t), k  # still valid before the 3rd bad frame
        rx.receive(bad, t)
    assert not rx.is_valid(ImuSample, t)
    assert rx.latest(ImuSample) == IMU  # the last good sample is kept
    rx.receive(enc.encode(IMU), t)
    assert not rx.is_valid(ImuSample, t)  # one good frame is not enough
    rx.receive(enc.encode(IMU), t + CYCLE)
    assert rx.is_valid(ImuSample, t + CYCLE)


def test_bad_frame_between_good_ones_resets_the_good_run() -> None:
    enc = FrameEncoder(DB)
    rx = FrameReceiver(DB, SafetyConfig(valid_after=3, invalid_after=3))
    bad = _copy(enc.encode(IMU), data=b"\0" * IMU_DLC)
    rx.receive(enc.encode(IMU), 0.0)
    rx.receive(enc.encode(IMU), 0.0)
    rx.receive(bad, 0.0)
    rx.receive(enc.encode(IMU), 0.0)
    assert not rx.is_valid(ImuSample, 0.0)


def test_stale_after_k_cycle_times_and_counter_resync() -> None:
    enc = FrameEncoder(DB)
    safety = SafetyConfig(valid_after=2, stale_cycles=3, counter_max_step=1)
    rx = FrameReceiver(DB, safety)
    rx.receive(enc.encode(IMU), 0.0)
    rx.receive(enc.encode(IMU), CYCLE)
    assert rx.is_valid(ImuSample, CYCLE + 3 * CYCLE)  # exactly k cycle times: still valid
    assert not rx.is_valid(ImuSample, CYCLE + 3.01 * CYCLE)
    for _ in range(5):  # frames lost on the bus: the counter jumps by 6
        enc.encode(IMU)
    t = 10 * CYCLE
    assert rx.receive(enc.encode(IMU), t) is not None  # after a stale gap: no jump rejection
    assert not rx.is_valid(ImuSample, t)  # ...but it needs valid_after good frames again
    rx.receive(enc.encode(IMU), t + CYCLE)
    assert rx.is_valid(ImuSample, t + CYCLE)
    assert rx.last_good_time(ImuSample) == t + CYCLE
    assert rx.accepted(ImuSample) == 4


def test_defaults_are_the_safety_config_defaults() -> None:
    rx = FrameReceiver(DB)
    assert rx.safety == SafetyConfig()
    assert (rx.safety.valid_after, rx.safety.invalid_after, rx.safety.stale_cycles) == (3, 3, 3)


# -- random frames ----------------------------------------------------------------------------

OWN_IDS = [s.frame_id for s in DB.specs]


def _random_frame(rng: random.Random, enc: FrameEncoder) -> can.Message:
    roll = rng.random()
    if roll < 0.25:  # a genuine frame, maybe mutated afterwards
        spec = rng.choice(DB.specs)
        sample_type = spec.binding.sample_type
        base = enc.encode_payload(_genuine(sample_type, rng))
        data = bytearray(base[1])
        if rng.random() < 0.5 and data:
            data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
        return can.Message(
            arbitration_id=base[0], data=bytes(data), is_extended_id=False, check=False
        )
    if roll < 0.45:  # own ID, right DLC, random bytes with a valid CRC (reaches range checks)
        spec = rng.choice(DB.specs)
        data = bytes(rng.getrandbits(8) for _ in range(spec.dlc))
        if spec.compiled.e2e is not None:
            data = _fix_crc(data, spec.binding.sample_type)
        return can.Message(
            arbitration_id=spec.frame_id, data=data, is_extended_id=False, check=False
        )
    extended = rng.random() < 0.2
    fd = rng.random() < 0.15
    n = rng.choice([0, 1, 2, 5, 7, 8, 12, 64]) if fd else rng.randrange(0, 9)
    frame_id = (
        rng.choice(OWN_IDS) if rng.random() < 0.6 else rng.getrandbits(29 if extended else 11)
    )
    dlc = n if rng.random() < 0.9 else rng.randrange(0, 16)
    return can.Message(
        arbitration_id=frame_id,
        data=bytes(rng.getrandbits(8) for _ in range(n)),
        dlc=dlc,
        is_extended_id=extended,
        is_fd=fd,
        is_remote_frame=rng.random() < 0.03,
        is_error_frame=rng.random() < 0.01,
        check=False,
    )


def _genuine(sample_type: type[Any], rng: random.Random) -> Any:
    """A random sample of ``sample_type``, partly beyond its DBC range (the encoder saturates)."""
    u = rng.uniform

    def four(lo: float, hi: float) -> tuple[float, float, float, float]:
        return (u(lo, hi), u(lo, hi), u(lo, hi), u(lo, hi))

    mode = rng.choice(list(ControllerMode))
    flags = (rng.random() < 0.5, False, rng.random() < 0.5, True)
    make = {
        ImuSample: lambda: ImuSample(u(-60, 60), u(-5, 5), u(-5, 5)),
        TravelSample: lambda: TravelSample(four(-0.2, 0.2)),
        DamperCommand: lambda: DamperCommand(
            four(-0.1, 1.1), rng.random() < 0.5, mode, rng.choice([None, rng.randrange(10**6)])
        ),
        AmplifierStatus: lambda: AmplifierStatus(
            four(0, 5), AmplifierFault(rng.randrange(64)), flags, rng.random() < 0.5
        ),
        WheelLoadSample: lambda: WheelLoadSample(four(0, 25000)),
        SpeedSample: lambda: SpeedSample(u(-40, 110)),
        ControllerStatus: lambda: ControllerStatus(
            mode, four(0, 1), rng.randrange(10**5), rng.randrange(1000), flags
        ),
        SyncFrame: lambda: SyncFrame(rng.randrange(10**6)),
        BusHealth: lambda: BusHealth(
            rng.choice(list(BusAlarm)), rng.randrange(10**4), rng.randrange(10**5), 7, 70000
        ),
    }[sample_type]
    return make()


def _check_accounting(rx: FrameReceiver, total: int) -> None:
    assert rx.stats.accepted + rx.stats.rejected + rx.stats.ignored == total
    assert sum(rx.rejections.values()) == rx.stats.rejected
    assert sum(rx.rejections_by_reason().values()) == rx.stats.rejected


def test_1e5_random_frames_never_raise_and_every_rejection_is_counted() -> None:
    rng = random.Random(20261213)
    enc = FrameEncoder(DB)
    frames = [_random_frame(rng, enc) for _ in range(100_000)]
    rx = FrameReceiver(DB, SafetyConfig(counter_max_step=2))
    rejected_seen = 0
    for k, msg in enumerate(frames):
        before = rx.stats.rejected
        out = rx.receive(msg, k * 1e-4)
        if out is None and rx.stats.rejected == before + 1:
            rejected_seen += 1
            assert rx.last_rejection is not None
        for spec in DB.specs:
            rx.is_valid(spec.binding.sample_type, k * 1e-4)
    assert len(frames) == 100_000
    _check_accounting(rx, len(frames))
    assert rejected_seen == rx.stats.rejected
    # every path was exercised (the SecOC ones need a secured receiver: test_fi_secoc.py)
    secoc = {RejectReason.MAC, RejectReason.FRESHNESS}
    assert set(rx.rejections_by_reason()) == set(RejectReason) - secoc
    assert rx.stats.accepted > 1000


frames_st = st.builds(
    lambda fid, data, ext, fd, rtr, err, dlc: can.Message(
        arbitration_id=fid,
        data=data,
        is_extended_id=ext,
        is_fd=fd,
        is_remote_frame=rtr,
        is_error_frame=err,
        dlc=dlc if dlc is not None else len(data),
        check=False,
    ),
    st.sampled_from(OWN_IDS) | st.integers(0, 2**29 - 1),
    st.binary(max_size=64),
    st.booleans(),
    st.booleans(),
    st.booleans(),
    st.booleans(),
    st.none() | st.integers(0, 15),
)


@settings(max_examples=200, deadline=None)
@given(st.lists(frames_st, max_size=40), st.lists(st.floats(0, 1e6), min_size=1, max_size=40))
def test_hypothesis_random_frames(frames: list[can.Message], times: list[float]) -> None:
    rx = FrameReceiver(DB)
    for k, msg in enumerate(frames):
        assert rx.receive(msg, times[k % len(times)]) is None or rx.last_rejection is None
    _check_accounting(rx, len(frames))


def test_counter_gaps_count_the_frames_missed_per_message() -> None:
    # issue 14.12: lost frames were invisible; a step of s means s - 1 frames never arrived
    enc = FrameEncoder(DB)
    frames = [enc.encode(IMU) for _ in range(16)]
    rx = FrameReceiver(DB, SafetyConfig(counter_max_step=3))
    assert rx.receive(frames[0], 0.0) is not None
    assert rx.receive(frames[1], 0.0) is not None  # step 1: none missed
    assert rx.missed(ImuSample) == 0
    assert rx.receive(frames[3], 0.0) is not None  # step 2, accepted: one missed
    assert rx.missed(ImuSample) == 1
    assert rx.receive(frames[10], 0.0) is None  # step 7, a jump: six more missed
    assert rx.missed(ImuSample) == 7 and rx.stats.missed == 7
    assert rx.receive(frames[10], 0.0) is None  # a repeat loses nothing
    assert rx.missed_by_message()["IMU"] == 7
    assert rx.missed_by_message()["TRAVEL"] == 0
    assert "SYNC" not in rx.missed_by_message()  # no counter, no gaps to see
