"""Worst-case bus load of the matrix from its cycle times (``semiactive dbc busload``).

Classic CAN (Davis, Burns, Bril, Lukkien, "Controller Area Network (CAN) schedulability
analysis", Real-Time Systems 35, 2007): a data frame with ``n`` bytes has ``g + 8n`` bits
exposed to bit stuffing (g = 34 for 11-bit IDs: SOF, ID, RTR, IDE, r0, DLC, CRC-15; g = 54 for
29-bit IDs), at worst one stuff bit per 4 of them after the first, plus 13 bits that are never
stuffed (CRC delimiter, ACK slot and delimiter, EOF, 3-bit interframe space):
``bits = g + 8n + 13 + floor((g + 8n - 1) / 4)``, i.e. 135 bits for 8 bytes.

CAN FD (ISO 11898-1:2015, bit-rate switch on), an upper bound: the arbitration phase (17 bits
standard / 36 extended, with one stuff bit per 4) and the 13-bit tail run at the nominal rate;
ESI, DLC and data (dynamically stuffed, one per 4), the 4-bit stuff count and the CRC-17
(payload <= 16 bytes) or CRC-21 with their fixed stuff bits run at the data rate. Payloads are
rounded up to the next FD length (12, 16, 20, 24, 32, 48, 64).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

FD_LENGTHS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)
TAIL_BITS = 13  # CRC delimiter, ACK slot + delimiter, EOF (7), intermission (3)


def classic_frame_bits(payload_bytes: int, extended: bool = False) -> int:
    """Worst-case length in bits of a classic data frame incl. stuffing and interframe space."""
    if not 0 <= payload_bytes <= 8:
        raise ValueError(f"classic CAN carries 0..8 bytes (got {payload_bytes})")
    stuffable = (54 if extended else 34) + 8 * payload_bytes
    return stuffable + TAIL_BITS + (stuffable - 1) // 4


def fd_payload_length(payload_bytes: int) -> int:
    """Smallest CAN FD payload length that holds ``payload_bytes``."""
    for n in FD_LENGTHS:
        if n >= payload_bytes:
            return n
    raise ValueError(f"CAN FD carries at most 64 bytes (got {payload_bytes})")


def fd_frame_time(
    payload_bytes: int, nominal_bitrate: float, data_bitrate: float, extended: bool = False
) -> float:
    """Worst-case duration [s] of a CAN FD frame with bit-rate switch (upper bound, see module)."""
    n = fd_payload_length(payload_bytes)
    arbitration = 36 if extended else 17
    nominal_bits = arbitration + arbitration // 4 + TAIL_BITS
    crc_bits = 17 if n <= 16 else 21
    dynamic = 5 + 8 * n  # ESI, DLC, data
    fixed_stuff = 1 + (4 + crc_bits) // 4
    data_bits = dynamic + dynamic // 4 + 4 + crc_bits + fixed_stuff
    return nominal_bits / nominal_bitrate + data_bits / data_bitrate


@dataclass(frozen=True, slots=True)
class MessageLoad:
    name: str
    frame_id: int
    payload_bytes: int
    cycle_ms: float | None
    rate_hz: float
    frame_bits: float
    """Worst-case frame length in nominal bit times (FD: duration x nominal bitrate)."""
    bits_per_s: float
    load_pct: float
    senders: tuple[str, ...]


@dataclass(frozen=True, slots=True)
class BusLoad:
    bitrate: int
    fd: bool
    data_bitrate: int | None
    messages: tuple[MessageLoad, ...]
    total_pct: float
    """All cyclic frames, HIL-only ones (SYNC) included: the lockstep HIL worst case."""
    vehicle_pct: float
    """Without frames only the HIL node sends: what a vehicle bus carries."""

    def to_json(self) -> dict[str, object]:
        d = asdict(self)
        d["messages"] = [asdict(m) for m in self.messages]
        return d


def bus_load(
    messages: list[tuple[str, int, int, float | None, tuple[str, ...], bool]],
    bitrate: int,
    *,
    fd: bool = False,
    data_bitrate: int | None = None,
    hil_node: str = "HIL",
) -> BusLoad:
    """Worst-case load of cyclic frames. ``messages``: (name, id, payload bytes, cycle time
    [ms] or None for event frames, senders, extended id) per message."""
    if bitrate <= 0:
        raise ValueError(f"bitrate must be > 0 (got {bitrate})")
    if fd and (data_bitrate is None or data_bitrate < bitrate):
        raise ValueError("CAN FD needs a data bitrate >= the nominal bitrate")
    rows = []
    total = vehicle = 0.0
    for name, frame_id, n, cycle_ms, senders, extended in messages:
        if fd:
            assert data_bitrate is not None
            bits = fd_frame_time(n, bitrate, data_bitrate, extended) * bitrate
        else:
            bits = float(classic_frame_bits(n, extended))
        rate = 1000.0 / cycle_ms if cycle_ms else 0.0
        bps = bits * rate
        pct = 100.0 * bps / bitrate
        rows.append(MessageLoad(name, frame_id, n, cycle_ms, rate, bits, bps, pct, senders))
        total += pct
        if tuple(senders) != (hil_node,):
            vehicle += pct
    return BusLoad(bitrate, fd, data_bitrate if fd else None, tuple(rows), total, vehicle)


def database_bus_load(
    db: object, bitrate: int, *, fd: bool = False, data_bitrate: int | None = None
) -> BusLoad:
    """:func:`bus_load` of a cantools database (``Database.dbc``), in frame-ID order.

    The SecOC CAN FD variants (``SecOCAuthenticPdu``, docs/security.md) are left out: one is
    sent instead of its authentic message, never as well."""
    msgs = sorted(
        (m for m in db.messages if not _secoc_variant(m)),  # type: ignore[attr-defined]
        key=lambda m: m.frame_id,
    )
    rows = [
        (
            m.name,
            m.frame_id,
            m.length,
            float(m.cycle_time) if m.cycle_time else None,
            tuple(m.senders or ()),
            bool(m.is_extended_frame),
        )
        for m in msgs
    ]
    return bus_load(rows, bitrate, fd=fd, data_bitrate=data_bitrate)


def _secoc_variant(msg: object) -> bool:
    attrs = getattr(getattr(msg, "dbc", None), "attributes", None) or {}
    attr = attrs.get("SecOCAuthenticPdu")
    return bool(attr is not None and attr.value)
