"""SecOC freshness kept across daemon restarts (docs/security.md, "Restarts").

A receiver accepts only a freshness above the last one it accepted, reconstructed from the
16 bits on the bus, so after a restart of the daemon

* its **authenticators** (DAMPER_COMMAND) must go on above every value the previous run sent,
  within 2**16 of it, or the running amplifier refuses them; and
* its **verifiers** (IMU) must start near the running sender's value, within 2**16 below it,
  or they cannot reconstruct it.

The state file (JSON: per message the next run's start for each sent message, the last
accepted value for each received one) gives both, written like AUTOSAR's freshness value
manager reserves counter ranges in NVM: at start the daemon takes the recorded value and
records it plus :data:`RESERVE`; when a sender has used half of its reserve the next one is
recorded (off the loop, in a thread); received values are recorded every
:data:`RX_RECORD_S`; a clean stop records the exact values. After a crash a sender restarts at
most :data:`RESERVE` above its last PDU, and a receiver at most ``RX_RECORD_S`` worth of PDUs
below the sender, so a restart within ``(2**16 - RESERVE) / rate`` (55 s at 1 kHz) keeps every
node in step. A lost or unreadable file only costs availability (the peers refuse the PDUs as
``freshness``/``mac`` until they are restarted too), never authenticity: receivers never
accept a value they accepted before, whatever the file says.

Where: ``security.freshness_file`` (relative to the config), else
``$STATE_DIRECTORY/secoc-freshness.json`` (systemd ``StateDirectory=``), else nowhere.
"""

from __future__ import annotations

import json
import os
import stat
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from semiactive.atomic import OutputError, write_text_atomic
from semiactive.config import Config
from semiactive.errors import UserError
from semiactive.fileio import file_kind, read_regular_text
from semiactive.firmware_interface.secoc import Authenticator, Verifier

RESERVE = 10_000
"""PDUs a sender may send beyond the value recorded for it (10 s at 1 kHz)."""
RX_RECORD_S = 10.0
"""Interval of recording the received freshness values [s]."""
STATE_ENV = "STATE_DIRECTORY"
STATE_NAME = "secoc-freshness.json"
_LIMIT = 1 << 64
MAX_STATE_BYTES = 64 * 1024
"""Largest state file read [bytes]: a few counters take ~100 bytes; /dev/zero would take all
the memory there is (issue 25 item 3)."""


class FreshnessFileError(UserError):
    """The freshness state file is not a file the daemon can keep its state in."""


@dataclass
class FreshnessState:
    """Per secured message name: ``tx`` the next run's start, ``rx`` the last accepted value."""

    tx: dict[str, int] = field(default_factory=dict)
    rx: dict[str, int] = field(default_factory=dict)

    def to_json(self) -> str:
        return json.dumps({"version": 1, "tx": self.tx, "rx": self.rx}, indent=1) + "\n"


def state_path(cfg: Config) -> Path | None:
    """The state file ``cfg`` names (None: freshness is not kept across restarts)."""
    if cfg.security.freshness_file:
        return cfg.resolve_path(cfg.security.freshness_file)
    directory = os.environ.get(STATE_ENV)
    if directory:
        return Path(directory.split(":")[0]) / STATE_NAME
    return None


def load_state(path: Path) -> tuple[FreshnessState, str]:
    """The recorded state and a warning ("" if none). A missing file is a first start; a
    damaged or unreadable one is reported and treated as empty (the daemon still starts).

    A FIFO, a device or a directory at ``path`` is :class:`FreshnessFileError` (exit 2 at
    start and in ``run --check``): the state could never be recorded there, and reading it
    would block (a FIFO) or never end (``/dev/zero``). The read is non-blocking and bounded
    (:func:`semiactive.fileio.read_regular_text`)."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return FreshnessState(), ""
    except OSError as exc:
        return FreshnessState(), f"{path}: cannot read the SecOC freshness state: {exc.strerror}"
    if not stat.S_ISREG(st.st_mode):
        raise FreshnessFileError(
            f"security.freshness_file {path}: is {file_kind(st.st_mode)}, expected a regular "
            f"file (the state is recorded by replacing it)"
        )
    try:
        text = read_regular_text(
            path, "a SecOC freshness state", UserError, max_bytes=MAX_STATE_BYTES
        )
    except UserError as exc:
        return FreshnessState(), f"cannot read the SecOC freshness state: {exc}"
    try:
        data: Any = json.loads(text)
        state = FreshnessState(_counters(data["tx"]), _counters(data["rx"]))
    except (ValueError, KeyError, TypeError, RecursionError) as exc:
        return FreshnessState(), f"{path}: damaged SecOC freshness state ignored: {exc}"
    return state, ""


def _counters(obj: Any) -> dict[str, int]:
    if not isinstance(obj, dict):
        raise TypeError("expected an object of counters")
    out: dict[str, int] = {}
    for name, value in obj.items():
        if not isinstance(name, str) or type(value) is not int or not 0 <= value < _LIMIT:
            raise ValueError(f"{name!r}: not a 64-bit counter: {value!r}")
        out[name] = value
    return out


def save_state(path: Path, state: FreshnessState) -> None:
    """Write the state atomically (OutputError naming the file on failure)."""
    write_text_atomic(path, state.to_json())


class FreshnessKeeper:
    """The daemon's authenticators and verifiers, set from a recorded state, and what to
    record next (pure bookkeeping: the daemon writes, off the loop)."""

    def __init__(
        self,
        authenticators: dict[str, Authenticator],
        verifiers: dict[str, Verifier],
        state: FreshnessState,
    ) -> None:
        self.authenticators = authenticators
        self.verifiers = verifiers
        for name, a in authenticators.items():
            a.freshness = min(state.tx.get(name, 0), _LIMIT - 1 - RESERVE)
        for name, v in verifiers.items():
            v.freshness = state.rx.get(name, 0)
        self.reserved: dict[str, int] = {}
        self._rx_recorded_at: float | None = None
        self._rx_recorded: dict[str, int] = {}

    def due(self, now: float) -> bool:
        """Whether a sender used half its reserve, or the received values are due."""
        for name, a in self.authenticators.items():
            if a.freshness + RESERVE // 2 >= self.reserved.get(name, -1):
                return True
        if self._rx_recorded_at is None or now - self._rx_recorded_at >= RX_RECORD_S:
            return {n: v.freshness for n, v in self.verifiers.items()} != self._rx_recorded
        return False

    def reserve(self, now: float) -> FreshnessState:
        """The state to record now: each sender's current value plus a fresh reserve (taken
        from here on), each receiver's last accepted value."""
        self.reserved = {n: a.freshness + RESERVE for n, a in self.authenticators.items()}
        self._rx_recorded = {n: v.freshness for n, v in self.verifiers.items()}
        self._rx_recorded_at = now
        return FreshnessState(dict(self.reserved), dict(self._rx_recorded))

    def final(self) -> FreshnessState:
        """The state at a clean stop: the exact values (nothing was sent beyond them)."""
        return FreshnessState(
            {n: a.freshness for n, a in self.authenticators.items()},
            {n: v.freshness for n, v in self.verifiers.items()},
        )


__all__ = [
    "RESERVE",
    "RX_RECORD_S",
    "FreshnessFileError",
    "FreshnessKeeper",
    "FreshnessState",
    "OutputError",
    "load_state",
    "save_state",
    "state_path",
]
