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
    """A key file: 16 raw bytes or 32 hex digits, mode without group/other bits."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC | os.O_NOCTTY)
    except FileNotFoundError:
        raise SecOCKeyError(f"{path}: SecOC key file not found") from None
    except OSError as exc:
        raise SecOCKeyError(f"{path}: cannot read the SecOC key file: {exc.strerror}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise SecOCKeyError(f"{path}: SecOC key must be a regular file")
        mode = stat.S_IMODE(st.st_mode)
        if mode & 0o077:
            raise SecOCKeyError(
                f"{path}: SecOC key file is accessible to group/others (mode {mode:04o}): "
                f"chmod 600 it (or 400)"
            )
        data = os.read(fd, _MAX_FILE_BYTES + 1)
    finally:
        os.close(fd)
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
