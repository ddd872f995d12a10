"""systemd/semiactive.service passes ``systemd-analyze verify`` and keeps its hardening score;
systemd/80-can0.network brings can0 up at 1 Mbit/s with bus-off restart."""

from __future__ import annotations

import configparser
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
UNIT = ROOT / "systemd" / "semiactive.service"
NETWORK = ROOT / "systemd" / "80-can0.network"
ANALYZE = shutil.which("systemd-analyze")
needs_analyze = pytest.mark.skipif(
    ANALYZE is None, reason="systemd-analyze not installed (make venv installs systemd)"
)
EXPOSURE_LIMIT = 2.0
"""docs/daemon.md reports the measured exposure (1.4); this catches a hardening regression."""


def read_ini(path: Path) -> configparser.RawConfigParser:
    # systemd files repeat keys (SystemCallFilter=); keep the last, case-sensitive.
    p = configparser.RawConfigParser(strict=False, interpolation=None)
    p.optionxform = str  # type: ignore[assignment,method-assign]
    p.read_string(path.read_text())
    return p


def exec_start_binary() -> str:
    return read_ini(UNIT)["Service"]["ExecStart"].split()[0]


def verify(unit: Path) -> subprocess.CompletedProcess[str]:
    assert ANALYZE is not None
    return subprocess.run(
        [ANALYZE, "verify", "--man=no", str(unit)], capture_output=True, text=True, timeout=60
    )


def _complaints(r: subprocess.CompletedProcess[str]) -> list[str]:
    lines = [ln for ln in (r.stdout + r.stderr).splitlines() if ln.strip()]
    # The CAN device exists only on the vehicle; systemd may note that it cannot see it. Any
    # other complaint is a real problem of the unit.
    return [ln for ln in lines if "sys-subsystem-net-devices-can0.device" not in ln]


@needs_analyze
def test_unit_verifies_with_an_existing_binary(tmp_path: Path) -> None:
    binary = Path(sys.executable).with_name("semiactive")
    if not binary.exists():
        binary = Path(sys.executable)
    copy = tmp_path / "semiactive.service"
    copy.write_text(UNIT.read_text().replace(exec_start_binary(), str(binary)))
    r = verify(copy)
    # Exit status 0, or non-zero only for the can0 device note filtered above.
    assert _complaints(r) == [], r.stdout + r.stderr


@needs_analyze
def test_verify_only_objects_to_the_missing_install_binary() -> None:
    if Path(exec_start_binary()).exists():
        pytest.skip(f"{exec_start_binary()} is installed here")
    r = verify(UNIT)
    assert r.returncode != 0
    [complaint] = _complaints(r)
    assert f"Command {exec_start_binary()} is not executable" in complaint


@needs_analyze
def test_security_exposure_stays_low() -> None:
    assert ANALYZE is not None
    r = subprocess.run(
        [ANALYZE, "security", "--offline=yes", "--no-pager", str(UNIT)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    m = re.search(r"Overall exposure level for \S+: (\d+\.\d+)", r.stdout + r.stderr)
    assert m, r.stdout + r.stderr
    assert float(m[1]) <= EXPOSURE_LIMIT


def test_unit_has_the_service_contract() -> None:
    ini = read_ini(UNIT)
    unit, svc = ini["Unit"], ini["Service"]
    assert svc["Type"] == "notify"
    assert svc["Restart"] == "on-failure"
    assert svc["WatchdogSec"]
    assert svc["ExecReload"].endswith("kill -HUP $MAINPID")
    assert svc["ExecStart"].split()[1:] == ["run", "--config", "/etc/semiactive/vehicle.yaml"]
    assert svc["CPUSchedulingPolicy"] == "fifo"
    assert 1 <= int(svc["CPUSchedulingPriority"]) <= int(svc["LimitRTPRIO"]) < 90
    assert svc["LimitMEMLOCK"] == "infinity"
    assert "RestrictRealtime" not in svc  # it would forbid SCHED_FIFO
    assert svc["RestrictAddressFamilies"].split() == ["AF_CAN", "AF_NETLINK", "AF_UNIX"]
    for key in ("NoNewPrivileges", "ProtectHome", "PrivateTmp", "DynamicUser"):
        assert svc[key] == "yes", key
    assert svc["ProtectSystem"] == "strict"
    assert svc["LogsDirectory"] == svc["StateDirectory"] == "semiactive"
    device = "sys-subsystem-net-devices-can0.device"
    assert unit["BindsTo"] == device and device in unit["After"].split()
    # enabled, it is wanted by the device too: started again when can0 comes back
    wanted_by = [
        ln.split("=", 1)[1].strip()
        for ln in UNIT.read_text().splitlines()
        if ln.startswith("WantedBy=")
    ]
    assert wanted_by == ["multi-user.target", device]


def test_network_file_brings_can0_up_at_1_mbit_with_busoff_restart() -> None:
    ini = read_ini(NETWORK)
    assert ini["Match"]["Name"] == "can0"
    assert ini["CAN"]["BitRate"] in ("1M", "1000000")
    assert ini["CAN"]["RestartSec"].strip()


LOAD_CREDENTIAL = re.compile(r"^#LoadCredential=([^:]+):(\S+)$", re.M)


def test_unit_shows_the_secoc_key_credential_the_config_expects() -> None:
    from semiactive.config import SecurityConfig

    m = LOAD_CREDENTIAL.search(UNIT.read_text())
    assert m is not None, "the commented LoadCredential= example is gone"
    assert m.group(1) == SecurityConfig().key_credential
    assert m.group(2).startswith("/etc/semiactive/")


@needs_analyze
def test_unit_with_the_key_credential_enabled_verifies(tmp_path: Path) -> None:
    binary = Path(sys.executable)
    text = UNIT.read_text().replace(exec_start_binary(), str(binary))
    copy = tmp_path / "semiactive.service"
    copy.write_text(text.replace("#LoadCredential=", "LoadCredential=", 1))
    assert "\nLoadCredential=semiactive-secoc-key:" in copy.read_text()
    assert _complaints(verify(copy)) == []
