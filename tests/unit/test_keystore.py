"""The SecOC key (semiactive.keystore) and the ``security:`` config section (docs/security.md).

The key comes from a file or ``$CREDENTIALS_DIRECTORY`` (systemd ``LoadCredential=``), never
from the config; a file others may read, a malformed or an all-zero key is a one-line error
that never shows the file's contents; ``semiactive run --check`` names where the key came from
but not the key.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import pytest
import yaml
from test_calibration_simlog import run_cli

from semiactive.config import ConfigError, builtin_config_path, load_yaml, parse_config
from semiactive.daemon.daemon import load_all
from semiactive.errors import UserError
from semiactive.keystore import CREDENTIALS_ENV, SecOCKeyError, load_key, read_key_file

KEY_HEX = "5ec0c0ffee5ec0c0ffee5ec0c0ffee01"
KEY = bytes.fromhex(KEY_HEX)


def _key_file(tmp_path: Path, data: bytes, mode: int = 0o600, name: str = "k.key") -> Path:
    p = tmp_path / name
    p.write_bytes(data)
    p.chmod(mode)
    return p


def _config(tmp_path: Path, security: dict[str, Any], fd: bool = True) -> Path:
    data = load_yaml(builtin_config_path())
    data["bus"] = {**data["bus"], "fd": fd}
    data["security"] = security
    data["dbc"] = "builtin:semiactive"
    data["vehicle"]["damper_map"] = "builtin:default"
    p = tmp_path / "cfg.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


@pytest.mark.parametrize("content", [KEY, KEY_HEX.encode(), KEY_HEX.upper().encode() + b"\n"])
def test_raw_and_hex_key_files(tmp_path: Path, content: bytes) -> None:
    key = read_key_file(_key_file(tmp_path, content))
    assert key.material == KEY


@pytest.mark.parametrize("mode", [0o644, 0o640, 0o604, 0o660, 0o602])
def test_key_file_accessible_to_others_is_refused(tmp_path: Path, mode: int) -> None:
    p = _key_file(tmp_path, KEY_HEX.encode(), mode)
    with pytest.raises(SecOCKeyError) as exc:
        read_key_file(p)
    text = str(exc.value)
    assert f"mode {mode:04o}" in text and "chmod 600" in text and str(p) in text
    assert KEY_HEX not in text and "\n" not in text
    assert p.read_bytes() == KEY_HEX.encode()  # nothing touched


@pytest.mark.parametrize("mode", [0o600, 0o400])
def test_owner_only_modes_are_accepted(tmp_path: Path, mode: int) -> None:
    assert read_key_file(_key_file(tmp_path, KEY, mode)).material == KEY


@pytest.mark.parametrize(
    ("content", "error"),
    [
        (b"", "not an AES-128 key"),
        (KEY[:15], "not an AES-128 key"),
        (KEY + b"\x00", "not an AES-128 key"),
        (b"zz" * 16, "not an AES-128 key"),
        (KEY_HEX.encode()[:-1], "not an AES-128 key"),
        (bytes(16), "all-zero"),
        (b"0" * 32, "all-zero"),
        (b"\xff" * 4000, "larger than the 256 bytes limit for a SecOC key file"),
    ],
)
def test_malformed_keys_are_one_line_errors_without_contents(
    tmp_path: Path, content: bytes, error: str
) -> None:
    p = _key_file(tmp_path, content)
    with pytest.raises(SecOCKeyError) as exc:
        read_key_file(p)
    text = str(exc.value)
    assert error in text and str(p) in text and "\n" not in text
    assert "zzzz" not in text


def test_missing_file_and_directory(tmp_path: Path) -> None:
    with pytest.raises(SecOCKeyError, match="key file not found"):
        read_key_file(tmp_path / "nope")
    d = tmp_path / "dir"
    d.mkdir(mode=0o700)
    with pytest.raises(SecOCKeyError, match="regular file"):
        read_key_file(d)


def test_key_from_systemd_credentials_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    creds = tmp_path / "creds"
    creds.mkdir()
    _key_file(creds, KEY, 0o400, name="semiactive-secoc-key")
    cfg = parse_config(load_yaml(_config(tmp_path, {"authenticate": ["IMU"]})), "c.yaml")
    monkeypatch.setenv(CREDENTIALS_ENV, str(creds))
    key = load_key(cfg)
    assert key.material == KEY and key.source == str(creds / "semiactive-secoc-key")
    monkeypatch.delenv(CREDENTIALS_ENV)
    with pytest.raises(SecOCKeyError, match="LoadCredential=semiactive-secoc-key:"):
        load_key(cfg)


def test_key_file_is_relative_to_the_config(tmp_path: Path) -> None:
    _key_file(tmp_path, KEY)
    from semiactive.config import load_config

    cfg = load_config(_config(tmp_path, {"authenticate": ["IMU"], "key_file": "k.key"}))
    assert load_key(cfg).source == str(tmp_path / "k.key")


def test_security_config_errors(tmp_path: Path) -> None:
    cases = [
        ({"authenticate": ["IMU"]}, False, "security.authenticate needs bus.fd: true"),
        ({"authenticate": ["IMU", "IMU"]}, True, "message named twice: IMU"),
        ({"key_credential": "a/b"}, True, "must be a credential name"),
        ({"acceptance_window": 0}, True, "security.acceptance_window"),
        ({"key": KEY_HEX}, True, "security.key: unknown key"),
    ]
    for security, fd, error in cases:
        with pytest.raises(ConfigError) as exc:
            parse_config(load_yaml(_config(tmp_path, security, fd)), "c.yaml")
        assert error in str(exc.value)


def test_load_all_checks_the_names_against_the_dbc(tmp_path: Path) -> None:
    _key_file(tmp_path, KEY)
    from semiactive.config import load_config

    cfg = load_config(_config(tmp_path, {"authenticate": ["TRAVEL"], "key_file": "k.key"}))
    with pytest.raises(UserError, match="TRAVEL has no SecOC variant"):
        load_all(cfg)


def test_run_check_names_the_key_source_never_the_key(tmp_path: Path) -> None:
    _key_file(tmp_path, KEY_HEX.encode())
    security = {"authenticate": ["IMU", "DAMPER_COMMAND"], "key_file": "k.key"}
    cfg = _config(tmp_path, security)
    rc, out, err = run_cli(["run", "--check", "--config", str(cfg)])
    assert rc == 0, err
    assert f"SecOC IMU, DAMPER_COMMAND (key {tmp_path / 'k.key'})" in out
    assert KEY_HEX not in out + err


def test_run_check_refuses_a_readable_key_with_exit_2(tmp_path: Path) -> None:
    p = _key_file(tmp_path, KEY_HEX.encode(), 0o644)
    cfg = _config(tmp_path, {"authenticate": ["IMU"], "key_file": "k.key"})
    rc, out, err = run_cli(["run", "--check", "--config", str(cfg)])
    assert rc == 2 and out == ""
    assert "accessible to group/others (mode 0644)" in err
    assert len(err.strip().splitlines()) == 1 and KEY_HEX not in err
    assert os.stat(p).st_mode & 0o777 == 0o644  # not "fixed" behind the user's back


def test_sim_node_without_the_key_is_a_one_line_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv(CREDENTIALS_ENV, raising=False)
    cfg = _config(tmp_path, {"authenticate": ["IMU", "DAMPER_COMMAND"]})
    rc, out, err = run_cli(
        ["sim", "node", "--scenario", "bump", "--config", str(cfg), "--bus", "socketcan:vcan9"]
    )
    assert rc == 2 and out == ""
    assert "no SecOC key" in err and "LoadCredential=semiactive-secoc-key" in err
    assert len(err.strip().splitlines()) == 1
