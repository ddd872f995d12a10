"""Encode/decode of every frame: hypothesis round trips within one LSB, bit-exactness of the
generated fast path against cantools, CRC known answers, counters and saturation."""

from __future__ import annotations

import math
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from semiactive.firmware_interface.codec import FrameEncoder, FrameReceiver, load_database
from semiactive.firmware_interface.crc import crc8_h2f, crc8_sae_j1850, e2e_crc
from semiactive.firmware_interface.frames import (
    SAMPLE_TYPES,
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
    sync_echo_matches,
)
from semiactive.firmware_interface.matrix import slot_builder

DB = load_database()


def _sig(message: str, signal: str) -> Any:
    return DB.dbc.get_message_by_name(message).get_signal_by_name(signal)


def _in_range(message: str, signal: str) -> st.SearchStrategy[float]:
    s = _sig(message, signal)
    return st.floats(float(s.minimum), float(s.maximum), allow_nan=False)


def _lsb(message: str, signal: str) -> float:
    return float(_sig(message, signal).scale)


def _corners(message: str, prefix: str) -> st.SearchStrategy[tuple[float, ...]]:
    return st.tuples(*(_in_range(message, prefix + c) for c in ("FL", "FR", "RL", "RR")))


modes = st.sampled_from(list(ControllerMode))
flags4 = st.tuples(st.booleans(), st.booleans(), st.booleans(), st.booleans())
faults = st.integers(0, 63).map(AmplifierFault)

SAMPLES: dict[type[Any], st.SearchStrategy[Any]] = {
    ImuSample: st.builds(
        ImuSample,
        _in_range("IMU", "IMU_HeaveAccel"),
        _in_range("IMU", "IMU_RollRate"),
        _in_range("IMU", "IMU_PitchRate"),
    ),
    TravelSample: st.builds(TravelSample, _corners("TRAVEL", "TRV_Travel")),
    SpeedSample: st.builds(SpeedSample, _in_range("VEHICLE_SPEED", "SPD_Speed")),
    WheelLoadSample: st.builds(WheelLoadSample, _corners("WHEEL_LOAD", "WL_Load")),
    DamperCommand: st.builds(
        DamperCommand,
        _corners("DAMPER_COMMAND", "CMD_Duty"),
        st.booleans(),
        modes,
        st.none() | st.integers(0, 10**6),
    ),
    AmplifierStatus: st.builds(
        AmplifierStatus, _corners("AMPLIFIER_STATUS", "AMP_Current"), faults, flags4, st.booleans()
    ),
    ControllerStatus: st.builds(
        ControllerStatus,
        modes,
        _corners("CONTROLLER_STATUS", "CS_Alpha"),
        st.integers(0, 65535),
        st.integers(0, 255),
        flags4,
    ),
    SyncFrame: st.builds(SyncFrame, st.integers(0, 255)),
    BusHealth: st.builds(
        BusHealth,
        st.sampled_from(list(BusAlarm)),
        st.integers(0, 4095),
        st.integers(0, 65535),
        st.integers(0, 65535),
        st.integers(0, 65535),
    ),
}


def test_every_sample_type_has_a_strategy() -> None:
    assert set(SAMPLES) == set(SAMPLE_TYPES)


@pytest.mark.parametrize("sample_type", SAMPLE_TYPES, ids=lambda t: t.__name__)
@settings(max_examples=20, deadline=None)
@given(data=st.data())
def test_slot_builder_equals_the_dataclass_constructor(
    sample_type: type[Any], data: st.DataObject
) -> None:
    sample = data.draw(SAMPLES[sample_type])
    fields = [getattr(sample, f) for f in sample_type.__slots__]
    built = slot_builder(sample_type)(*fields)
    assert built == sample and hash(built) == hash(sample) and repr(built) == repr(sample)


def _close(a: Any, b: Any, tol: float) -> bool:
    if isinstance(a, tuple):
        return all(_close(x, y, tol) for x, y in zip(a, b, strict=True))
    if isinstance(a, float):
        return math.isclose(a, b, abs_tol=tol)
    return bool(a == b)


LSB: dict[str, float] = {
    "heave_accel": _lsb("IMU", "IMU_HeaveAccel"),
    "roll_rate": _lsb("IMU", "IMU_RollRate"),
    "pitch_rate": _lsb("IMU", "IMU_PitchRate"),
    "travel": _lsb("TRAVEL", "TRV_TravelFL"),
    "speed": _lsb("VEHICLE_SPEED", "SPD_Speed"),
    "load": _lsb("WHEEL_LOAD", "WL_LoadFL"),
    "duty": _lsb("DAMPER_COMMAND", "CMD_DutyFL"),
    "current": _lsb("AMPLIFIER_STATUS", "AMP_CurrentFL"),
    "alpha": _lsb("CONTROLLER_STATUS", "CS_AlphaFL"),
}


@pytest.mark.parametrize("sample_type", SAMPLE_TYPES, ids=lambda t: t.__name__)
@settings(max_examples=150, deadline=None)
@given(data=st.data())
def test_round_trip_within_one_lsb(sample_type: type[Any], data: st.DataObject) -> None:
    sample = data.draw(SAMPLES[sample_type])
    enc = FrameEncoder(DB)
    rx = FrameReceiver(DB)
    msg = enc.encode(sample, timestamp=1.5)
    assert msg.timestamp == 1.5 and not msg.is_extended_id and not msg.is_fd
    back = rx.receive(msg, now=0.0)
    assert back is not None, rx.rejections
    assert type(back) is sample_type
    for name in sample.__slots__:
        want, got = getattr(sample, name), getattr(back, name)
        if name == "sync_cycle":
            assert got == (None if want is None else want % 128)
            continue
        assert _close(want, got, LSB.get(name, 0.0)), (name, want, got)


@settings(max_examples=300, deadline=None)
@given(data=st.data(), counter=st.integers(0, 15))
def test_fast_path_encode_is_bit_exact_with_cantools(data: st.DataObject, counter: int) -> None:
    sample_type = data.draw(st.sampled_from(SAMPLE_TYPES))
    sample = data.draw(SAMPLES[sample_type])
    spec = DB.spec_for(sample_type)
    c = spec.compiled
    values = spec.binding.to_values(sample)
    ours = c.pack(values, counter)
    signals = {
        n: (int(v) if isinstance(v, bool) else v) for n, v in zip(c.signals, values, strict=True)
    }
    msg = DB.dbc.get_message_by_name(c.name)
    if c.e2e is not None:
        signals[c.e2e.counter_signal] = counter
        signals[c.e2e.crc_signal] = 0
        zeroed = msg.encode(signals, strict=True)
        body = bytes(b for i, b in enumerate(zeroed) if i != c.e2e.crc_byte)
        signals[c.e2e.crc_signal] = e2e_crc(c.e2e.data_id, body)
    assert ours == msg.encode(signals, strict=True)


@settings(max_examples=500, deadline=None)
@given(data=st.data())
def test_fast_path_decode_is_bit_exact_with_cantools(data: st.DataObject) -> None:
    spec = data.draw(st.sampled_from(DB.specs))
    c = spec.compiled
    payload = data.draw(st.binary(min_size=c.dlc, max_size=c.dlc))
    msg = DB.dbc.get_message_by_name(c.name)
    ref = msg.decode(payload, decode_choices=False, scaling=True)
    ours = c.unpack(payload)
    in_range = all(
        msg.get_signal_by_name(n).minimum <= ref[n] <= msg.get_signal_by_name(n).maximum
        for n in c.signals
    )
    if ours is None:
        assert not in_range
    else:
        assert in_range
        assert ours == tuple(ref[n] for n in c.signals)
        assert [type(x) for x in ours] == [type(ref[n]) for n in c.signals]


# AUTOSAR SWS CRC Library example vectors: (data, CRC8 SAE J1850, CRC8H2F)
CRC_VECTORS = [
    (b"123456789", 0x4B, 0xDF),  # catalogue check values
    (bytes([0x00, 0x00, 0x00, 0x00]), 0x59, 0x12),
    (bytes([0xF2, 0x01, 0x83]), 0x37, 0xC2),
    (bytes([0x0F, 0xAA, 0x00, 0x55]), 0x79, 0xC6),
    (bytes([0x00, 0xFF, 0x55, 0x11]), 0xB8, 0x77),
    (bytes([0x33, 0x22, 0x55, 0xAA, 0xBB, 0xCC, 0xDD, 0xEE, 0xFF]), 0xCB, 0x11),
    (bytes([0x92, 0x6B, 0x55]), 0x8C, 0x33),
    (bytes([0xFF, 0xFF, 0xFF, 0xFF]), 0x74, 0x6C),
    (b"", 0x00, 0x00),  # init 0xFF xor final 0xFF
]


@pytest.mark.parametrize("data, j1850, h2f", CRC_VECTORS)
def test_crc8_known_answers(data: bytes, j1850: int, h2f: int) -> None:
    assert crc8_sae_j1850(data) == j1850
    assert crc8_h2f(data) == h2f


def _min_undetected_weight(poly: int, data_bits: int) -> int:
    """Smallest weight (2, 3, or 4 meaning >= 4) of an error a CRC-8 misses in a codeword of
    ``data_bits`` + 8 bits: e is missed iff e(x) mod g(x) == 0, i.e. its syndromes cancel."""
    n = data_bits + 8
    syndrome = []
    for i in range(n):
        r = 1 << i
        while r.bit_length() > 8:
            r ^= (0x100 | poly) << (r.bit_length() - 9)
        syndrome.append(r)
    if len(set(syndrome)) < n:
        return 2
    where = {r: i for i, r in enumerate(syndrome)}
    for i in range(n):
        for j in range(i + 1, n):
            k = where.get(syndrome[i] ^ syndrome[j])
            if k is not None and k not in (i, j):
                return 3
    return 4


@pytest.mark.parametrize("data_bits", [64, 72])  # data id + 6 or 7 payload bytes
def test_hamming_distance_of_the_two_crc8_at_our_lengths(data_bits: int) -> None:
    assert _min_undetected_weight(0x2F, data_bits) == 4  # CRC-8H2F: HD 4
    assert _min_undetected_weight(0x1D, data_bits) == 3  # SAE J1850: HD 3
    assert _min_undetected_weight(0x2F, 120) == 2  # 0x2F's HD-4 range ends at 119 bits


def test_e2e_crc_detects_every_3_bit_error_where_j1850_does_not() -> None:
    # the reason for 0x2F (docs/firmware_interface.md): HD 4 at our 72-bit messages
    base = bytes(range(9))
    flips = (0, 3, 35)  # a 3-bit pattern divisible by the J1850 polynomial

    def flipped(data: bytes) -> bytes:
        b = bytearray(data)
        for bit in flips:
            b[bit // 8] ^= 0x80 >> (bit % 8)
        return bytes(b)

    assert crc8_sae_j1850(flipped(base)) == crc8_sae_j1850(base)
    assert crc8_h2f(flipped(base)) != crc8_h2f(base)


def test_e2e_crc_covers_data_id_then_payload() -> None:
    assert e2e_crc(0x1A20, b"\x01\x02") == crc8_h2f(b"\x20\x1a\x01\x02")
    msg = FrameEncoder(DB).encode(DamperCommand((0.1, 0.2, 0.3, 0.4)))
    c = DB.spec_for(DamperCommand).compiled
    assert c.e2e is not None
    assert msg.data[0] == e2e_crc(c.e2e.data_id, bytes(msg.data[1:]))


def test_counter_rolls_per_message_and_encoders_are_independent() -> None:
    enc = FrameEncoder(DB)
    counters = []
    for _ in range(18):
        counters.append(enc.encode(ImuSample(0.0, 0.0, 0.0)).data[1] & 0x0F)
    assert counters == [i % 16 for i in range(18)]
    assert enc.counter(TravelSample) == 0  # another message's counter did not move
    assert FrameEncoder(DB, first_counter=5).encode(ImuSample(0, 0, 0)).data[1] & 0x0F == 5


def test_out_of_range_values_saturate_and_nan_raises() -> None:
    enc = FrameEncoder(DB)
    rx = FrameReceiver(DB)
    back = rx.receive(enc.encode(ImuSample(1e9, -math.inf, 5.0)), 0.0)
    assert back == ImuSample(50.0, -4.0, 4.0)
    cmd = rx.receive(enc.encode(DamperCommand((-0.5, 1.7, 0.5, 0.5))), 0.0)
    assert isinstance(cmd, DamperCommand) and cmd.duty == (0.0, 1.0, 0.5, 0.5)
    status = rx.receive(
        enc.encode(ControllerStatus(ControllerMode.ACTIVE, (0, 0, 0, 0), 10**6, 300)), 0.0
    )
    assert isinstance(status, ControllerStatus)
    assert status.overruns == 65535 and status.heartbeat == 300 % 256
    with pytest.raises(ValueError, match="TRAVEL"):
        enc.encode(TravelSample((0.0, math.nan, 0.0, 0.0)))
    with pytest.raises(TypeError):
        enc.encode(object())  # type: ignore[arg-type]


def test_sync_echo() -> None:
    enc = FrameEncoder(DB)
    rx = FrameReceiver(DB)
    sync = rx.receive(enc.encode(SyncFrame(1000)), 0.0)
    assert sync == SyncFrame(1000 % 256)
    assert isinstance(sync, SyncFrame)
    cmd = rx.receive(enc.encode(DamperCommand((0.5,) * 4, sync_cycle=sync.cycle)), 0.0)
    assert isinstance(cmd, DamperCommand)
    assert sync_echo_matches(cmd, 1000) and not sync_echo_matches(cmd, 1001)
    plain = rx.receive(enc.encode(DamperCommand((0.5,) * 4)), 0.0)
    assert isinstance(plain, DamperCommand) and plain.sync_cycle is None
    assert not sync_echo_matches(plain, 0)


def test_wheel_load_and_amplifier_status_fields() -> None:
    enc = FrameEncoder(DB)
    rx = FrameReceiver(DB)
    wl = rx.receive(enc.encode(WheelLoadSample((5445.0, 0.0, 20000.0, 12.0))), 0.0)
    assert wl == WheelLoadSample((5445.0, 0.0, 20000.0, 10.0))
    st_in = AmplifierStatus(
        (2.0, 0.0, 4.2, 1.0),
        AmplifierFault.OPEN_COIL | AmplifierFault.UNDERVOLTAGE,
        (False, True, False, False),
        output_enabled=False,
    )
    assert rx.receive(enc.encode(st_in), 0.0) == st_in


@pytest.fixture(scope="module")
def variant_db(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """The matrix with other layouts/scalings: offsets, integer scale with offset, unsigned."""
    from pathlib import Path

    text = Path(DB.path).read_text()
    for old, new in (
        (
            ' SG_ SPD_Speed : 0|16@1- (0.01,0) [-30|100] "m/s"',
            ' SG_ SPD_Speed : 0|16@1+ (0.005,-50) [-50|100] "m/s"',
        ),
        (
            ' SG_ WL_LoadFL : 0|12@1+ (5,0) [0|20000] "N"',
            ' SG_ WL_LoadFL : 0|12@1+ (5,-100) [-100|20000] "N"',
        ),
        (
            " SG_ IMU_HeaveAccel : 12|16@1- (0.002,0) [-50|50]",
            " SG_ IMU_HeaveAccel : 12|16@1- (0.0025,1.5) [-48.5|51.5]",
        ),
    ):
        assert old in text
        text = text.replace(old, new)
    p = tmp_path_factory.mktemp("variant") / "variant.dbc"
    p.write_text(text)
    return load_database(str(p))


@settings(max_examples=200, deadline=None)
@given(data=st.data())
def test_generated_code_follows_a_changed_dbc(variant_db: Any, data: st.DataObject) -> None:
    db = variant_db
    name = data.draw(st.sampled_from(["VEHICLE_SPEED", "WHEEL_LOAD", "IMU"]))
    c = db.spec_by_name(name).compiled
    msg = db.dbc.get_message_by_name(name)
    values = tuple(
        data.draw(
            st.floats(
                float(msg.get_signal_by_name(n).minimum),
                float(msg.get_signal_by_name(n).maximum),
                allow_nan=False,
            )
        )
        for n in c.signals
    )
    payload = c.pack(values, 0)
    signals = dict(zip(c.signals, values, strict=True))
    if c.e2e is not None:
        signals[c.e2e.counter_signal] = 0
        signals[c.e2e.crc_signal] = payload[c.e2e.crc_byte]
    assert payload == msg.encode(signals, strict=True)
    ref = msg.decode(payload, decode_choices=False)
    assert c.unpack(payload) == tuple(ref[n] for n in c.signals)
