"""Typed encode/decode of the CAN matrix, E2E checks, and per-message validity.

``load_database`` reads and checks a DBC and compiles its fast path (:mod:`fastcodec`).
``FrameEncoder`` turns samples (:mod:`frames`) into ``can.Message`` objects, filling in the
rolling counters and CRCs. ``FrameReceiver`` is the receive path: it rejects bad frames with a
:class:`RejectReason`, counts every rejection by message and reason, and keeps a validity state
per message modelled on opendbc's CANParser.

Validity (defaults from :class:`semiactive.config.SafetyConfig`): a message becomes valid after
``valid_after`` (3) consecutive good frames and invalid after ``invalid_after`` (3) consecutive
bad ones; it is also invalid while no good frame came for ``stale_cycles`` (3) times its
GenMsgCycleTime, and after such a gap it again needs ``valid_after`` good frames. The counter
check accepts a step of 1..``counter_max_step`` (3) modulo the counter range; a repeat or a
larger jump is rejected (the jump re-synchronises the expected counter, so a restarted sender
costs one frame). The first frame, and the first after a stale gap, set the counter reference.
Every counter step of ``s > 1`` (accepted or a jump) counts ``s - 1`` frames as *missed*
(``ReceiverStats.missed``, per message :meth:`FrameReceiver.missed_by_message`): frames lost on
the way (socket queue overflow, a sender skipping), a lower bound since the counter wraps.

Time: every method takes ``now`` in seconds from the caller (monotonic or simulated time); this
module never reads a clock.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any, TypeVar

import can
import cantools

from semiactive.config import Config, SafetyConfig, builtin_file
from semiactive.errors import UserError
from semiactive.fileio import stat_regular
from semiactive.firmware_interface.fastcodec import CompiledMessage, MatrixError, compile_message
from semiactive.firmware_interface.frames import Sample
from semiactive.firmware_interface.matrix import BINDINGS, Binding
from semiactive.firmware_interface.secoc import (
    Authenticator,
    SecOCFailure,
    SecOCKey,
    SecuredLayout,
    Verifier,
)

BUILTIN_DBCS = ("semiactive",)
UNKNOWN = "<unknown>"
"""Message key of rejections for frames whose ID is not in the matrix."""

S = TypeVar("S")


class RejectReason(StrEnum):
    """Why the receive path dropped a frame (the value is the counter key in logs/metrics)."""

    UNKNOWN_ID = "unknown_id"
    EXTENDED_ID = "extended_id"
    FD_FRAME = "fd_frame"
    REMOTE_FRAME = "remote_frame"
    ERROR_FRAME = "error_frame"
    DLC = "dlc"
    CRC = "crc"
    COUNTER_REPEAT = "counter_repeat"
    COUNTER_JUMP = "counter_jump"
    OUT_OF_RANGE = "out_of_range"
    MAC = "mac"
    """SecOC: the MAC does not verify, or a secured message came without one (classic frame)."""
    FRESHNESS = "freshness"
    """SecOC: an authentic but old PDU (replay), or a freshness outside the acceptance window."""


@dataclass(frozen=True, slots=True)
class MessageSpec:
    """A message of the loaded matrix: its binding and generated codec."""

    binding: Binding
    compiled: CompiledMessage

    @property
    def name(self) -> str:
        return self.compiled.name

    @property
    def frame_id(self) -> int:
        return self.compiled.frame_id

    @property
    def dlc(self) -> int:
        return self.compiled.dlc

    @property
    def cycle_time(self) -> float | None:
        """GenMsgCycleTime [s] (None when the DBC gives none)."""
        return self.compiled.cycle_time


class Database:
    """A loaded and checked CAN matrix: the cantools database plus the compiled fast path."""

    def __init__(
        self,
        dbc: Any,
        path: Path,
        specs: list[MessageSpec],
        secured: list[SecuredLayout] | None = None,
    ) -> None:
        self.dbc = dbc
        """The cantools database (for tools and tests; the hot path does not use it)."""
        self.path = path
        self.specs: tuple[MessageSpec, ...] = tuple(specs)
        self._by_type = {s.binding.sample_type: s for s in specs}
        self._by_name = {s.name: s for s in specs}
        self._by_id = {s.frame_id: s for s in specs}
        self.secured: dict[str, SecuredLayout] = {x.authentic_name: x for x in secured or ()}
        """SecOC CAN FD variants by the name of the message they carry (docs/security.md)."""

    def spec_for(self, sample_type: type[Any]) -> MessageSpec:
        try:
            return self._by_type[sample_type]
        except KeyError:
            raise TypeError(f"not a frame sample type: {sample_type!r}") from None

    def spec_by_name(self, name: str) -> MessageSpec:
        return self._by_name[name]

    def spec_by_id(self, frame_id: int) -> MessageSpec | None:
        return self._by_id.get(frame_id)

    def secured_layout(self, name: str) -> SecuredLayout:
        """The SecOC variant of message ``name``; UserError naming the ones there are."""
        try:
            return self.secured[name]
        except KeyError:
            have = ", ".join(sorted(self.secured)) or "none"
            raise UserError(
                f"security.authenticate: {name} has no SecOC variant in {self.path} "
                f"(messages with one: {have})"
            ) from None


MAX_DBC_BYTES = 4 * 1024 * 1024
"""Largest DBC file read [bytes] (the shipped matrix is ~10 kB; a huge file would take the
parser minutes)."""


def builtin_dbc_path(name: str = "semiactive") -> Path:
    """Path of a DBC shipped with the package (``builtin:semiactive``)."""
    return Path(__file__).resolve().parent.parent / "data" / f"{name}.dbc"


def resolve_dbc(spec: str) -> Path:
    """The file meant by ``spec``: ``builtin:NAME`` or a path taken as it is (a config's
    relative ``dbc:`` is resolved by :meth:`Config.resolve_ref`, see :func:`database_for`)."""
    files = {name: builtin_dbc_path(name) for name in BUILTIN_DBCS}
    return builtin_file(spec, files, "DBC", UserError) or Path(spec)


def database_for(cfg: Config) -> Database:
    """The DBC named by ``cfg.dbc`` (``builtin:NAME`` or a path relative to the config file):
    the one loader of a config's CAN matrix."""
    return load_database(cfg.resolve_ref(cfg.dbc))


def load_database(spec: str = "builtin:semiactive") -> Database:
    """Load a DBC (``builtin:NAME`` or a path), check it against the codec's messages and
    compile the fast path.

    Raises UserError naming the file and the problem: missing/unreadable file, DBC syntax,
    overlapping or out-of-DLC signals, ranges that do not fit their bits, missing messages or
    signals, unsupported layouts, extended/FD frames, duplicate E2E data ids.
    """
    path = resolve_dbc(spec)
    size = stat_regular(path, "a DBC file", UserError, not_found="DBC file not found").st_size
    if size > MAX_DBC_BYTES:
        raise UserError(f"{path}: {size} bytes, larger than the {MAX_DBC_BYTES} byte DBC limit")
    try:
        dbc = cantools.database.load_file(str(path), database_format="dbc", strict=True)
    except Exception as exc:  # cantools raises many types (ParseError, Error, UnicodeError)
        # the parser quotes the offending line: keep the message one printable line
        text = "".join(c if c.isprintable() else "?" for c in " ".join(str(exc).split()))
        raise UserError(f"{path}: not a usable DBC: {text[:300]}") from None
    try:
        specs = _compile_all(dbc)
        secured = _secured_layouts(dbc, specs)
    except MatrixError as exc:
        raise UserError(f"{path}: {exc}") from None
    return Database(dbc, path, specs, secured)


def _data_id(msg: Any) -> int | None:
    attrs = msg.dbc.attributes if msg.dbc is not None else {}
    attr = attrs.get("E2EDataId")
    if attr is None or not attr.value:
        return None
    value = attr.value
    if isinstance(value, str):
        value = value.strip()
        if not value.isdigit():
            raise MatrixError(
                f"message {msg.name}: E2EDataId must be a whole number (got {value!r})"
            )
    try:
        data_id = int(value)
    except (TypeError, ValueError):
        raise MatrixError(
            f"message {msg.name}: E2EDataId must be a whole number (got {value!r})"
        ) from None
    if not 0 <= data_id <= 0xFFFF:
        raise MatrixError(f"message {msg.name}: E2EDataId must be 0..65535 (got {data_id})")
    return data_id


def _compile_all(dbc: Any) -> list[MessageSpec]:
    specs = []
    data_ids: dict[int, str] = {}
    frame_ids: set[int] = set()
    for b in BINDINGS:
        try:
            msg = dbc.get_message_by_name(b.message)
        except KeyError:
            raise MatrixError(f"message {b.message} missing") from None
        if msg.is_extended_frame or msg.is_fd:
            raise MatrixError(f"message {msg.name}: must be a classic frame with an 11-bit ID")
        if msg.frame_id in frame_ids:
            raise MatrixError(f"message {msg.name}: frame ID {msg.frame_id:#x} used twice")
        frame_ids.add(msg.frame_id)
        data_id = _data_id(msg)
        if b.protected and data_id is None:
            raise MatrixError(f"message {msg.name}: needs an E2EDataId (counter + CRC)")
        if data_id is not None:
            if data_id in data_ids:
                raise MatrixError(
                    f"messages {data_ids[data_id]} and {msg.name} share E2EDataId {data_id:#06x}"
                )
            data_ids[data_id] = msg.name
        bound = b.for_signals({sig.name for sig in msg.signals})
        specs.append(MessageSpec(bound, compile_message(msg, bound.signals, data_id)))
    return specs


def _attr(msg: Any, name: str) -> Any:
    attrs = msg.dbc.attributes if msg.dbc is not None else {}
    attr = attrs.get(name)
    return None if attr is None else attr.value


def _secured_layouts(dbc: Any, specs: list[MessageSpec]) -> list[SecuredLayout]:
    """The SecOC variants of the matrix: FD messages naming their authentic message in
    ``SecOCAuthenticPdu``. Each repeats the authentic message's signals at the same place and
    adds two: the truncated freshness right after the authentic PDU, then the truncated MAC
    (unsigned, whole bytes, scale 1); the rest of the frame is padding."""
    by_name = {s.name: s for s in specs}
    out: list[SecuredLayout] = []
    data_ids: dict[int, str] = {}
    for msg in dbc.messages:
        authentic_name = _attr(msg, "SecOCAuthenticPdu")
        if not authentic_name:
            continue
        where = f"message {msg.name}"
        spec = by_name.get(authentic_name)
        if spec is None:
            raise MatrixError(f"{where}: SecOCAuthenticPdu {authentic_name!r} is not a message")
        if msg.is_extended_frame or not msg.is_fd:
            raise MatrixError(f"{where}: a SecOC variant must be a CAN FD frame with an 11-bit ID")
        if any(s.frame_id == msg.frame_id for s in specs):
            raise MatrixError(f"{where}: frame ID {msg.frame_id:#x} used twice")
        twice = [x.name for x in out if x.authentic_name == authentic_name]
        if twice:
            raise MatrixError(f"messages {twice[0]} and {msg.name} both secure {authentic_name}")
        data_id = int(_attr(msg, "SecOCDataId") or 0)
        if not data_id:
            raise MatrixError(f"{where}: needs a SecOCDataId")
        if data_id in data_ids:
            raise MatrixError(
                f"messages {data_ids[data_id]} and {msg.name} share SecOCDataId {data_id:#06x}"
            )
        data_ids[data_id] = msg.name
        authentic = dbc.get_message_by_name(authentic_name)
        layout = {s.name: _sig_layout(s) for s in msg.signals}
        for s in authentic.signals:
            if layout.pop(s.name, None) != _sig_layout(s):
                raise MatrixError(
                    f"{where}: signal {s.name} must repeat {authentic_name}'s layout exactly"
                )
        extra = sorted((v for v in layout.values()), key=lambda v: v[1])
        n = spec.dlc
        if len(extra) != 2:
            raise MatrixError(
                f"{where}: needs exactly a freshness and a MAC signal after {n} bytes"
            )
        fv, mac = extra
        for sig in extra:
            if sig[1] % 8 or sig[2] % 8 or sig[3] or sig[4] != (1, 0) or sig[5] != "little_endian":
                raise MatrixError(
                    f"{where}: signal {sig[0]}: SecOC fields are unsigned whole bytes, scale 1"
                )
        if fv[1] != 8 * n or mac[1] != fv[1] + fv[2]:
            raise MatrixError(
                f"{where}: freshness must start at bit {8 * n} and the MAC right after it"
            )
        try:
            out.append(
                SecuredLayout(
                    name=msg.name,
                    frame_id=msg.frame_id,
                    authentic_name=authentic_name,
                    authentic_id=spec.frame_id,
                    authentic_length=n,
                    data_id=data_id,
                    freshness_bits=fv[2],
                    mac_bits=mac[2],
                    length=msg.length,
                )
            )
        except ValueError as exc:
            raise MatrixError(str(exc)) from None
    return out


def _sig_layout(s: Any) -> tuple[Any, ...]:
    return (s.name, s.start, s.length, s.is_signed, (s.scale, s.offset), s.byte_order)


def secure_link(
    db: Database,
    names: list[str] | tuple[str, ...],
    key: SecOCKey,
    *,
    encoder: FrameEncoder | None = None,
    receiver: FrameReceiver | None = None,
    window: int | None = None,
    resync_window: int | None = None,
) -> tuple[dict[str, Authenticator], dict[str, Verifier]]:
    """Authenticate messages ``names`` (their SecOC variants): the encoder sends them secured,
    the receiver accepts only verified secured frames of the ones it tracks. Returns the
    authenticators and verifiers made, by message name (their freshness is the state)."""
    authenticators: dict[str, Authenticator] = {}
    verifiers: dict[str, Verifier] = {}
    for name in names:
        layout = db.secured_layout(name)
        if encoder is not None:
            authenticators[name] = Authenticator(layout, key)
            encoder.authenticate(authenticators[name])
        if receiver is not None and receiver.tracks(layout.authentic_id):
            verifiers[name] = Verifier(layout, key, window=window, resync_window=resync_window)
            receiver.require_authentication(verifiers[name])
    return authenticators, verifiers


@dataclass(slots=True)
class _Outgoing:
    name: str
    frame_id: int
    to_values: Any
    pack: Any
    counter_modulus: int  # 0: message without counter
    counter: int


class FrameEncoder:
    """Turns samples into frames for one sending node, owning that node's rolling counters."""

    def __init__(self, db: Database, *, first_counter: int = 0) -> None:
        self.db = db
        self._out: dict[type[Any], _Outgoing] = {}
        for s in db.specs:
            c = s.compiled
            modulus = c.e2e.counter_modulus if c.e2e is not None else 0
            start = first_counter % modulus if modulus else 0
            self._out[s.binding.sample_type] = _Outgoing(
                c.name, c.frame_id, s.binding.to_values, c.pack, modulus, start
            )
        self._secured: dict[int, Authenticator] = {}
        """SecOC authenticators by the authentic message's frame ID (docs/security.md)."""

    def authenticate(self, authenticator: Authenticator) -> None:
        """Send the authenticator's message as its secured CAN FD variant from now on."""
        self._secured[authenticator.layout.authentic_id] = authenticator

    def encode_payload(self, sample: Sample) -> tuple[int, bytes]:
        """(arbitration id, payload) of ``sample``; advances that message's counter.

        Values beyond the DBC range saturate at the limits; NaN raises ValueError.
        """
        out = self._out.get(type(sample))
        if out is None:
            raise TypeError(f"not a frame sample: {type(sample).__name__}")
        counter = out.counter
        try:
            data: bytes = out.pack(out.to_values(sample), counter)
        except ValueError as exc:
            raise ValueError(f"{out.name}: cannot encode {sample!r}: {exc}") from None
        if out.counter_modulus:
            out.counter = (counter + 1) % out.counter_modulus
        return out.frame_id, data

    def encode(self, sample: Sample, timestamp: float = 0.0) -> can.Message:
        """A standard-ID ``can.Message`` carrying ``sample``: classic, or the secured CAN FD
        variant for a message this encoder authenticates."""
        frame_id, data = self.encode_payload(sample)
        return self.frame(frame_id, data, timestamp)

    def frame(self, frame_id: int, data: bytes, timestamp: float = 0.0) -> can.Message:
        """The frame carrying payload ``data`` of message ``frame_id`` (secured if this encoder
        authenticates that message: the freshness advances)."""
        auth = self._secured.get(frame_id) if self._secured else None
        if auth is not None:
            return can.Message(
                timestamp=timestamp,
                arbitration_id=auth.layout.frame_id,
                is_extended_id=False,
                is_fd=True,
                bitrate_switch=True,
                data=auth.secure(data),
                check=False,
            )
        return can.Message(
            timestamp=timestamp,
            arbitration_id=frame_id,
            is_extended_id=False,
            data=data,
            check=False,
        )

    def counter(self, sample_type: type[Any]) -> int:
        """The rolling counter the next frame of this type will carry."""
        return self._out[sample_type].counter


@dataclass(slots=True)
class _Track:
    """Receive state of one tracked message; codec callables copied flat for the hot path."""

    spec: MessageSpec
    stale_after: float
    """stale_cycles x cycle time [s]; inf for a message without GenMsgCycleTime."""
    name: str
    dlc: int
    check: Any
    unpack: Any
    from_values: Any
    counter_modulus: int
    good_run: int = 0
    bad_run: int = 0
    valid: bool = False
    last_good: float | None = None
    stale_at: float = math.inf
    """last_good + stale_after: later than this without a good frame the message is stale."""
    last_counter: int | None = None
    latest: Any = None
    accepted: int = 0
    missed: int = 0
    """Frames lost according to the counter's gaps (lower bound: the counter wraps)."""

    @classmethod
    def of(cls, spec: MessageSpec, stale_cycles: int) -> _Track:
        c = spec.compiled
        return cls(
            spec=spec,
            stale_after=c.cycle_time * stale_cycles if c.cycle_time else math.inf,
            name=c.name,
            dlc=c.dlc,
            check=c.check,
            unpack=c.unpack,
            from_values=spec.binding.from_values,
            counter_modulus=c.e2e.counter_modulus if c.e2e is not None else 0,
        )


def _format_reason(msg: can.Message) -> RejectReason:
    """Why a frame that is not a classic standard-ID data frame is rejected (first match)."""
    if msg.is_error_frame:
        return RejectReason.ERROR_FRAME
    if msg.is_extended_id:
        return RejectReason.EXTENDED_ID
    if msg.is_fd:
        return RejectReason.FD_FRAME
    return RejectReason.REMOTE_FRAME


@dataclass(frozen=True, slots=True)
class Rejection:
    message: str
    reason: RejectReason


@dataclass(slots=True)
class ReceiverStats:
    """Totals of one receiver: every frame passed to ``receive`` lands in exactly one."""

    accepted: int = 0
    rejected: int = 0
    ignored: int = 0
    """Known messages the receiver does not track (not a rejection)."""
    missed: int = 0
    """Not a received frame: frames of tracked messages that never arrived, judged by the gaps
    in their rolling counters (a step of ``s`` means ``s - 1`` missed; a lower bound, the
    counter wraps after 16)."""


class FrameReceiver:
    """Receive path: checks, counts and decodes frames; keeps validity per tracked message.

    ``accept`` is the set of sample types to track (default: all). Frames of other matrix
    messages are ignored (counted in ``stats.ignored``, not rejected).
    """

    def __init__(
        self,
        db: Database,
        safety: SafetyConfig | None = None,
        *,
        accept: set[type[Any]] | frozenset[type[Any]] | None = None,
    ) -> None:
        self.db = db
        self.safety = safety if safety is not None else SafetyConfig()
        wanted = set(accept) if accept is not None else {s.binding.sample_type for s in db.specs}
        self._tracks: dict[int, _Track] = {}
        self._by_type: dict[type[Any], _Track] = {}
        for s in db.specs:
            if s.binding.sample_type not in wanted:
                continue
            t = _Track.of(s, self.safety.stale_cycles)
            self._tracks[s.frame_id] = t
            self._by_type[s.binding.sample_type] = t
        unknown = wanted - set(self._by_type)
        if unknown:
            raise TypeError(f"not frame sample types: {sorted(map(repr, unknown))}")
        self.rejections: Counter[tuple[str, RejectReason]] = Counter()
        """Rejected frames by (message name or ``<unknown>``, reason)."""
        self.stats = ReceiverStats()
        self.last_rejection: Rejection | None = None
        """The rejection of the latest ``receive`` call (None if it accepted or ignored)."""
        self.last_missed = 0
        """Frames the latest ``receive`` call's counter step skipped (0: none or no counter)."""
        self._max_step = self.safety.counter_max_step
        self._secured: dict[int, tuple[Verifier, _Track]] = {}
        """SecOC: verifier and track by secured frame ID (docs/security.md)."""
        self._needs_mac: set[int] = set()
        """Authentic frame IDs that are accepted only inside a verified secured frame."""
        self._valid_after = self.safety.valid_after
        self._invalid_after = self.safety.invalid_after

    # -- receive path -----------------------------------------------------------------------

    def receive(self, msg: can.Message, now: float) -> Sample | None:
        """Check and decode one frame; the sample if accepted, else None (rejected/ignored)."""
        self.last_rejection = None
        self.last_missed = 0
        if self._secured:
            authentic = self._authentic(msg)
            if authentic is None:
                return None
            msg = authentic
        frame_id = msg.arbitration_id
        track = self._tracks.get(frame_id)
        if msg.is_extended_id or msg.is_fd or msg.is_error_frame or msg.is_remote_frame:
            return self._reject(track, _format_reason(msg))
        if track is None:
            if self.db.spec_by_id(frame_id) is not None:
                self.stats.ignored += 1
                return None
            return self._reject(None, RejectReason.UNKNOWN_ID)
        data = msg.data
        if msg.dlc != track.dlc or len(data) != track.dlc:
            return self._reject(track, RejectReason.DLC)
        if now > track.stale_at:
            track.good_run = 0
            track.valid = False
            track.last_counter = None
        if track.counter_modulus:
            counter = track.check(data)
            if counter < 0:
                return self._reject(track, RejectReason.CRC)
            last = track.last_counter
            if last is not None:
                step = (counter - last) % track.counter_modulus
                if step == 0:
                    return self._reject(track, RejectReason.COUNTER_REPEAT)
                if step > 1:
                    track.missed += step - 1
                    self.stats.missed += step - 1
                    self.last_missed = step - 1
                if step > self._max_step:
                    track.last_counter = counter
                    return self._reject(track, RejectReason.COUNTER_JUMP)
            track.last_counter = counter
        values = track.unpack(data)
        if values is None:
            return self._reject(track, RejectReason.OUT_OF_RANGE)
        try:
            sample = track.from_values(values)
        except ValueError:  # e.g. an enum value a custom DBC's range lets through
            return self._reject(track, RejectReason.OUT_OF_RANGE)
        track.latest = sample
        track.last_good = now
        track.stale_at = now + track.stale_after
        track.bad_run = 0
        track.good_run += 1
        if track.good_run >= self._valid_after:
            track.valid = True
        track.accepted += 1
        self.stats.accepted += 1
        return sample

    def _authentic(self, msg: can.Message) -> can.Message | None:
        """SecOC hook: the authentic frame inside a verified secured frame; None (counted) for
        a secured frame that does not verify or a classic frame of a secured message; other
        frames unchanged.

        A failed authentication makes the message invalid at once, not after
        ``invalid_after`` bad frames: someone without the key sends on it (one forged frame
        before each real one would otherwise never reach ``invalid_after`` in a row). It is
        valid again after ``valid_after`` verified frames in a row."""
        sec = self._secured.get(msg.arbitration_id)
        plain = not (msg.is_extended_id or msg.is_error_frame or msg.is_remote_frame)
        if sec is not None and plain:
            verifier, track = sec
            if not msg.is_fd:  # a classic frame on the secured ID carries no secured PDU
                self._reject(track, RejectReason.MAC)
                track.valid = False
                return None
            if msg.dlc != verifier.layout.length or len(msg.data) != verifier.layout.length:
                self._reject(track, RejectReason.DLC)
                return None
            result = verifier.verify(bytes(msg.data))
            if isinstance(result, SecOCFailure):
                mac = result is SecOCFailure.MAC
                self._reject(track, RejectReason.MAC if mac else RejectReason.FRESHNESS)
                track.valid = False  # see _authentic's docstring
                return None
            return can.Message(
                timestamp=msg.timestamp,
                arbitration_id=track.spec.frame_id,
                is_extended_id=False,
                data=result,
                check=False,
            )
        if plain and not msg.is_fd and msg.arbitration_id in self._needs_mac:
            track = self._tracks[msg.arbitration_id]
            self._reject(track, RejectReason.MAC)
            track.valid = False
            return None
        return msg

    def _reject(self, track: _Track | None, reason: RejectReason) -> Sample | None:
        """Count one rejection (and a bad frame for a tracked message); always None."""
        if track is not None:
            name = track.name
            track.good_run = 0
            track.bad_run += 1
            if track.bad_run >= self._invalid_after:
                track.valid = False
        else:
            name = UNKNOWN
        self.rejections[(name, reason)] += 1
        self.stats.rejected += 1
        self.last_rejection = Rejection(name, reason)
        return None

    # -- queries ----------------------------------------------------------------------------

    def tracks(self, frame_id: int) -> bool:
        """Whether this receiver tracks the message with this (authentic) frame ID."""
        return frame_id in self._tracks

    def require_authentication(self, verifier: Verifier) -> None:
        """Accept the verifier's message only as its secured CAN FD variant, verified."""
        lay = verifier.layout
        track = self._tracks.get(lay.authentic_id)
        if track is None:
            raise KeyError(f"{lay.authentic_name} is not tracked by this receiver")
        self._secured[lay.frame_id] = (verifier, track)
        self._needs_mac.add(lay.authentic_id)

    def _track(self, sample_type: type[Any]) -> _Track:
        try:
            return self._by_type[sample_type]
        except KeyError:
            raise KeyError(f"{sample_type.__name__} is not tracked by this receiver") from None

    def is_valid(self, sample_type: type[Any], now: float) -> bool:
        """Valid: ``valid_after`` good frames in a row, fewer than ``invalid_after`` bad ones
        since, and the last good frame at most ``stale_cycles`` cycle times before ``now``."""
        t = self._track(sample_type)
        return t.valid and now <= t.stale_at

    def latest(self, sample_type: type[S]) -> S | None:
        """The last accepted sample of this type (valid or not), None before the first."""
        return self._track(sample_type).latest

    def last_good_time(self, sample_type: type[Any]) -> float | None:
        """``now`` of the last accepted frame of this type (None before the first)."""
        return self._track(sample_type).last_good

    def accepted(self, sample_type: type[Any]) -> int:
        """Number of accepted frames of this type."""
        return self._track(sample_type).accepted

    def missed(self, sample_type: type[Any]) -> int:
        """Frames of this type lost according to its counter's gaps (see ``ReceiverStats``)."""
        return self._track(sample_type).missed

    def missed_by_message(self) -> dict[str, int]:
        """Counter-gap losses by message name (tracked messages with a counter, 0 included)."""
        return {t.name: t.missed for t in self._tracks.values() if t.counter_modulus}

    def rejections_by_reason(self) -> dict[RejectReason, int]:
        out: Counter[RejectReason] = Counter()
        for (_, reason), n in self.rejections.items():
            out[reason] += n
        return dict(out)
