"""CRC-8 and the end-to-end (E2E) protection of the safety-relevant frames.

The E2E CRC is CRC-8H2F (AUTOSAR ``Crc_CalculateCRC8H2F``, the CRC of E2E profile 2:
polynomial 0x2F, init 0xFF, final xor 0xFF, no reflection; check value 0xDF) over the 16-bit
data id of the message (low byte, then high byte, as in profile 1) followed by every payload
byte except the CRC byte. The 4-bit rolling counter sits in the low nibble of byte 1.

Why this CRC: one byte is what the 1 kHz frames can afford (profile 5's CRC-16 plus an 8-bit
counter would push IMU and DAMPER_COMMAND past eight bytes). Among the two standard 8-bit
automotive CRCs, 0x2F keeps Hamming distance 4 up to 119 data bits; our protected frames have
at most 16 + 56 = 72, so every 1-, 2- and 3-bit error is detected. CRC-8 SAE J1850 (0x1D, the
profile 1 CRC) is not divisible by (x + 1) and only reaches HD 3 at these lengths (bits 0, 3
and 35 of a 72-bit message flipped together go unseen); ``docs/firmware_interface.md`` shows
the computation. The CAN CRC-15 already guards the wire; this CRC guards the path behind it
(buffers, gateways, a node writing a wrong frame), and because the data id is included, a
frame built for one message but sent under another's ID fails the check (masquerading).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class Crc8:
    """A non-reflected CRC-8 with its byte-wise lookup table."""

    name: str
    poly: int
    init: int
    xor_out: int
    table: tuple[int, ...]

    @classmethod
    def make(cls, name: str, poly: int, init: int, xor_out: int) -> Crc8:
        table = []
        for byte in range(256):
            crc = byte
            for _ in range(8):
                crc = ((crc << 1) ^ poly) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
            table.append(crc)
        return cls(name, poly, init, xor_out, tuple(table))

    def update(self, state: int, data: bytes | bytearray | memoryview) -> int:
        """Feed ``data`` into a running CRC register (before the final xor)."""
        table = self.table
        for byte in data:
            state = table[state ^ byte]
        return state

    def __call__(self, data: bytes | bytearray | memoryview) -> int:
        return self.update(self.init, data) ^ self.xor_out


CRC8_SAE_J1850 = Crc8.make("CRC-8/SAE-J1850", 0x1D, 0xFF, 0xFF)
CRC8_H2F = Crc8.make("CRC-8/AUTOSAR (8H2F)", 0x2F, 0xFF, 0xFF)

E2E_CRC = CRC8_H2F
"""The CRC of the E2E-protected frames (the generated fast path inlines its table)."""
TABLE = E2E_CRC.table
XOR_OUT = E2E_CRC.xor_out


def crc8_sae_j1850(data: bytes | bytearray | memoryview) -> int:
    """CRC-8 SAE J1850 of ``data`` (check value 0x4B for b"123456789")."""
    return CRC8_SAE_J1850(data)


def crc8_h2f(data: bytes | bytearray | memoryview) -> int:
    """CRC-8H2F of ``data`` (check value 0xDF for b"123456789")."""
    return CRC8_H2F(data)


def data_id_state(data_id: int) -> int:
    """E2E CRC register after the data id (low byte, then high byte): a message's start value."""
    return E2E_CRC.update(E2E_CRC.init, bytes((data_id & 0xFF, (data_id >> 8) & 0xFF)))


def e2e_crc(data_id: int, payload_without_crc: bytes | bytearray | memoryview) -> int:
    """The E2E CRC of a frame: CRC-8H2F over data id (little-endian) + payload minus CRC byte."""
    return E2E_CRC.update(data_id_state(data_id), payload_without_crc) ^ E2E_CRC.xor_out
