"""``/can/decoded/<MESSAGE>`` (issue 22): the DBC signals of the messages ``logging.decoded``
names, as typed Protobuf channels generated from the DBC, in the log (and the live view: the
interop tier), decoded here from the file's own schema as Foxglove would."""

from __future__ import annotations

from pathlib import Path

import can
import pytest

from semiactive.config import builtin_config_path, load_config
from semiactive.daemon.decoded import DecodedSignals, decoded_signals
from semiactive.errors import UserError
from semiactive.firmware_interface.codec import load_database
from semiactive.hil.inprocess import run_virtual
from semiactive.hil_sim.node_cli import shortened
from semiactive.hil_sim.scenario import load_scenario
from semiactive.recording import inspect, read_frames

ROOT = Path(__file__).resolve().parents[2]
DECODED = ["AMPLIFIER_STATUS", "WHEEL_LOAD", "VEHICLE_SPEED", "DAMPER_COMMAND"]


def test_a_hil_log_has_the_decoded_channels_with_the_dbc_values(tmp_path: Path) -> None:
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    cfg = load_config(builtin_config_path())
    cfg = cfg.model_copy(update={"logging": cfg.logging.model_copy(update={"decoded": DECODED})})
    scenario = shortened(load_scenario(ROOT / "scenarios" / "bump.yaml"), 0.3)
    run = run_virtual(cfg, scenario, "adaptive", tmp_path / "hil", lockstep=True)
    [log] = run.log_files
    db = load_database()
    # what cantools makes of every recorded frame of those messages, in order
    want: dict[str, list[dict[str, float]]] = {}
    for fr in read_frames(log):
        try:
            spec = db.dbc.get_message_by_frame_id(fr.arbitration_id)
        except KeyError:
            continue
        if spec.name in DECODED:
            values = spec.decode(fr.data, decode_choices=False)
            want.setdefault(spec.name, []).append({k: float(v) for k, v in values.items()})
    got: dict[str, list[dict[str, float]]] = {}
    with open(log, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for schema, channel, _msg, decoded in reader.iter_decoded_messages():
            if not channel.topic.startswith("/can/decoded/"):
                continue
            name = channel.topic.removeprefix("/can/decoded/")
            assert schema is not None and schema.name == f"semiactive.decoded.{name}"
            # every signal present, zeros included (proto2 presence)
            fields = {f.name: getattr(decoded, f.name) for f in decoded.DESCRIPTOR.fields}
            assert all(decoded.HasField(f) for f in fields)
            got.setdefault(name, []).append(fields)
    assert set(got) == set(DECODED)
    assert got == want
    assert inspect(log).channels["/can/decoded/AMPLIFIER_STATUS"] == len(want["AMPLIFIER_STATUS"])
    amps = [m["AMP_CurrentFL"] for m in got["AMPLIFIER_STATUS"]]
    assert max(amps) > 0.1  # amperes, the physical value


def test_unknown_messages_are_a_clear_error_and_bad_frames_give_nothing() -> None:
    db = load_database()
    with pytest.raises(UserError, match=r"logging.decoded: 'NOPE' is not a message of"):
        DecodedSignals(db, ["WHEEL_LOAD", "NOPE"])
    assert decoded_signals(db, []) is None
    dec = DecodedSignals(db, ["WHEEL_LOAD", "WHEEL_LOAD"])
    assert list(dec.channels) == ["/can/decoded/WHEEL_LOAD"]
    ch = dec.channels["/can/decoded/WHEEL_LOAD"]
    assert ch.signals == ("WL_LoadFL", "WL_LoadFR", "WL_LoadRL", "WL_LoadRR")
    assert ch.units["WL_LoadFL"] == "N"
    short = can.Message(arbitration_id=0x100, data=b"\x01", is_extended_id=False)
    assert dec.encode(short) is None
    std = {"is_extended_id": False}
    assert dec.encode(can.Message(arbitration_id=0x100, is_error_frame=True, **std)) is None
    assert dec.encode(can.Message(arbitration_id=0x030, data=bytes(7), **std)) is None
    assert dec.encode(can.Message(arbitration_id=0x100, data=bytes(6))) is None  # extended id
    ok = dec.encode(can.Message(arbitration_id=0x100, data=bytes(6), **std))
    topic, data = ok or ("", b"")
    assert topic == "/can/decoded/WHEEL_LOAD" and len(data) == 4 * 9  # 4 doubles, zeros too


def test_the_config_takes_the_list(tmp_path: Path) -> None:
    text = (ROOT / "config" / "sts.yaml").read_text()
    assert "\nlogging:\n" in text
    path = tmp_path / "c.yaml"
    path.write_text(
        text.replace("\nlogging:\n", "\nlogging:\n  decoded: [AMPLIFIER_STATUS, WHEEL_LOAD]\n")
    )
    assert load_config(path).logging.decoded == ["AMPLIFIER_STATUS", "WHEEL_LOAD"]
