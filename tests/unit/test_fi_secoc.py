"""SecOC profile (semiactive.firmware_interface.secoc) and its codec hook (docs/security.md).

AES-CMAC against the RFC 4493 test vectors; the secured PDU round trip, any bit flip, replays,
lost PDUs, the freshness wrap and reconstruction under hypothesis; the DBC's SecOC variants and
the FrameEncoder/FrameReceiver hook: the issue's spoofer (a classic IMU frame with a correct
CRC and the next counter) is rejected as ``mac``, a replayed secured frame as ``freshness``.
"""

from __future__ import annotations

import random
from pathlib import Path

import can
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from semiactive.config import SafetyConfig
from semiactive.errors import UserError
from semiactive.firmware_interface.codec import (
    UNKNOWN,
    FrameEncoder,
    FrameReceiver,
    RejectReason,
    load_database,
    secure_link,
)
from semiactive.firmware_interface.frames import (
    ControllerMode,
    DamperCommand,
    ImuSample,
    TravelSample,
)
from semiactive.firmware_interface.secoc import (
    Authenticator,
    SecOCFailure,
    SecOCKey,
    SecuredLayout,
    Verifier,
    aes_cmac,
    reconstruct_freshness,
)

DB = load_database()
KEY = SecOCKey(bytes.fromhex("000102030405060708090a0b0c0d0e0f"), "test")
OTHER_KEY = SecOCKey(bytes.fromhex("0f0e0d0c0b0a09080706050403020100"), "other")
IMU = DB.secured["IMU"]
CMD = DB.secured["DAMPER_COMMAND"]
DBC_TEXT = (Path(__file__).resolve().parents[2] / "dbc" / "semiactive.dbc").read_text()

# ---- AES-CMAC: RFC 4493 section 4 -----------------------------------------------------------

RFC4493_KEY = bytes.fromhex("2b7e151628aed2a6abf7158809cf4f3c")
RFC4493_MESSAGE = bytes.fromhex(
    "6bc1bee22e409f96e93d7e117393172a"
    "ae2d8a571e03ac9c9eb76fac45af8e51"
    "30c81c46a35ce411e5fbc1191a0a52ef"
    "f69f2445df4f9b17ad2b417be66c3710"
)


@pytest.mark.parametrize(
    ("length", "mac"),
    [
        (0, "bb1d6929e95937287fa37d129b756746"),
        (16, "070a16b46b4d4144f79bdd9dd04a287c"),
        (40, "dfa66747de9ae63030ca32611497c827"),
        (64, "51f0bebf7e3b9d92fc49741779363cfe"),
    ],
)
def test_aes_cmac_matches_rfc4493_vectors(length: int, mac: str) -> None:
    assert aes_cmac(RFC4493_KEY, RFC4493_MESSAGE[:length]).hex() == mac


def test_secured_mac_is_the_truncated_cmac_over_data_id_payload_and_full_freshness() -> None:
    payload = bytes(range(7))
    pdu = Authenticator(IMU, KEY, freshness=0x1234_5678).secure(payload)
    fv = 0x1234_5679
    expected = aes_cmac(KEY.material, IMU.data_id.to_bytes(2, "big") + payload + fv.to_bytes(8))
    assert pdu[:7] == payload
    assert pdu[7:9] == (fv & 0xFFFF).to_bytes(2, "little")
    assert pdu[9:17] == expected[:8]
    assert pdu[17:] == bytes(3) and len(pdu) == IMU.length == 20


# ---- the profile -----------------------------------------------------------------------------

payloads = st.binary(min_size=IMU.authentic_length, max_size=IMU.authentic_length)


@given(st.lists(payloads, min_size=1, max_size=40), st.integers(0, 2**64 - 100))
def test_round_trip_any_payloads_from_any_freshness(frames: list[bytes], start: int) -> None:
    tx = Authenticator(IMU, KEY, freshness=start)
    rx = Verifier(IMU, KEY, freshness=start)
    for p in frames:
        assert rx.verify(tx.secure(p)) == p
    assert rx.freshness == tx.freshness == start + len(frames)


@given(payloads, st.integers(0, 2**40), st.data())
def test_any_bit_flip_is_rejected_and_changes_nothing(
    payload: bytes, start: int, data: st.DataObject
) -> None:
    tx = Authenticator(IMU, KEY, freshness=start)
    rx = Verifier(IMU, KEY, freshness=start)
    pdu = bytearray(tx.secure(payload))
    bit = data.draw(st.integers(0, 8 * len(pdu) - 1))
    pdu[bit // 8] ^= 1 << (bit % 8)
    assert isinstance(rx.verify(bytes(pdu)), SecOCFailure)
    assert rx.freshness == start
    pdu[bit // 8] ^= 1 << (bit % 8)  # the genuine PDU still verifies afterwards
    assert rx.verify(bytes(pdu)) == payload


@settings(max_examples=50)
@given(st.lists(payloads, min_size=2, max_size=30), st.data())
def test_replay_of_any_earlier_pdu_is_a_freshness_failure(
    frames: list[bytes], data: st.DataObject
) -> None:
    tx = Authenticator(IMU, KEY)
    rx = Verifier(IMU, KEY)
    sent = [tx.secure(p) for p in frames]
    for pdu in sent:
        rx.verify(pdu)
    old = sent[data.draw(st.integers(0, len(sent) - 1))]
    assert rx.verify(old) is SecOCFailure.FRESHNESS
    assert rx.freshness == len(frames)


@given(st.integers(0, 2**64 - 2**17), st.integers(1, 2**16))
def test_reconstruction_recovers_any_step_within_the_truncated_range(
    latest: int, step: int
) -> None:
    fv = latest + step
    assert reconstruct_freshness(latest, fv & 0xFFFF, 16) == fv


@given(st.integers(0, 2**20), st.integers(0, 0xFFFF))
def test_reconstruction_is_always_strictly_above_latest(latest: int, truncated: int) -> None:
    fv = reconstruct_freshness(latest, truncated, 16)
    assert latest < fv <= latest + 2**16 and fv & 0xFFFF == truncated


@given(st.integers(0, 2**16 - 1), st.integers(1, 2**16 - 1))
def test_lost_pdus_across_the_16_bit_wrap_are_followed(start: int, lost: int) -> None:
    """Any number of lost PDUs below 2**16, wherever the truncated counter wraps."""
    tx = Authenticator(IMU, KEY, freshness=0xFFF0 + start)
    rx = Verifier(IMU, KEY, freshness=0xFFF0 + start)
    tx.freshness += lost  # these PDUs never reached the receiver
    assert rx.verify(tx.secure(b"\x01" * 7)) == b"\x01" * 7
    assert rx.freshness == 0xFFF0 + start + lost + 1


def test_acceptance_window_refuses_larger_steps_and_keeps_state() -> None:
    tx = Authenticator(IMU, KEY)
    rx = Verifier(IMU, KEY, window=4)
    assert rx.verify(tx.secure(bytes(7))) == bytes(7)
    tx.freshness += 4  # 4 lost: the next one is a step of 5
    assert rx.verify(tx.secure(bytes(7))) is SecOCFailure.FRESHNESS
    assert rx.freshness == 1
    tx2 = Authenticator(IMU, KEY, freshness=4)  # a step of 4 is accepted
    assert rx.verify(tx2.secure(bytes(7))) == bytes(7)
    with pytest.raises(ValueError, match="acceptance window"):
        Verifier(IMU, KEY, window=2**16 + 1)


def test_wrong_key_other_data_id_and_padding_are_mac_failures() -> None:
    pdu = Authenticator(IMU, KEY).secure(bytes(7))
    assert Verifier(IMU, OTHER_KEY).verify(pdu) is SecOCFailure.MAC
    other = SecuredLayout(**{**_fields(IMU), "data_id": IMU.data_id + 1})
    assert Verifier(other, KEY).verify(pdu) is SecOCFailure.MAC
    padded = pdu[:-1] + b"\x01"
    assert Verifier(IMU, KEY).verify(padded) is SecOCFailure.MAC
    assert Verifier(IMU, KEY).verify(pdu[:-1]) is SecOCFailure.MAC


def test_freshness_beyond_64_bits_is_refused_and_the_sender_stops() -> None:
    tx = Authenticator(IMU, KEY, freshness=2**64 - 2)
    rx = Verifier(IMU, KEY, freshness=2**64 - 1)
    assert rx.verify(tx.secure(bytes(7))) is SecOCFailure.FRESHNESS
    with pytest.raises(OverflowError, match="exhausted"):
        tx.secure(bytes(7))


def test_layout_rules() -> None:
    base = _fields(IMU)
    for change, text in (
        ({"freshness_bits": 12}, "whole bytes"),
        ({"mac_bits": 16}, "24..128"),
        ({"length": 18}, "not a CAN FD frame length"),
        ({"length": 16}, "do not fit"),
        ({"data_id": 70000}, "16-bit"),
    ):
        with pytest.raises(ValueError, match=text):
            SecuredLayout(**{**base, **change})
    with pytest.raises(ValueError, match="authentic PDU has 7 bytes"):
        Authenticator(IMU, KEY).secure(bytes(8))


def test_key_repr_never_shows_the_key() -> None:
    k = SecOCKey(bytes.fromhex("a1b2c3d4e5f60718293a4b5c6d7e8f90"), "/run/credentials/x")
    for text in (repr(k), str(k), f"{k}", repr([k])):
        assert "a1b2" not in text and "xa1" not in text and "/run/credentials/x" in text
    with pytest.raises(ValueError, match="16 bytes"):
        SecOCKey(bytes(15), "short")


def _fields(layout: SecuredLayout) -> dict[str, object]:
    return {f: getattr(layout, f) for f in SecuredLayout.__dataclass_fields__}


# ---- the DBC's SecOC variants -----------------------------------------------------------------


def test_dbc_has_fd_variants_of_imu_and_command() -> None:
    assert set(DB.secured) == {"IMU", "DAMPER_COMMAND"}
    for lay, spec in ((IMU, DB.spec_by_name("IMU")), (CMD, DB.spec_by_name("DAMPER_COMMAND"))):
        msg = DB.dbc.get_message_by_name(lay.name)
        assert msg.is_fd and lay.length == msg.length == 20
        assert lay.authentic_id == spec.frame_id and lay.authentic_length == spec.dlc
        assert (lay.freshness_bits, lay.mac_bits) == (16, 64)
        assert DB.spec_by_id(lay.frame_id) is None  # not a message of its own for the codec
    assert IMU.data_id != CMD.data_id


def test_secured_layout_of_a_message_without_variant_is_a_user_error() -> None:
    with pytest.raises(UserError, match=r"TRAVEL has no SecOC variant .*DAMPER_COMMAND, IMU"):
        DB.secured_layout("TRAVEL")


def _dbc_with(tmp_path: Path, old: str, new: str) -> Path:
    assert old in DBC_TEXT, old
    p = tmp_path / "m.dbc"
    p.write_text(DBC_TEXT.replace(old, new, 1))
    return p


@pytest.mark.parametrize(
    ("old", "new", "error"),
    [
        (
            'BA_ "VFrameFormat" BO_ 56 14;',
            'BA_ "VFrameFormat" BO_ 56 0;',
            "IMU_SECURED: a SecOC variant must be a CAN FD frame",
        ),
        (
            'BA_ "SecOCDataId" BO_ 56 6968;',
            'BA_ "SecOCDataId" BO_ 56 6952;',
            "DAMPER_COMMAND_SECURED and IMU_SECURED share SecOCDataId",
        ),
        ('BA_ "SecOCDataId" BO_ 56 6968;', "", "IMU_SECURED: needs a SecOCDataId"),
        (
            'BA_ "SecOCAuthenticPdu" BO_ 56 "IMU";',
            'BA_ "SecOCAuthenticPdu" BO_ 56 "IMUX";',
            "SecOCAuthenticPdu 'IMUX' is not a message",
        ),
        (
            " SG_ IMUS_Freshness : 56|16@1+",
            " SG_ IMUS_Freshness : 64|8@1+",
            "freshness must start at bit 56",
        ),
        (
            " SG_ IMUS_Mac : 72|64@1+",
            " SG_ IMUS_Mac : 72|60@1+",
            "unsigned whole bytes",
        ),
        (
            "BO_ 56 IMU_SECURED: 20 IMU\n SG_ IMU_CRC : 0|8@1+",
            "BO_ 56 IMU_SECURED: 20 IMU\n SG_ IMU_CRC : 0|8@1-",
            "signal IMU_CRC must repeat IMU's layout",
        ),
        ("BO_ 56 IMU_SECURED: 20 IMU", "BO_ 56 IMU_SECURED: 18 IMU", "18 bytes is not a CAN FD"),
        (
            'BA_ "SecOCAuthenticPdu" BO_ 40 "DAMPER_COMMAND";',
            'BA_ "SecOCAuthenticPdu" BO_ 40 "IMU";',
            "signal IMU_CRC must repeat IMU's layout",  # the command's signals are not IMU's
        ),
    ],
)
def test_bad_secoc_variants_are_one_line_errors(
    tmp_path: Path, old: str, new: str, error: str
) -> None:
    path = _dbc_with(tmp_path, old, new)
    with pytest.raises(UserError) as exc:
        load_database(str(path))
    assert error in str(exc.value) and str(path) in str(exc.value)
    assert "\n" not in str(exc.value)


def test_two_variants_of_one_message_are_an_error(tmp_path: Path) -> None:
    block = DBC_TEXT.split("BO_ 56 IMU_SECURED: 20 IMU\n", 1)[1].split("\n\n", 1)[0]
    text = DBC_TEXT.replace(
        "BO_ 48 IMU: 7 IMU\n", f"BO_ 57 IMU_SECURED2: 20 IMU\n{block}\n\nBO_ 48 IMU: 7 IMU\n", 1
    )
    text = text.replace(
        'BA_ "SecOCDataId" BO_ 56 6968;',
        'BA_ "SecOCDataId" BO_ 56 6968;\nBA_ "SecOCDataId" BO_ 57 6969;\n'
        'BA_ "SecOCAuthenticPdu" BO_ 57 "IMU";\nBA_ "VFrameFormat" BO_ 57 14;',
    )
    p = tmp_path / "two.dbc"
    p.write_text(text)
    with pytest.raises(UserError, match="IMU_SECURED2 and IMU_SECURED both secure IMU"):
        load_database(str(p))


# ---- the codec hook ---------------------------------------------------------------------------


def _secured_pair(
    names: tuple[str, ...] = ("IMU", "DAMPER_COMMAND"),
) -> tuple[FrameEncoder, FrameReceiver]:
    tx = FrameEncoder(DB)
    rx = FrameReceiver(DB, SafetyConfig())
    secure_link(DB, names, KEY, encoder=tx, receiver=rx)
    return tx, rx


COMMAND = DamperCommand((0.4, 0.5, 0.3, 0.6), True, ControllerMode.ACTIVE, 7)


def test_encoder_sends_secured_fd_frames_and_receiver_decodes_them() -> None:
    tx, rx = _secured_pair()
    for k in range(5):
        imu = ImuSample(0.5 + k * 0.01, 0.02, -0.01)
        m = tx.encode(imu, timestamp=k * 1e-3)
        assert (m.arbitration_id, m.is_fd, m.bitrate_switch, m.dlc) == (IMU.frame_id, 1, 1, 20)
        assert rx.receive(m, k * 1e-3) == rx.latest(ImuSample)
        c = tx.encode(COMMAND)
        assert c.arbitration_id == CMD.frame_id and c.is_fd
        assert rx.receive(c, k * 1e-3) == COMMAND
    assert rx.is_valid(ImuSample, 4e-3) and not rx.rejections
    # travel is not secured: classic as before
    t = tx.encode(TravelSample((0.01, 0.0, 0.0, 0.0)))
    assert not t.is_fd and rx.receive(t, 5e-3) is not None


def test_the_issues_spoofer_classic_frame_with_good_crc_and_counter_is_a_mac_reject() -> None:
    tx, rx = _secured_pair(("IMU",))
    spoofer = FrameEncoder(DB)  # no key: a classic IMU frame, correct CRC and next counter
    for k in range(10):
        forged = spoofer.encode(ImuSample(49.0, 0.0, 0.0))
        assert rx.receive(forged, k * 1e-3) is None
        assert rx.last_rejection is not None and rx.last_rejection.reason is RejectReason.MAC
        real = tx.encode(ImuSample(0.1, 0.0, 0.0))
        assert rx.receive(real, k * 1e-3) is not None
    assert rx.rejections == {("IMU", RejectReason.MAC): 10}
    latest = rx.latest(ImuSample)
    assert latest is not None and latest.heave_accel == pytest.approx(0.1)


def test_one_forged_frame_before_each_real_one_keeps_the_message_invalid() -> None:
    """The issue's attack pattern: without SecOC the receiver stays valid (alternating bad and
    good frames never reach invalid_after in a row); an authentication failure invalidates."""
    tx, rx = _secured_pair(("IMU",))
    spoofer = FrameEncoder(DB)
    for k in range(3):
        rx.receive(tx.encode(ImuSample(0.1, 0.0, 0.0)), k * 1e-3)
    assert rx.is_valid(ImuSample, 2e-3)
    for k in range(3, 20):
        rx.receive(spoofer.encode(ImuSample(49.0, 0.0, 0.0)), k * 1e-3)
        assert not rx.is_valid(ImuSample, k * 1e-3)
        assert rx.receive(tx.encode(ImuSample(0.1, 0.0, 0.0)), k * 1e-3) is not None
        assert not rx.is_valid(ImuSample, k * 1e-3)
    for k in range(20, 23):  # the spoofer stopped: valid after valid_after good frames
        rx.receive(tx.encode(ImuSample(0.1, 0.0, 0.0)), k * 1e-3)
    assert rx.is_valid(ImuSample, 22e-3)


def test_forged_secured_frame_mac_and_replayed_frame_freshness() -> None:
    tx, rx = _secured_pair(("IMU",))
    first = tx.encode(ImuSample(0.1, 0.0, 0.0))
    assert rx.receive(first, 0.0) is not None
    real = tx.encode(ImuSample(0.2, 0.0, 0.0))
    forged = bytearray(real.data)
    forged[3] ^= 0x40  # a changed heave value: CRC would need fixing too, the MAC cannot be
    m = can.Message(
        arbitration_id=IMU.frame_id,
        data=bytes(forged),
        is_fd=True,
        is_extended_id=False,
        check=False,
    )
    assert rx.receive(m, 1e-3) is None
    assert rx.last_rejection is not None and rx.last_rejection.reason is RejectReason.MAC
    assert rx.receive(real, 1e-3) is not None
    assert rx.receive(first, 2e-3) is None  # replayed
    assert rx.last_rejection is not None and rx.last_rejection.reason is RejectReason.FRESHNESS
    assert rx.receive(real, 2e-3) is None  # replayed again
    classic = can.Message(
        arbitration_id=IMU.frame_id, data=bytes(real.data)[:8], is_extended_id=False
    )
    assert rx.receive(classic, 3e-3) is None  # a classic frame on the secured ID
    short = can.Message(
        arbitration_id=IMU.frame_id, data=bytes(real.data)[:16], is_fd=True, is_extended_id=False
    )
    assert rx.receive(short, 3e-3) is None
    assert rx.rejections == {
        ("IMU", RejectReason.MAC): 2,
        ("IMU", RejectReason.FRESHNESS): 2,
        ("IMU", RejectReason.DLC): 1,
    }


def test_receiver_without_security_rejects_secured_frames_as_fd() -> None:
    tx, _ = _secured_pair(("IMU",))
    rx = FrameReceiver(DB, SafetyConfig())
    assert rx.receive(tx.encode(ImuSample(0.1, 0.0, 0.0)), 0.0) is None
    assert rx.rejections == {(UNKNOWN, RejectReason.FD_FRAME): 1}


def test_secure_link_skips_untracked_messages_and_rejects_unknown_names() -> None:
    rx = FrameReceiver(DB, SafetyConfig(), accept={DamperCommand})
    secure_link(DB, ("IMU", "DAMPER_COMMAND"), KEY, receiver=rx)  # IMU untracked: no verifier
    with pytest.raises(UserError, match="TRAVEL has no SecOC variant"):
        secure_link(DB, ("TRAVEL",), KEY, receiver=rx)


def test_random_frames_on_a_secured_receiver_count_every_rejection() -> None:
    """Fuzz: random, forged, replayed and genuine frames; every frame is counted exactly once
    and both SecOC reasons occur (the plain receiver's fuzz is in test_fi_receiver.py)."""
    rng = random.Random(20261215)
    tx, rx = _secured_pair()
    spoofer = FrameEncoder(DB)
    sent: list[can.Message] = []
    total = 0
    for k in range(5000):
        now = k * 1e-4
        choice = rng.random()
        if choice < 0.4:
            m = tx.encode(ImuSample(rng.uniform(-60, 60), 0.0, 0.0))
            sent.append(m)
        elif choice < 0.55 and sent:
            m = rng.choice(sent)
        elif choice < 0.7:
            m = spoofer.encode(ImuSample(rng.uniform(-60, 60), 0.0, 0.0))
        else:
            layout = rng.choice((IMU, CMD))
            data = bytes(rng.getrandbits(8) for _ in range(rng.choice((16, 20, 24))))
            m = can.Message(
                arbitration_id=layout.frame_id,
                data=data,
                is_fd=True,
                is_extended_id=False,
                check=False,
            )
        rx.receive(m, now)
        total += 1
    s = rx.stats
    assert s.accepted + s.rejected + s.ignored == total
    assert sum(rx.rejections.values()) == s.rejected
    reasons = rx.rejections_by_reason()
    assert {RejectReason.MAC, RejectReason.FRESHNESS, RejectReason.DLC} <= set(reasons)


# ---- a restarted sender: the bounded resynchronisation window (issue 25 item 12) ------------


def test_without_a_resync_window_a_restarted_sender_is_refused_until_it_passes() -> None:
    """The documented behaviour: a receiver whose saved freshness is 50 000 refuses a sender
    that restarted at 1 (every PDU's MAC is checked at a value above 50 000)."""
    rx = Verifier(IMU, KEY, freshness=50_000)
    tx = Authenticator(IMU, KEY)
    payload = bytes(IMU.authentic_length)
    assert all(isinstance(rx.verify(tx.secure(payload)), SecOCFailure) for _ in range(100))
    assert rx.freshness == 50_000


def test_a_resync_window_accepts_a_restarted_sender_after_three_pdus_in_sequence() -> None:
    rx = Verifier(IMU, KEY, freshness=50_000, resync_window=1000)
    tx = Authenticator(IMU, KEY)
    payload = bytes(range(IMU.authentic_length))
    got = [rx.verify(tx.secure(payload)) for _ in range(5)]
    assert got[:2] == [SecOCFailure.FRESHNESS] * 2  # authentic, not yet shown to be a restart
    assert got[2:] == [payload] * 3
    assert rx.freshness == 5 and rx.resyncs == 1


def test_the_resync_window_is_bounded_and_keeps_replay_protection() -> None:
    payload = bytes(IMU.authentic_length)
    # a sender beyond the window (5000 PDUs into its life) is not a restart
    rx = Verifier(IMU, KEY, freshness=50_000, resync_window=1000)
    tx = Authenticator(IMU, KEY, freshness=5000)
    assert all(isinstance(rx.verify(tx.secure(payload)), SecOCFailure) for _ in range(5))
    assert rx.freshness == 50_000 and rx.resyncs == 0
    # PDUs out of sequence (a replay of scattered recorded ones) never make a run of three
    rx = Verifier(IMU, KEY, freshness=50_000, resync_window=1000)
    tx = Authenticator(IMU, KEY)
    pdus = [tx.secure(payload) for _ in range(10)]
    for k in (0, 2, 4, 6, 8, 1, 3):
        assert rx.verify(pdus[k]) == SecOCFailure.FRESHNESS
    assert rx.freshness == 50_000
    # after a resync the PDUs before it are replays again
    for k in (7, 8, 9):
        rx.verify(pdus[k])
    assert rx.freshness == 10 and rx.verify(pdus[8]) == SecOCFailure.FRESHNESS
    # forged PDUs are MAC failures, with or without the window
    bad = bytearray(tx.secure(payload))
    bad[-1] ^= 1
    assert rx.verify(bytes(bad)) == SecOCFailure.MAC


def test_the_config_resync_window_reaches_the_daemons_verifiers(tmp_path: Path) -> None:
    from test_keystore import KEY_HEX, _config, _key_file

    from semiactive.config import load_config
    from semiactive.daemon.daemon import Daemon

    _key_file(tmp_path, KEY_HEX.encode())
    cfg = load_config(
        _config(tmp_path, {"authenticate": ["IMU"], "key_file": "k.key", "resync_window": 500})
    )
    daemon = Daemon(cfg, record=False)
    assert daemon.io.verifiers["IMU"].resync_window == 500
