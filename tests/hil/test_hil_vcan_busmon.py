"""HIL tier vcan, bus monitoring (issue 14.12-14.14): other nodes on vcan0 made with can-utils.

``semiactive run`` and ``semiactive sim node`` as two processes (lockstep, as in
test_hil_vcan.py), ``candump -L`` recording the wire, and:

* the node's ``spoof`` fault (an attacker forging one IMU frame per period with the next counter
  and a good CRC, before the real one): found by the counter pattern, FAILSAFE, recovery;
* ``cansend`` on the daemon's own IDs (DAMPER_COMMAND 0x020, CONTROLLER_STATUS 0x200): a second
  sender, FAILSAFE; ``cangen`` flooding 0x7E0 into the daemon's socket: the kernel's drop count
  (``SO_RXQ_OVFL``) in the exit summary and BUS_HEALTH.

The rate check (more frames of one message than its cycle time allows) is tested in-process
(tests/unit/test_daemon_busmon.py): across processes its outcome depends on how fast the guest
runs the lockstep clock against ``cangen``'s wall-clock gap (a first try here was 1.45x against
the 1.5x bound, with half the frames lost to the socket queue), so it is no vcan test.

Each run is a few thousand lockstep cycles (~40 ms each in the QEMU guest). Only behaviour is
asserted (frames, modes, counts), never timing beyond the lockstep clock's own.
"""

from __future__ import annotations

import re
import subprocess
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import can
import pytest
import yaml
from hilkit import FAULTS, VCAN, Outcome, process_run

from semiactive.config import Config
from semiactive.firmware_interface.codec import Database, FrameReceiver
from semiactive.firmware_interface.frames import BusAlarm, BusHealth

pytestmark = [pytest.mark.vcan, pytest.mark.timeout(1500)]

CMD_ID, STATUS_ID, IMU_ID, HEALTH_ID = 0x020, 0x200, 0x030, 0x201
FORGED_COMMAND = "AA50E8A38F3EFA00"  # issue 14.13's frame


@contextmanager
def candump(path: Path) -> Iterator[None]:
    """``candump -L vcan0`` into ``path`` while the block runs."""
    with open(path, "w", encoding="ascii") as out:
        proc = subprocess.Popen(["candump", "-L", VCAN], stdout=out)
        try:
            yield
        finally:
            proc.terminate()
            proc.wait(timeout=30)


def read_candump(path: Path) -> list[tuple[int, bytes]]:
    """(id, data) of each data frame of a ``candump -L`` log, in order."""
    frames = []
    for line in path.read_text(encoding="ascii").splitlines():
        m = re.match(r"\(\d+\.\d+\) \S+ ([0-9A-F]+)#([0-9A-F]*)$", line.strip())
        if m:
            frames.append((int(m.group(1), 16), bytes.fromhex(m.group(2))))
    return frames


def command_mode(db: Database, data: bytes) -> int:
    return int(db.dbc.decode_message(CMD_ID, data, decode_choices=False)["CMD_Mode"])


def bus_health(db: Database, frames: list[tuple[int, bytes]]) -> list[BusHealth]:
    rx = FrameReceiver(db, accept={BusHealth})
    out = []
    for fid, data in frames:
        if fid == HEALTH_ID:
            s = rx.receive(can.Message(arbitration_id=fid, data=data, is_extended_id=False), 0.0)
            assert isinstance(s, BusHealth), rx.last_rejection
            out.append(s)
    return out


def summary_of(o: Outcome) -> str:
    [line] = [s for s in o.run.daemon["stderr_summary"] if s.startswith("semiactive run:")]
    return line


def first_failsafe(o: Outcome) -> dict:
    return next(t for t in o.mode_changes() if t["new"] == "FAILSAFE")


def test_vcan_spoofing_node_is_found_and_the_daemon_fails_safe(
    vcan0: str, cfg: Config, db: Database, tmp_path: Path
) -> None:
    dump = tmp_path / "candump.log"
    with candump(dump):
        o = process_run(cfg, FAULTS / "spoof.yaml", tmp_path)
    forged = o.run.node["faulted"]["spoof IMU"]
    assert 200 <= forged <= 201
    assert o.run.rejections == {"IMU:counter_repeat": forged}  # the real frames lost out
    fs = first_failsafe(o)
    assert 0.4 <= fs["t"] <= 0.4 + 10 * o.dt and "two senders of IMU" in fs["message"], fs
    text = summary_of(o)
    assert "bus alarms 1 (" in text and "two_senders IMU" in text and "final mode ACTIVE" in text
    # on the wire: each forged frame right before the real one, with the same counter
    frames = read_candump(dump)
    imu = [d for fid, d in frames if fid == IMU_ID]
    pairs = [i for i in range(1, len(imu)) if imu[i][1] & 0x0F == imu[i - 1][1] & 0x0F]
    assert len(pairs) == forged
    heave = [db.dbc.decode_message(IMU_ID, imu[i - 1])["IMU_HeaveAccel"] for i in pairs]
    assert heave == pytest.approx([49.0] * forged)
    # the daemon's commands: ACTIVE before the attack, FAILSAFE during it
    first_forged = next(
        k for k, (fid, d) in enumerate(frames) if fid == IMU_ID and d == imu[pairs[0] - 1]
    )
    modes_before = [command_mode(db, d) for fid, d in frames[:first_forged] if fid == CMD_ID]
    modes_after = [command_mode(db, d) for fid, d in frames[first_forged:] if fid == CMD_ID]
    assert modes_before[-1] == 2 and 4 in modes_after[:20]
    assert any(h.alarm is BusAlarm.TWO_SENDERS for h in bus_health(db, frames))


def _road(tmp_path: Path, seconds: float) -> Path:
    """A class B road of ``seconds`` for the full car, no faults of its own."""
    scenario = {
        "name": "vcan-busmon",
        "description": "class B road; other nodes appear from can-utils",
        "vehicle": "full",
        "speed": 10.0,
        "duration": seconds,
        "seed": 23,
        "road": {"segments": [{"kind": "iso8608", "class": "B", "duration": seconds}]},
    }
    path = tmp_path / "busmon.yaml"
    path.write_text(yaml.safe_dump(scenario), encoding="utf-8")
    return path


def _run(*argv: str) -> None:
    subprocess.run(argv, check=True, timeout=120)


def test_vcan_cansend_on_own_ids_is_a_second_sender_and_a_flood_shows_socket_drops(
    vcan0: str, cfg: Config, db: Database, tmp_path: Path
) -> None:
    actions = [
        (0.3, lambda: _run("cansend", VCAN, f"020#{FORGED_COMMAND}")),
        (0.3, lambda: _run("cansend", VCAN, "200#0000000000000000")),
        # 5000 foreign frames at full speed: more than the daemon's socket queue holds
        (0.5, lambda: _run("cangen", VCAN, "-I", "7E0", "-L", "8", "-g", "0", "-i", "-n", "5000")),
    ]
    dump = tmp_path / "candump.log"
    with candump(dump):
        o = process_run(cfg, _road(tmp_path, 2.0), tmp_path, actions=actions)
    text = summary_of(o)
    fs = first_failsafe(o)
    assert 0.3 <= fs["t"] < 0.45 and "another node sends" in fs["message"], fs
    assert (
        "foreign_sender DAMPER_COMMAND 1" in text and "foreign_sender CONTROLLER_STATUS 1" in text
    )
    assert "(foreign frames 2)" in text, text
    drops = int(re.search(r"lost: (\d+) dropped by the socket queue", text).group(1))  # type: ignore[union-attr]
    assert drops > 0, text
    # the queue drops sensor frames too during the flood: only the received 0x7E0 are bounded
    assert 0 < o.run.rejections["<unknown>:unknown_id"] <= 5000
    assert "final mode ACTIVE" in text, text
    frames = read_candump(dump)
    k = frames.index((CMD_ID, bytes.fromhex(FORGED_COMMAND)))
    assert 4 in [command_mode(db, d) for fid, d in frames[k + 1 :] if fid == CMD_ID][:20]
    health = bus_health(db, frames)
    assert any(h.alarm is BusAlarm.FOREIGN_SENDER and h.foreign_frames >= 1 for h in health)
    assert health[-1].socket_drops == drops and health[-1].foreign_frames == 2
