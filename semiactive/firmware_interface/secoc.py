"""SecOC-style authentication of CAN FD PDUs: a freshness counter and a truncated AES-CMAC.

The profile follows AUTOSAR SecOC (Secure Onboard Communication) in its common CAN FD form
(docs/security.md has the layout, the key handling and the threat model):

    secured PDU = authentic PDU || truncated freshness value || truncated MAC || zero padding
    MAC         = AES-128-CMAC(key, data id (2 bytes, big-endian) || authentic PDU
                               || full 64-bit freshness value (8 bytes, big-endian))

The sender (:class:`Authenticator`) keeps a 64-bit monotonic freshness counter and sends the
next value with every PDU; only its low ``freshness_bits`` go on the bus (little-endian, like
the DBC's Intel signal), and only the first ``mac_bits`` of the 128-bit CMAC (AUTOSAR truncates
the MAC to its most significant bits, i.e. its first bytes). The receiver (:class:`Verifier`)
keeps the full freshness of the last accepted PDU, reconstructs the full value from the
truncated bits (the smallest value above the last accepted one with those low bits, SWS SecOC
"freshness value construction"), accepts it only when it lies within the acceptance window
above the last accepted value, and compares the MAC in constant time
(:func:`hmac.compare_digest`; cryptography's ``CMAC.verify`` compares full 16-byte tags only).
A PDU that does not verify leaves the receiver's state untouched.

A PDU that fails the MAC for the reconstructed freshness but carries a valid MAC for the value
one truncation period lower -- an authentic PDU the receiver has already passed, i.e. a replay
-- is reported as :attr:`SecOCFailure.FRESHNESS`, every other failure as
:attr:`SecOCFailure.MAC`. The second CMAC is computed only on that failure path.

Pure: no I/O, no clock. The key comes from :mod:`semiactive.keystore` (file or systemd
credential) as a :class:`SecOCKey`, whose ``repr`` never shows the key.
"""

from __future__ import annotations

import hmac
from dataclasses import dataclass
from enum import StrEnum

from cryptography.hazmat.primitives.ciphers import algorithms
from cryptography.hazmat.primitives.cmac import CMAC

FRESHNESS_BITS = 64
"""Length of the full freshness value (the sender's monotonic counter) [bits]."""
KEY_BYTES = 16
"""AES-128."""
CMAC_BYTES = 16
FD_LENGTHS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)
"""Payload lengths a CAN FD frame can have (DLC 0..15)."""
_FV_LIMIT = 1 << FRESHNESS_BITS


class SecOCFailure(StrEnum):
    """Why a secured PDU was not accepted (values are the codec's reject reasons)."""

    MAC = "mac"
    """The MAC does not match (forged or altered PDU, wrong key, non-zero padding)."""
    FRESHNESS = "freshness"
    """Authentic but not fresh (a replay), or outside the acceptance window."""


@dataclass(frozen=True, slots=True)
class SecuredLayout:
    """Where the parts of one secured PDU sit (read from the DBC by the codec).

    ``frame_id``/``name``: the secured CAN FD message; ``authentic_*``: the message it carries
    unchanged in its first ``authentic_length`` bytes; ``data_id``: the 16-bit SecOC data id
    that separates the MACs of different messages under one key; ``length``: the FD payload
    length [bytes].
    """

    name: str
    frame_id: int
    authentic_name: str
    authentic_id: int
    authentic_length: int
    data_id: int
    freshness_bits: int
    mac_bits: int
    length: int

    def __post_init__(self) -> None:
        if not 0 <= self.data_id <= 0xFFFF:
            raise ValueError(f"{self.name}: SecOC data id {self.data_id} is not 16-bit")
        if self.freshness_bits % 8 or not 8 <= self.freshness_bits <= FRESHNESS_BITS:
            raise ValueError(
                f"{self.name}: truncated freshness must be 8..64 bits in whole bytes "
                f"(got {self.freshness_bits})"
            )
        if self.mac_bits % 8 or not 24 <= self.mac_bits <= 8 * CMAC_BYTES:
            raise ValueError(
                f"{self.name}: truncated MAC must be 24..128 bits in whole bytes "
                f"(got {self.mac_bits})"
            )
        if self.length not in FD_LENGTHS:
            raise ValueError(f"{self.name}: {self.length} bytes is not a CAN FD frame length")
        need = self.authentic_length + self.freshness_bytes + self.mac_bytes
        if need > self.length:
            raise ValueError(
                f"{self.name}: {self.authentic_length} + {self.freshness_bytes} + "
                f"{self.mac_bytes} bytes do not fit the {self.length}-byte frame"
            )

    @property
    def freshness_bytes(self) -> int:
        return self.freshness_bits // 8

    @property
    def mac_bytes(self) -> int:
        return self.mac_bits // 8

    @property
    def padding(self) -> int:
        """Zero bytes after the MAC up to the FD frame length."""
        return self.length - self.authentic_length - self.freshness_bytes - self.mac_bytes


class SecOCKey:
    """A 128-bit AES key; its ``repr``/``str`` name the source, never the key."""

    __slots__ = ("_material", "source")

    def __init__(self, material: bytes, source: str) -> None:
        if len(material) != KEY_BYTES:
            raise ValueError(f"{source}: an AES-128 key has {KEY_BYTES} bytes")
        self._material = bytes(material)
        self.source = source

    @property
    def material(self) -> bytes:
        return self._material

    def __repr__(self) -> str:
        return f"SecOCKey(AES-128 from {self.source})"

    __str__ = __repr__


def aes_cmac(key: bytes, data: bytes) -> bytes:
    """The full 16-byte AES-CMAC (RFC 4493, NIST SP 800-38B) of ``data``."""
    c = CMAC(algorithms.AES(key))
    c.update(data)
    return c.finalize()


class _Mac:
    """The truncated CMAC of one layout: a keyed context copied per PDU (no key schedule per
    frame), the data id prefix fixed."""

    __slots__ = ("_base", "_data_id", "_n")

    def __init__(self, layout: SecuredLayout, key: SecOCKey) -> None:
        self._base = CMAC(algorithms.AES(key.material))
        self._data_id = layout.data_id.to_bytes(2, "big")
        self._n = layout.mac_bytes

    def tag(self, payload: bytes, freshness: int) -> bytes:
        c = self._base.copy()
        c.update(self._data_id + payload + freshness.to_bytes(8, "big"))
        return c.finalize()[: self._n]


def reconstruct_freshness(latest: int, truncated: int, bits: int) -> int:
    """The full freshness value meant by the low ``bits`` ``truncated``: the smallest value
    above ``latest`` (the last accepted one) with those low bits. Always in
    ``(latest, latest + 2**bits]``; may exceed the 64-bit range (the caller rejects it)."""
    period = 1 << bits
    candidate = latest - (latest % period) + truncated
    if candidate <= latest:
        candidate += period
    return candidate


class Authenticator:
    """The sending side of one secured message: freshness counter and MAC.

    ``freshness`` is the value of the last PDU sent (0: none yet; the first PDU carries 1).
    """

    __slots__ = ("_mac", "_mask", "_pad", "freshness", "layout")

    def __init__(self, layout: SecuredLayout, key: SecOCKey, *, freshness: int = 0) -> None:
        if not 0 <= freshness < _FV_LIMIT:
            raise ValueError(f"freshness must be 0..2**64-1 (got {freshness})")
        self.layout = layout
        self.freshness = freshness
        self._mac = _Mac(layout, key)
        self._mask = (1 << layout.freshness_bits) - 1
        self._pad = bytes(layout.padding)

    def secure(self, payload: bytes) -> bytes:
        """The secured PDU carrying ``payload`` (the authentic PDU); advances the freshness."""
        lay = self.layout
        if len(payload) != lay.authentic_length:
            raise ValueError(
                f"{lay.name}: authentic PDU has {lay.authentic_length} bytes (got {len(payload)})"
            )
        fv = self.freshness + 1
        if fv >= _FV_LIMIT:
            raise OverflowError(f"{lay.name}: freshness counter exhausted")
        self.freshness = fv
        truncated = (fv & self._mask).to_bytes(lay.freshness_bytes, "little")
        return payload + truncated + self._mac.tag(payload, fv) + self._pad


RESYNC_PDUS = 3
"""Consecutive PDUs of a restarted sender that move a receiver with a resync window down."""


class Verifier:
    """The receiving side of one secured message.

    ``freshness``: the full value of the last accepted PDU (0 at start: the sender's first PDU
    carries 1). ``window``: the largest accepted step above it [PDUs], 1..2**freshness_bits
    (default the whole truncated range: up to 2**bits - 1 PDUs may be lost in a row).

    ``resync_window`` (None: off): the bounded acceptance of a *restarted sender* (issue 25
    item 12). A sender without saved state starts again at freshness 1, below what this
    receiver accepted before, and every PDU was refused until its counter passed the old value.
    With a window of W PDUs, :data:`RESYNC_PDUS` consecutive PDUs (freshness n, n+1, ...)
    whose MAC verifies with a full freshness of at most W -- the first W PDUs of a sender's
    life -- move the receiver down to that value; the ones before the last are refused as
    ``freshness`` meanwhile, and :attr:`resyncs` counts the moves. The cost, why it is off by
    default: a recording of a sender's first W PDUs replayed after a restart is accepted too
    (AUTOSAR's answer, a freshness sync message, needs the sender's side).
    """

    __slots__ = (
        "_auth_end",
        "_bits",
        "_fv_end",
        "_mac",
        "_n",
        "_period",
        "_resync_run",
        "freshness",
        "layout",
        "resync_window",
        "resyncs",
        "window",
    )

    def __init__(
        self,
        layout: SecuredLayout,
        key: SecOCKey,
        *,
        freshness: int = 0,
        window: int | None = None,
        resync_window: int | None = None,
    ) -> None:
        period = 1 << layout.freshness_bits
        if resync_window is not None and not 1 <= resync_window < period:
            raise ValueError(
                f"{layout.name}: resync window must be 1..{period - 1} PDUs (got {resync_window})"
            )
        window = period if window is None else window
        if not 1 <= window <= period:
            raise ValueError(
                f"{layout.name}: acceptance window must be 1..{period} PDUs (got {window})"
            )
        if not 0 <= freshness < _FV_LIMIT:
            raise ValueError(f"freshness must be 0..2**64-1 (got {freshness})")
        self.layout = layout
        self.freshness = freshness
        self.window = window
        self.resync_window = resync_window
        self.resyncs = 0
        self._resync_run: tuple[int, int] = (0, 0)  # (last low freshness seen, run length)
        self._mac = _Mac(layout, key)
        self._bits = layout.freshness_bits
        self._period = period
        self._n = layout.authentic_length
        self._fv_end = self._n + layout.freshness_bytes
        self._auth_end = self._fv_end + layout.mac_bytes

    def verify(self, secured: bytes) -> bytes | SecOCFailure:
        """The authentic PDU of an accepted secured PDU (the freshness advances to its value),
        else why it was refused (the state is unchanged)."""
        if len(secured) != self.layout.length:
            return SecOCFailure.MAC
        n, fv_end, auth_end = self._n, self._fv_end, self._auth_end
        if any(secured[auth_end:]):
            return SecOCFailure.MAC
        payload = secured[:n]
        latest = self.freshness
        truncated = int.from_bytes(secured[n:fv_end], "little")
        fv = reconstruct_freshness(latest, truncated, self._bits)
        if fv - latest > self.window or fv >= _FV_LIMIT:
            return SecOCFailure.FRESHNESS
        tag = secured[fv_end:auth_end]
        if hmac.compare_digest(self._mac.tag(payload, fv), tag):
            self.freshness = fv
            return payload
        older = fv - self._period
        if older > 0 and hmac.compare_digest(self._mac.tag(payload, older), tag):
            # authentic, already passed: a replay, or a restarted sender's first PDUs
            return (
                self._resync(payload, older)
                if self._may_resync(older)
                else (SecOCFailure.FRESHNESS)
            )
        if self._may_resync(truncated) and hmac.compare_digest(
            self._mac.tag(payload, truncated), tag
        ):
            return self._resync(payload, truncated)
        return SecOCFailure.MAC

    def _may_resync(self, low: int) -> bool:
        """Whether an authentic PDU of full freshness ``low`` may be a restarted sender's:
        within its first :attr:`resync_window` PDUs, below what was accepted."""
        limit = self.resync_window
        return limit is not None and 0 < low <= limit < self.freshness

    def _resync(self, payload: bytes, low: int) -> bytes | SecOCFailure:
        """An authentic PDU at ``low`` (see the class docstring): the third in sequence moves
        the freshness down to it."""
        last, run = self._resync_run
        run = run + 1 if low == last + 1 else 1
        self._resync_run = (low, run)
        if run < RESYNC_PDUS:
            return SecOCFailure.FRESHNESS  # authentic, not yet shown to be a restart
        self.freshness = low
        self.resyncs += 1
        self._resync_run = (0, 0)
        return payload
