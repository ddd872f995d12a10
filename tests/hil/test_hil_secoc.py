"""HIL, SecOC (issue 14.14, docs/security.md): the IMU and the damper commands authenticated
end to end, and the issue's spoofer against them.

Tier virtual: daemon and vehicle node in this process on python-can's virtual bus (which
carries CAN FD), lockstep, the thesis bump. A man in the middle on the node's side of the bus
adds forged and replayed frames before the node's own, or swallows the node's IMU frames; the
attacker has everything but the key. Tier vcan (marker ``vcan``): ``semiactive run`` and
``semiactive sim node`` as two processes on vcan0 with CAN FD (MTU 72), the key from a file.
"""

from __future__ import annotations

import shutil
import subprocess
from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import can
import pytest
from hilkit import ROOT, Outcome, process_run, virtual_run

from semiactive.config import Config, SecurityConfig
from semiactive.firmware_interface.codec import Database, FrameEncoder, database_for
from semiactive.firmware_interface.frames import ControllerMode, DamperCommand, ImuSample
from semiactive.hil_sim.scenario import Scenario, load_scenario

KEY_HEX = "9f1c2b7a4e3d5c6b8a7f6e5d4c3b2a19"
COMPARED = ("accel_rms", "accel_wk_rms", "tire_force_rms", "travel_rms")
FORGED_HEAVE = 49.0  # m/s^2, the forged heave acceleration
WINDOW = (0.5, 1.0)  # s, simulated: when the attacker acts


class ManInTheMiddle:
    """The node's bus with an attacker next to it (no key): what it adds goes on the bus just
    before the node's own frame, so the daemon sees it first."""

    def __init__(self, bus: can.BusABC, db: Database, *, mode: str) -> None:
        self.bus = bus
        self.db = db
        self.mode = mode
        self.imu_secured = db.secured["IMU"]
        self.cmd_secured = db.secured["DAMPER_COMMAND"]
        self.imu_spec = db.spec_by_name("IMU").compiled
        self.cmd_spec = db.spec_by_name("DAMPER_COMMAND").compiled
        self.channel_info = bus.channel_info
        self.sent: Counter[str] = Counter()
        self.recorded: can.Message | None = None
        self._now = 0.0
        self._pending: list[can.Message] = []

    def _active(self) -> bool:
        return WINDOW[0] <= self._now < WINDOW[1]

    def _forged_imu(self, real: can.Message) -> can.Message:
        """A classic IMU frame with a correct CRC and the counter the real frame carries."""
        counter = self.imu_spec.check(bytes(real.data)[: self.imu_secured.authentic_length])
        enc = FrameEncoder(self.db, first_counter=counter)
        return enc.encode(ImuSample(FORGED_HEAVE, 0.0, 0.0), timestamp=real.timestamp)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if msg.arbitration_id == self.imu_secured.frame_id:
            self._now = msg.timestamp
            if self.recorded is None:
                self.recorded = msg
            if self._active():
                for forged in self._attack(msg):
                    self.bus.send(forged)
                if self.mode == "takeover":
                    self.sent["swallowed"] += 1
                    return  # the real IMU never reaches the daemon
        self.bus.send(msg, timeout)

    def _attack(self, real: can.Message) -> Iterator[can.Message]:
        if self.mode in ("spoof", "takeover"):
            self.sent["classic"] += 1
            yield self._forged_imu(real)
            # the FD variant with the real truncated freshness and a guessed MAC
            data = bytearray(real.data)
            data[3] ^= 0x55
            self.sent["fd"] += 1
            yield can.Message(
                timestamp=real.timestamp,
                arbitration_id=real.arbitration_id,
                is_extended_id=False,
                is_fd=True,
                data=bytes(data),
                check=False,
            )
        if self.mode == "spoof" and self.recorded is not None:
            self.sent["replay"] += 1
            yield self.recorded

    def recv(self, timeout: float | None = None) -> can.Message | None:
        if self._pending:
            return self._pending.pop()
        msg = self.bus.recv(timeout)
        if (
            self.mode == "commands"
            and msg is not None
            and msg.arbitration_id == self.cmd_secured.frame_id
            and self._active()
        ):
            self._pending.append(msg)  # the real command comes right after the forged one
            self.sent["command"] += 1
            return self._forged_command(msg)
        return msg

    def _forged_command(self, real: can.Message) -> can.Message:
        """Full duty on every corner, echoing the SYNC the real command answers."""
        authentic = bytes(real.data)[: self.cmd_secured.authentic_length]
        counter = self.cmd_spec.check(authentic)
        echo = self.db.dbc.get_message_by_name("DAMPER_COMMAND").decode(authentic)
        sync = int(echo["CMD_SyncEcho"]) if echo["CMD_SyncEchoValid"] else None
        cmd = DamperCommand((1.0, 1.0, 1.0, 1.0), True, ControllerMode.ACTIVE, sync)
        return FrameEncoder(self.db, first_counter=counter).encode(cmd, real.timestamp)

    def shutdown(self) -> None:
        self.bus.shutdown()


@pytest.fixture(scope="module")
def key_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("key") / "secoc.key"
    p.write_text(KEY_HEX + "\n")
    p.chmod(0o600)
    return p


@pytest.fixture(scope="module")
def secured_cfg(cfg: Config, key_file: Path) -> Config:
    sec = SecurityConfig(authenticate=["IMU", "DAMPER_COMMAND"], key_file=str(key_file))
    return cfg.model_copy(update={"bus": cfg.bus.model_copy(update={"fd": True}), "security": sec})


@pytest.fixture(scope="module")
def bump() -> Scenario:
    return load_scenario("bump")


@pytest.fixture(scope="module")
def plain_run(cfg: Config, bump: Scenario, tmp_path_factory: pytest.TempPathFactory) -> Outcome:
    return virtual_run(cfg, bump, tmp_path_factory.mktemp("plain"), "adaptive")


@pytest.fixture(scope="module")
def secured_run(
    secured_cfg: Config, bump: Scenario, tmp_path_factory: pytest.TempPathFactory
) -> Outcome:
    return virtual_run(secured_cfg, bump, tmp_path_factory.mktemp("secured"), "adaptive")


def _attacked(
    cfg: Config, scenario: Scenario, out: Path, mode: str
) -> tuple[Outcome, ManInTheMiddle]:
    holder: dict[str, ManInTheMiddle] = {}

    def wrap(bus: can.BusABC) -> Any:
        holder["m"] = ManInTheMiddle(bus, database_for(cfg), mode=mode)
        return holder["m"]

    return virtual_run(cfg, scenario, out, "adaptive", node_bus=wrap), holder["m"]


def _lost_after(cfg: Config) -> float:
    """Longest time [s] from the first refused IMU frame to FAILSAFE: the daemon's signal
    timeout (docs/daemon.md, Degradation) plus a period."""
    return (cfg.safety.timeout_periods + 2) * 1e-3


def _recovered_after(cfg: Config) -> float:
    """Longest time [s] from the end of the attack to ACTIVE: valid_after verified frames,
    then recover_cycles valid cycles, plus a period."""
    return (cfg.safety.valid_after + cfg.safety.recover_cycles + 1) * 1e-3


def _used_forged_heave(o: Outcome) -> bool:
    heaves = [c["heave_accel"] for c in o.data.cycles if c["heave_accel"] is not None]
    assert len(heaves) > len(o.data.cycles) // 2
    return any(abs(h - FORGED_HEAVE) < 1.0 for h in heaves)


def _metrics(o: Outcome) -> dict[str, float]:
    m = o.result().metrics()
    return {k: float(getattr(m, k)) for k in COMPARED}


def test_authenticated_run_rides_exactly_like_the_unauthenticated_one(
    plain_run: Outcome, secured_run: Outcome
) -> None:
    node = secured_run.run.node
    assert node["reply_timeouts"] == 0
    assert node["commands_accepted"] == node["periods"] and not node["commands_rejected"]
    assert secured_run.run.rejections == {}
    assert _metrics(secured_run) == pytest.approx(_metrics(plain_run), rel=1e-12)
    # the daemon received the IMU as its secured CAN FD variant only
    db = database_for(secured_run.cfg)
    rx = Counter((fid, len(data)) for _, fid, data, _, _ in secured_run.data.rx_frames)
    imu = db.secured["IMU"]
    assert node["periods"] <= rx[(imu.frame_id, imu.length)] <= node["frames_sent"]["IMU"]
    assert not any(fid == imu.authentic_id for fid, _ in rx)


def test_secured_log_and_summary_never_hold_the_key(secured_run: Outcome) -> None:
    key = bytes.fromhex(KEY_HEX)
    for f in secured_run.run.log_files:
        blob = Path(f).read_bytes()
        assert key not in blob and KEY_HEX.encode() not in blob
    assert KEY_HEX not in repr(secured_run.run)


def test_spoofer_and_replays_are_rejected_and_the_daemon_fails_safe(
    secured_cfg: Config, bump: Scenario, tmp_path_factory: pytest.TempPathFactory
) -> None:
    """The issue's spoofer (a classic IMU frame with a correct CRC and the next counter before
    each real one), a forged FD frame and a replayed secured frame, for 0.5 s."""
    o, mitm = _attacked(secured_cfg, bump, tmp_path_factory.mktemp("spoof"), "spoof")
    assert mitm.sent["classic"] == mitm.sent["fd"] == mitm.sent["replay"] == 500
    # every forged frame is a MAC reject, every replay a freshness reject, nothing else
    assert o.run.rejections == {"IMU:mac": 1000, "IMU:freshness": 500}
    assert not _used_forged_heave(o)
    changes = o.mode_changes()
    assert [t["new"] for t in changes] == ["FAILSAFE", "ACTIVE"]
    assert WINDOW[0] <= changes[0]["t"] <= WINDOW[0] + _lost_after(secured_cfg)
    assert "IMU" in changes[0]["reason"] and "mac" in changes[0]["reason"]
    assert WINDOW[1] <= changes[1]["t"] <= WINDOW[1] + _recovered_after(secured_cfg)


def test_spoofer_without_the_real_imu_puts_the_daemon_in_failsafe(
    secured_cfg: Config, bump: Scenario, tmp_path_factory: pytest.TempPathFactory
) -> None:
    o, mitm = _attacked(secured_cfg, bump, tmp_path_factory.mktemp("takeover"), "takeover")
    assert mitm.sent["swallowed"] == 500
    assert o.run.rejections == {"IMU:mac": 1000}
    assert not _used_forged_heave(o)
    changes = o.mode_changes()
    assert changes and changes[0]["new"] == "FAILSAFE"
    assert WINDOW[0] <= changes[0]["t"] <= WINDOW[0] + _lost_after(secured_cfg)
    assert "IMU" in changes[0]["reason"] and "mac" in changes[0]["reason"]
    assert changes[-1]["new"] == "ACTIVE"
    assert WINDOW[1] <= changes[-1]["t"] <= WINDOW[1] + _recovered_after(secured_cfg)


def test_forged_commands_are_refused_by_the_amplifier_which_reports_it(
    secured_cfg: Config, bump: Scenario, tmp_path_factory: pytest.TempPathFactory
) -> None:
    o, mitm = _attacked(secured_cfg, bump, tmp_path_factory.mktemp("commands"), "commands")
    node = o.run.node
    assert mitm.sent["command"] == 500
    assert node["commands_rejected"] == {"mac": 500}
    assert node["commands_accepted"] == node["periods"]  # every real command still applied
    assert node["reply_timeouts"] == 0  # a forged echo never answered a SYNC
    # AMP_FaultCmdInvalid on the bus: the daemon's policy for any amplifier fault is FAILSAFE
    changes = o.mode_changes()
    assert changes and changes[0]["new"] == "FAILSAFE"
    assert "command_invalid" in changes[0]["reason"]
    assert WINDOW[0] <= changes[0]["t"] <= WINDOW[0] + 0.05


def test_node_refuses_to_start_without_the_key(secured_cfg: Config, bump: Scenario) -> None:
    from semiactive.errors import UserError
    from semiactive.hil_sim.node import VehicleNodeCore

    with pytest.raises(UserError, match="needs the SecOC key"):
        VehicleNodeCore(secured_cfg, bump)


# ---- tier vcan: two processes on SocketCAN with CAN FD ----------------------------------------


@pytest.fixture(scope="module")
def vcan0_fd(vcan0: str) -> str:
    """vcan0 with the CAN FD MTU (72); vcan takes a new MTU only while down."""
    mtu = Path(f"/sys/class/net/{vcan0}/mtu")
    if mtu.read_text().strip() != "72":
        ip = shutil.which("ip")
        assert ip is not None, "no 'ip' tool to set the CAN FD MTU"
        for args in (["down"], ["mtu", "72"], ["up"]):
            done = subprocess.run(
                [ip, "link", "set", "dev", vcan0, *args],
                capture_output=True,
                text=True,
                timeout=10,
                check=False,
            )
            assert done.returncode == 0, f"ip link set {vcan0} {' '.join(args)}: {done.stderr}"
    assert mtu.read_text().strip() == "72"
    return vcan0


@pytest.mark.vcan
@pytest.mark.timeout(1500)
def test_two_processes_on_vcan_fd_authenticated(
    vcan0_fd: str, secured_cfg: Config, tmp_path_factory: pytest.TempPathFactory
) -> None:
    out = tmp_path_factory.mktemp("vcan-secoc")
    o = process_run(secured_cfg, ROOT / "scenarios" / "bump.yaml", out, "adaptive", duration=1.0)
    node = o.run.node
    assert o.run.bus == f"socketcan:{vcan0_fd}"
    assert node["reply_timeouts"] == 0 and not node["commands_rejected"]
    assert node["commands_accepted"] == node["periods"]
    assert "final mode ACTIVE" in o.run.daemon["stderr_summary"][0]
    db = database_for(secured_cfg)
    imu = db.secured["IMU"]
    rx = Counter((fid, len(data)) for _, fid, data, _, _ in o.data.rx_frames)
    assert rx[(imu.frame_id, imu.length)] >= node["periods"]
    assert not any(fid == imu.authentic_id for fid, _ in rx)
    assert not any(k.endswith((":mac", ":freshness")) for k in o.run.rejections)


# ---- restarts: freshness kept across a daemon restart (daemon/freshness.py) -------------------


def _killed_and_restarted(cfg: Config, out: Path) -> Outcome:
    from hilkit import fault_scenario

    scenario = fault_scenario("silence").model_copy(update={"faults": [], "name": "kill"})
    return virtual_run(
        cfg, scenario, out, kill_daemon_at=0.3, restart_daemon_after=0.2, reply_timeout=0.05
    )


def test_restarted_daemon_goes_on_above_the_recorded_freshness(
    secured_cfg: Config, tmp_path: Path
) -> None:
    state = tmp_path / "secoc-freshness.json"
    sec = secured_cfg.security.model_copy(update={"freshness_file": str(state)})
    o = _killed_and_restarted(secured_cfg.model_copy(update={"security": sec}), tmp_path)
    node = o.run.node
    assert node["commands_rejected"] == {}  # the amplifier took the new daemon's first command
    (_, end) = node["fallback_intervals"][0]
    assert 0.5 - 1e-9 <= end < 0.6  # as without SecOC (test_hil_virtual.py)
    assert o.modes()[-1] == "ACTIVE" and len(o.run.log_files) == 2
    assert state.exists()


def test_without_recorded_freshness_the_amplifier_refuses_the_restarted_daemon_for_a_while(
    secured_cfg: Config, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The documented limit: the new daemon starts at freshness 1, below what the amplifier
    accepted last, so its commands are refused until its counter passes the old one."""
    monkeypatch.delenv("STATE_DIRECTORY", raising=False)
    o = _killed_and_restarted(secured_cfg, tmp_path)
    node = o.run.node
    refused = node["commands_rejected"].get("freshness", 0)
    assert refused >= 250  # ~ the commands the first daemon sent before 0.3 s
    (_, end) = node["fallback_intervals"][0]
    assert end is None or end > 0.6
