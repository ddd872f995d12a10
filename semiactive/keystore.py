"""The SecOC key: read from a key file or a systemd credential, never from the config.

Where (``security:`` of the config, docs/security.md):

* ``key_file: PATH`` (relative to the config file), else
* ``$CREDENTIALS_DIRECTORY/<key_credential>``: systemd's ``LoadCredential=NAME:PATH`` copies
  the key there for the service only (mode 0400, on a non-swappable file system, gone when the
  service stops).

The file holds the 128-bit AES key as 16 raw bytes or as 32 hex digits (whitespace around them
allowed). A file that others than its owner may read or write (any group/other permission bit)
is refused, like ssh refuses a private key; so is the all-zero key (a placeholder, not a key).
Errors name the file and the rule, never its contents.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from semiactive.config import Config
from semiactive.errors import UserError
from semiactive.fileio import read_regular_bytes
from semiactive.firmware_interface.secoc import KEY_BYTES, SecOCKey

CREDENTIALS_ENV = "CREDENTIALS_DIRECTORY"
_MAX_FILE_BYTES = 256
"""Longer is not a key file (and is not read further)."""


class SecOCKeyError(UserError):
    """The SecOC key cannot be had; ``str()`` names the file and the problem."""


def key_path(cfg: Config) -> Path:
    """The key file ``cfg.security`` names (the credential path under systemd)."""
    sec = cfg.security
    if sec.key_file:
        return cfg.resolve_path(sec.key_file)
    directory = os.environ.get(CREDENTIALS_ENV)
    if not directory:
        raise SecOCKeyError(
            f"security: no SecOC key: set security.key_file, or run under systemd with "
            f"LoadCredential={sec.key_credential}:/etc/semiactive/secoc.key "
            f"(${CREDENTIALS_ENV} is not set)"
        )
    return Path(directory) / sec.key_credential


def load_key(cfg: Config) -> SecOCKey:
    """The key of ``cfg.security`` (see the module docstring); SecOCKeyError on any problem."""
    return read_key_file(key_path(cfg))


def read_key_file(path: Path) -> SecOCKey:
    """A key file: 16 raw bytes or 32 hex digits, mode without group/other bits.

    Read through :func:`semiactive.fileio.read_regular_bytes` (issue 25 item 3: a FIFO as the
    key file hung ``run --check`` in ``open()``): the open never blocks, a FIFO or a device is
    refused on its ``fstat`` and nothing beyond :data:`_MAX_FILE_BYTES` is read."""

    def owner_only(st: os.stat_result) -> None:
        mode = stat.S_IMODE(st.st_mode)
        if mode & 0o077:
            raise SecOCKeyError(
                f"{path}: SecOC key file is accessible to group/others (mode {mode:04o}): "
                f"chmod 600 it (or 400)"
            )

    data = read_regular_bytes(
        path,
        "a SecOC key file",
        SecOCKeyError,
        max_bytes=_MAX_FILE_BYTES,
        check=owner_only,
        not_found="SecOC key file not found",
    )
    return SecOCKey(_parse(data, path), str(path))


def _parse(data: bytes, path: Path) -> bytes:
    if len(data) == KEY_BYTES:
        key = data
    else:
        text = data.strip()
        try:
            key = bytes.fromhex(text.decode("ascii")) if len(text) == 2 * KEY_BYTES else b""
        except (UnicodeDecodeError, ValueError):
            key = b""
        if len(key) != KEY_BYTES:
            raise SecOCKeyError(
                f"{path}: not an AES-128 key: expected {KEY_BYTES} raw bytes or "
                f"{2 * KEY_BYTES} hex digits ({len(data)} bytes read)"
            )
    if not any(key):
        raise SecOCKeyError(f"{path}: the all-zero SecOC key is a placeholder, not a key")
    return key
