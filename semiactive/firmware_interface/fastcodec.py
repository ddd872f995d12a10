"""Struct-free fast path: per-message pack/unpack functions generated from the DBC.

cantools' generic encode/decode walks dictionaries and signal objects and costs tens of
microseconds per frame; a 1 kHz loop cannot afford that on a small computer. For every message
of the loaded DBC this module writes the straight-line Python that packs/unpacks exactly that
layout (shifts and masks with the DBC's start bits, lengths, signs, scales, offsets and ranges
as constants), compiles it once, and hands back the functions. Nothing here is written per
message by hand: change the DBC and the code follows. ``tests/unit/test_fi_codec.py`` checks
the result bit-exact against cantools.

Supported layouts (``MatrixError`` otherwise): little-endian (Intel) integer signals, no
multiplexing, positive scale, classic frames of at most 8 bytes; E2E messages have an 8-bit
CRC signal on a byte boundary and a counter signal inside one byte.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from semiactive.errors import UserError
from semiactive.firmware_interface import crc

Number = int | float
PackFn = Callable[[Sequence[Any], int], bytes]
UnpackFn = Callable[[bytes | bytearray], tuple[Number, ...] | None]
CheckFn = Callable[[bytes | bytearray], int]


class MatrixError(UserError):
    """The DBC cannot be used by the codec; ``str()`` names the message/signal and the rule."""


@dataclass(frozen=True, slots=True)
class E2ELayout:
    """Where the rolling counter and CRC sit in one protected message."""

    data_id: int
    crc_signal: str
    crc_byte: int
    counter_signal: str
    counter_start: int
    counter_length: int

    @property
    def counter_modulus(self) -> int:
        return 1 << self.counter_length


@dataclass(frozen=True, slots=True)
class CompiledMessage:
    """One message of the matrix with its generated fast-path functions.

    ``pack(values, counter)`` takes the physical values of ``signals`` (in that order), clamps
    each to its DBC range (a saturating sensor), rounds like cantools, inserts ``counter`` and
    the CRC and returns the payload; NaN raises ValueError (from ``round``).
    ``unpack(payload)`` returns the physical values of ``signals`` or None when any signal is
    outside its DBC range.
    ``check(payload)`` (E2E messages only) returns the counter, or -1 when the CRC is wrong.
    """

    name: str
    frame_id: int
    dlc: int
    cycle_time: float | None
    senders: tuple[str, ...]
    signals: tuple[str, ...]
    e2e: E2ELayout | None
    pack: PackFn
    unpack: UnpackFn
    check: CheckFn | None
    source: str


@dataclass(frozen=True, slots=True)
class _Sig:
    name: str
    start: int
    length: int
    signed: bool
    scale: Number
    offset: Number
    minimum: float
    maximum: float
    kind: str  # "identity", "int" (integer scale/offset), "linear"

    @property
    def mask(self) -> int:
        return (1 << self.length) - 1

    @property
    def raw_min(self) -> int:
        return -(1 << (self.length - 1)) if self.signed else 0

    @property
    def raw_max(self) -> int:
        return (1 << (self.length - 1)) - 1 if self.signed else (1 << self.length) - 1

    def to_physical(self, raw: int) -> Number:
        return raw * self.scale + self.offset

    def raw_bounds(self) -> tuple[int, int]:
        """Smallest and largest raw value whose decoded value lies in [minimum, maximum]."""
        lo = math.ceil((self.minimum - self.offset) / self.scale) - 2
        while self.to_physical(lo) < self.minimum:
            lo += 1
        hi = math.floor((self.maximum - self.offset) / self.scale) + 2
        while self.to_physical(hi) > self.maximum:
            hi -= 1
        return lo, hi


def _signal(msg_name: str, sig: Any) -> _Sig:
    where = f"message {msg_name}, signal {sig.name}"
    if sig.byte_order != "little_endian":
        raise MatrixError(f"{where}: only little-endian (Intel, @1) signals are supported")
    if sig.is_float:
        raise MatrixError(f"{where}: IEEE float signals are not supported")
    if sig.is_multiplexer or sig.multiplexer_ids:
        raise MatrixError(f"{where}: multiplexed signals are not supported")
    if sig.scale <= 0:
        raise MatrixError(f"{where}: scale must be > 0 (got {sig.scale})")
    if sig.minimum is None or sig.maximum is None:
        raise MatrixError(f"{where}: needs a [min|max] range")
    for what, value in (
        ("scale", sig.scale),
        ("offset", sig.offset),
        ("minimum", sig.minimum),
        ("maximum", sig.maximum),
    ):
        # a DBC number like 1e999 parses as inf: raw_bounds() would overflow converting it
        if not math.isfinite(value):
            raise MatrixError(f"{where}: {what} must be a finite number (got {value})")
    lo_phys = sig.offset + sig.scale * (-(1 << (sig.length - 1)) if sig.is_signed else 0)
    hi_phys = lo_phys + sig.scale * ((1 << sig.length) - 1)
    if not (math.isfinite(lo_phys) and math.isfinite(hi_phys)):
        raise MatrixError(f"{where}: scale {sig.scale} and offset {sig.offset} overflow")
    if isinstance(sig.scale, int) and isinstance(sig.offset, int):
        kind = "identity" if sig.scale == 1 and sig.offset == 0 else "int"
    else:
        kind = "linear"
    s = _Sig(
        sig.name,
        sig.start,
        sig.length,
        sig.is_signed,
        sig.scale,
        sig.offset,
        float(sig.minimum),
        float(sig.maximum),
        kind,
    )
    if s.minimum > s.maximum:
        raise MatrixError(f"{where}: range [{s.minimum}|{s.maximum}] is empty")
    lo, hi = s.raw_bounds()
    if lo > hi or lo < s.raw_min or hi > s.raw_max:
        raise MatrixError(
            f"{where}: range [{s.minimum:g}|{s.maximum:g}] does not fit {s.length} "
            f"{'signed' if s.signed else 'unsigned'} bits at scale {s.scale} offset {s.offset}"
        )
    return s


def _check_layout(msg: Any, sigs: Sequence[_Sig]) -> None:
    used: dict[int, str] = {}
    for s in sigs:
        for bit in range(s.start, s.start + s.length):
            if bit >= 8 * msg.length:
                raise MatrixError(
                    f"message {msg.name}, signal {s.name}: bit {bit} is beyond DLC {msg.length}"
                )
            if bit in used:
                raise MatrixError(
                    f"message {msg.name}: signals {used[bit]} and {s.name} overlap at bit {bit}"
                )
            used[bit] = s.name


def _e2e_layout(msg: Any, by_name: dict[str, _Sig], data_id: int) -> E2ELayout:
    crc_name = next((n for n in by_name if n.endswith("_CRC")), None)
    ctr_name = next((n for n in by_name if n.endswith("_Counter")), None)
    if crc_name is None or ctr_name is None:
        raise MatrixError(
            f"message {msg.name}: has E2EDataId, so it needs a *_CRC and a *_Counter signal"
        )
    c, k = by_name[crc_name], by_name[ctr_name]
    if c.length != 8 or c.start % 8 or c.signed or c.kind != "identity":
        raise MatrixError(f"message {msg.name}: {crc_name} must be 8 raw bits on a byte boundary")
    if k.signed or k.kind != "identity" or k.start // 8 != (k.start + k.length - 1) // 8:
        raise MatrixError(f"message {msg.name}: {ctr_name} must be raw unsigned within one byte")
    if k.length < 2:
        raise MatrixError(f"message {msg.name}: {ctr_name} needs at least 2 bits")
    return E2ELayout(data_id, crc_name, c.start // 8, ctr_name, k.start, k.length)


def _raw_expr(s: _Sig, v: str) -> str:
    if s.kind == "identity":
        return f"round({v})"
    if s.kind == "int":
        # cantools' LinearIntegerConversion: exact division when it divides, else true division
        return f"_int_raw({v}, {s.offset!r}, {s.scale!r})"
    off = f" - {s.offset!r}" if s.offset != 0 else ""
    return f"round(({v}{off}) / {s.scale!r})"


def _int_raw(value: Number, offset: int, scale: int) -> int:
    raw = value - offset
    quotient, remainder = divmod(raw, scale)
    return round(quotient if remainder == 0 else raw / scale)


def _phys_expr(s: _Sig, r: str) -> str:
    if s.kind == "identity":
        return r
    return f"{r} * {s.scale!r} + {s.offset!r}"


def _generate(
    msg: Any, sigs: list[_Sig], data_sigs: list[_Sig], e2e: E2ELayout | None, state: int
) -> str:
    dlc = msg.length
    lines = ["def pack(values, counter):"]
    names = [f"v{i}" for i in range(len(data_sigs))]
    if names:
        lines.append(f"    {', '.join(names)}{',' if len(names) == 1 else ''} = values")
    parts = []
    for i, s in enumerate(data_sigs):
        v = names[i]
        # NaN passes both comparisons and makes round() raise ValueError: no explicit test
        lines += [
            f"    if {v} < {s.minimum!r}:",
            f"        {v} = {s.minimum!r}",
            f"    elif {v} > {s.maximum!r}:",
            f"        {v} = {s.maximum!r}",
            f"    r{i} = {_raw_expr(s, v)}",
        ]
        parts.append(f"((r{i} & {s.mask}) << {s.start})")
    lines.append(f"    bits = {' | '.join(parts) if parts else '0'}")
    if e2e is not None:
        lines.append(f"    bits |= (counter & {e2e.counter_modulus - 1}) << {e2e.counter_start}")
        lines.append(f"    b = bits.to_bytes({dlc}, 'little')")
        lines.append(f"    c = {state}")
        for i in range(dlc):
            if i != e2e.crc_byte:
                lines.append(f"    c = T[c ^ b[{i}]]")
        lines.append(f"    bits |= (c ^ {crc.XOR_OUT}) << {8 * e2e.crc_byte}")
    lines.append(f"    return bits.to_bytes({dlc}, 'little')")
    lines.append("")

    lines.append("def unpack(data):")
    lines.append("    bits = int.from_bytes(data, 'little')")
    known = {s.name for s in data_sigs}
    if e2e is not None:
        known |= {e2e.crc_signal, e2e.counter_signal}
    extra = [s.name for s in sigs if s.name not in known]
    if extra:
        raise MatrixError(f"message {msg.name}: signal(s) {', '.join(extra)} unknown to the codec")
    for i, s in enumerate(data_sigs):
        lines.append(f"    r{i} = (bits >> {s.start}) & {s.mask}")
        if s.signed:
            lines += [
                f"    if r{i} > {s.raw_max}:",
                f"        r{i} -= {1 << s.length}",
            ]
        lo, hi = s.raw_bounds()
        conds = []
        if lo > s.raw_min:
            conds.append(f"r{i} < {lo}")
        if hi < s.raw_max:
            conds.append(f"r{i} > {hi}")
        if conds:
            lines += [f"    if {' or '.join(conds)}:", "        return None"]
    outs = [_phys_expr(s, f"r{i}") for i, s in enumerate(data_sigs)]
    lines.append(f"    return ({', '.join(outs)}{',' if len(outs) == 1 else ''})")
    lines.append("")

    if e2e is not None:
        lines.append("def check(data):")
        lines.append(f"    c = {state}")
        for i in range(dlc):
            if i != e2e.crc_byte:
                lines.append(f"    c = T[c ^ data[{i}]]")
        lines.append(f"    if (c ^ {crc.XOR_OUT}) != data[{e2e.crc_byte}]:")
        lines.append("        return -1")
        byte, shift = divmod(e2e.counter_start, 8)
        lines.append(f"    return (data[{byte}] >> {shift}) & {e2e.counter_modulus - 1}")
        lines.append("")
    return "\n".join(lines)


def compile_message(msg: Any, data_signals: Sequence[str], data_id: int | None) -> CompiledMessage:
    """Generate the fast path of one cantools message; ``data_signals`` fixes the value order."""
    if msg.length > 8:
        raise MatrixError(f"message {msg.name}: DLC {msg.length} > 8 (classic CAN only)")
    sigs = [_signal(msg.name, s) for s in msg.signals]
    _check_layout(msg, sigs)
    by_name = {s.name: s for s in sigs}
    missing = [n for n in data_signals if n not in by_name]
    if missing:
        raise MatrixError(f"message {msg.name}: signal(s) {', '.join(missing)} missing")
    data_sigs = [by_name[n] for n in data_signals]
    e2e = _e2e_layout(msg, by_name, data_id) if data_id is not None else None
    state = crc.data_id_state(data_id) if data_id is not None else 0
    source = _generate(msg, sigs, data_sigs, e2e, state)
    namespace: dict[str, Any] = {"T": crc.TABLE, "_int_raw": _int_raw}
    exec(compile(source, f"<semiactive-dbc:{msg.name}>", "exec"), namespace)
    cycle = msg.cycle_time / 1000.0 if msg.cycle_time else None
    return CompiledMessage(
        name=msg.name,
        frame_id=msg.frame_id,
        dlc=msg.length,
        cycle_time=cycle,
        senders=tuple(msg.senders or ()),
        signals=tuple(data_signals),
        e2e=e2e,
        pack=namespace["pack"],
        unpack=namespace["unpack"],
        check=namespace.get("check"),
        source=source,
    )
