"""A damage-tolerant reader of the MCAP container: messages in file order, and where it broke.

Why not ``mcap``'s own readers: its ``SeekingReader`` needs the summary (a SIGKILLed writer
leaves none: ``get_summary()`` raises), and its ``StreamReader`` raises one of many exception
types at the first damaged byte without telling how far it got, and builds a record object for
every message (the read bottleneck). This scanner walks the records with ``struct`` on a
memory map, checks every chunk (length, decompressed size, CRC-32), and stops at the first
record that is cut short or inconsistent: :attr:`McapScan.damage` says what and where,
:attr:`McapScan.readable_end` how many bytes were read whole. It never raises anything but
:class:`~semiactive.recording.records.RecordingError` for a file that is missing or not an MCAP
file at all. Record layout: the MCAP specification (mcap.dev/spec), version 0.
"""

from __future__ import annotations

import contextlib
import mmap
import os
import stat
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from semiactive.fileio import file_kind
from semiactive.recording.records import RecordingError

MAGIC = b"\x89MCAP0\r\n"

OP_HEADER = 0x01
OP_FOOTER = 0x02
OP_SCHEMA = 0x03
OP_CHANNEL = 0x04
OP_MESSAGE = 0x05
OP_CHUNK = 0x06
OP_MESSAGE_INDEX = 0x07
OP_ATTACHMENT = 0x09
OP_METADATA = 0x0C
OP_DATA_END = 0x0F
_MAX_OPCODE = 0x0F
_DATA_SECTION = frozenset(
    (
        OP_SCHEMA,
        OP_CHANNEL,
        OP_MESSAGE,
        OP_CHUNK,
        OP_MESSAGE_INDEX,
        OP_ATTACHMENT,
        OP_METADATA,
        OP_DATA_END,
    )
)
"""What may stand in the data section after the header: anything else there (a summary record,
a second header, a user opcode, which this writer never writes) is a damaged opcode, not a
record to skip (skipping it would silently drop, e.g., a chunk whose opcode bit flipped)."""

_REC = struct.Struct("<BQ")  # opcode, content length
_MSG = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_MSG_HEAD = struct.Struct("<BQH")  # a message record: opcode, length, channel id
_TIMES = struct.Struct("<QQ")  # a message's log and publish times
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_CHUNK = struct.Struct("<QQQI")  # start time, end time, uncompressed size, uncompressed crc
_FOOTER = struct.Struct("<QQI")  # summary start, summary offset start, summary crc


class _Bad(Exception):
    """A record whose content does not parse (internal: becomes McapScan.damage)."""


@dataclass(frozen=True, slots=True)
class ChannelInfo:
    """One channel: its topic, message encoding (``protobuf``, ``json``) and schema name."""

    topic: str
    message_encoding: str
    schema_name: str
    schema_encoding: str


METADATA_NAME = "semiactive"
METADATA_CRC_KEY = "metadata_crc32"
"""Key of the CRC-32 the writer puts into its metadata record (issue 25 item 10: MCAP has no
CRC over a metadata record, and a bit flip in the recorded config was reported "complete")."""


def metadata_crc(entries: dict[str, str]) -> str:
    """The CRC-32 (8 hex digits) of a metadata map without its own CRC entry: of the UTF-8 of
    its keys and values in sorted order, each NUL-terminated."""
    crc = 0
    for key in sorted(entries):
        if key != METADATA_CRC_KEY:
            crc = zlib.crc32(f"{key}\0{entries[key]}\0".encode(), crc)
    return f"{crc:08x}"


@dataclass
class McapScan:
    """The state of one pass over a file (filled in as :meth:`messages` runs)."""

    path: Path
    bytes_total: int = 0
    readable_end: int = 0
    """Offset just past the last record read whole (the file size when nothing is damaged)."""
    damage: str | None = None
    """What stopped the scan early (None: read to the end)."""
    truncated: bool = False
    """The file ends mid-record (a killed writer), as opposed to a damaged record."""
    data_end: bool = False
    """The data section's end record was reached (the writer finished the file)."""
    summary_present: bool = False
    """A footer was read after the data section (the file was closed properly)."""
    metadata_damage: str | None = None
    """Why the ``semiactive`` metadata record was dropped (fails its CRC); None: it is whole
    or has no CRC (recorded before issue 25)."""
    schemas: dict[int, tuple[str, str, bytes]] = field(default_factory=dict)
    channels: dict[int, ChannelInfo] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    topics: frozenset[str] | None = None
    """Only messages on these topics are handed out (None: all); the others are still checked."""
    _skip: set[int] = field(default_factory=set)

    def messages(self) -> Iterator[tuple[int, int, int, bytes]]:
        """``(channel_id, log_time_ns, publish_time_ns, data)`` of every message readable, in
        file order."""
        for batch in self.message_batches():
            yield from batch

    def message_batches(self) -> Iterator[list[tuple[int, int, int, bytes]]]:
        """:meth:`messages` a chunk at a time (a list per chunk, or per message outside
        chunks)."""
        p = self.path
        try:
            # O_NONBLOCK: a FIFO opens at once (and is refused below) instead of waiting for
            # a writer (issue 25 item 4)
            fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
        except FileNotFoundError:
            raise RecordingError(f"{p}: file not found") from None
        except IsADirectoryError:
            raise RecordingError(f"{p}: is a directory, expected a recording") from None
        except OSError as exc:
            raise RecordingError(f"{p}: cannot open: {exc.strerror or exc}") from None
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            os.close(fd)
            raise RecordingError(
                f"{p}: is {file_kind(st.st_mode)}, expected a recording (a regular file)"
            )
        f = os.fdopen(fd, "rb")
        try:
            size = f.seek(0, 2)
            self.bytes_total = size
            if size == 0:
                self._stop(0, "empty file (the writer was killed before its first write?)", True)
                return
            buf = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
            try:
                yield from self._walk(buf)
            finally:
                # a consumer still holding a view: the map is freed with it
                with contextlib.suppress(BufferError):
                    buf.close()
        finally:
            f.close()

    def _stop(self, offset: int, why: str, truncated: bool) -> None:
        self.readable_end = offset
        self.damage = f"{why} at byte {offset} of {self.bytes_total}"
        self.truncated = truncated

    def _walk(self, buf: mmap.mmap | bytes) -> Iterator[list[tuple[int, int, int, bytes]]]:
        size = len(buf)
        head = bytes(buf[: len(MAGIC)])
        if head != MAGIC:
            if MAGIC.startswith(head):
                self._stop(0, "truncated inside the magic bytes", True)
                return
            raise RecordingError(f"{self.path}: not an MCAP file (bad magic bytes)")
        pos = len(MAGIC)
        self.readable_end = pos
        unpack_rec = _REC.unpack_from
        while True:
            if pos == size:
                self._stop(pos, "truncated: the file ends between records", True)
                return
            if pos + 9 > size:
                if buf[pos : pos + len(MAGIC)] == MAGIC[: size - pos]:
                    self._stop(pos, "truncated inside the closing magic bytes", True)
                else:
                    self._stop(pos, "truncated inside a record header", True)
                return
            op, length = unpack_rec(buf, pos)
            start = pos + 9
            end = start + length
            first = pos == len(MAGIC)
            if (
                (first and op != OP_HEADER)
                or (not first and not self.data_end and op not in _DATA_SECTION)
                or (self.data_end and (op == 0 or op > _MAX_OPCODE))
            ):
                self._stop(pos, f"corrupted: record opcode 0x{op:02x} out of place", False)
                return
            if end > size:
                self._stop(pos, f"truncated inside a record (opcode 0x{op:02x})", True)
                return
            try:
                if op == OP_CHUNK:
                    batch = self._chunk(buf, start, end)
                    if batch:
                        yield batch
                elif op == OP_MESSAGE:
                    m = self._message(buf, start, end)
                    if m[0] not in self._skip:
                        yield [m]
                elif op in (OP_SCHEMA, OP_CHANNEL):
                    self._definition(op, buf, start, end)
                elif op == OP_METADATA:
                    name, at = _string(buf, start, end)
                    entries = _string_map(buf, at, end)[0]
                    crc = entries.get(METADATA_CRC_KEY) if name == METADATA_NAME else None
                    if crc is not None and crc != metadata_crc(entries):
                        # the messages after it are still good: only this record is dropped
                        self.metadata_damage = (
                            f"the {name} metadata record at byte {pos} fails its CRC-32"
                        )
                    else:
                        self.metadata[name] = entries
                elif op == OP_MESSAGE_INDEX:
                    _check_message_index(buf, start, end)
                elif op == OP_DATA_END:
                    if length != 4:
                        raise _Bad("data end record of the wrong length")
                    self.data_end = True
                elif op == OP_FOOTER:
                    if length != _FOOTER.size:
                        raise _Bad("footer of the wrong length")
                    if bytes(buf[end : end + len(MAGIC)]) != MAGIC:
                        self.readable_end = end
                        self._stop(end, "truncated inside the closing magic bytes", True)
                        return
                    self.summary_present = self.data_end
                    self.readable_end = size
                    return
            except _Bad as exc:
                self._stop(pos, f"corrupted record (opcode 0x{op:02x}): {exc}", False)
                return
            pos = end
            self.readable_end = pos

    def _definition(self, op: int, buf: mmap.mmap | bytes, start: int, end: int) -> None:
        (rid,) = _U16.unpack_from(buf, start) if start + 2 <= end else _bad("short record")
        at = start + 2
        if op == OP_SCHEMA:
            name, at = _string(buf, at, end)
            encoding, at = _string(buf, at, end)
            data, at = _bytes32(buf, at, end)
            self.schemas[rid] = (name, encoding, data)
            return
        (schema_id,) = _U16.unpack_from(buf, at) if at + 2 <= end else _bad("short channel")
        topic, at = _string(buf, at + 2, end)
        encoding, at = _string(buf, at, end)
        _string_map(buf, at, end)
        if schema_id == 0:
            schema_name, schema_encoding = "", ""
        elif schema_id in self.schemas:
            schema_name, schema_encoding = self.schemas[schema_id][:2]
        else:
            raise _Bad(f"channel {rid} names unknown schema {schema_id}")
        self.channels[rid] = ChannelInfo(topic, encoding, schema_name, schema_encoding)
        if self.topics is not None and topic not in self.topics:
            self._skip.add(rid)
        else:
            self._skip.discard(rid)

    def _message(self, buf: mmap.mmap | bytes, start: int, end: int) -> tuple[int, int, int, bytes]:
        if end - start < _MSG.size:
            raise _Bad("short message")
        channel_id, _, log_time, publish_time = _MSG.unpack_from(buf, start)
        if channel_id not in self.channels:
            raise _Bad(f"message on unknown channel {channel_id}")
        return channel_id, log_time, publish_time, bytes(buf[start + _MSG.size : end])

    def _chunk(
        self, buf: mmap.mmap | bytes, start: int, end: int
    ) -> list[tuple[int, int, int, bytes]]:
        if end - start < _CHUNK.size + 4:
            raise _Bad("short chunk")
        _, _, usize, crc = _CHUNK.unpack_from(buf, start)
        compression, at = _string(buf, start + _CHUNK.size, end)
        if at + 8 > end:
            raise _Bad("short chunk")
        (clen,) = _U64.unpack_from(buf, at)
        at += 8
        if at + clen != end:
            raise _Bad("chunk length fields disagree")
        data = _decompress(compression, bytes(buf[at:end]), usize)
        if len(data) != usize:
            raise _Bad("chunk decompresses to the wrong size")
        if crc != 0 and zlib.crc32(data) != crc:
            raise _Bad("chunk fails its CRC")
        # the chunk checks out: its records are parsed before any is handed out, so a damaged
        # chunk yields nothing (what is read is always a prefix of what was written)
        out: list[tuple[int, int, int, bytes]] = []
        add = out.append
        pos, n = 0, len(data)
        unpack_rec = _REC.unpack_from
        unpack_msg = _MSG.unpack_from
        channels, skip = self.channels, self._skip
        unpack_head = _MSG_HEAD.unpack_from
        unpack_times = _TIMES.unpack_from
        head_size = _MSG_HEAD.size + _MSG.size - 2  # the whole message header is there
        while pos < n:
            if pos + 9 > n:
                raise _Bad("record header cut short inside a chunk")
            if data[pos] == OP_MESSAGE and pos + head_size <= n:
                # the usual record: opcode, length and channel in one unpack, the times only
                # for a channel asked for
                _, length, channel_id = unpack_head(data, pos)
                s = pos + 9
                pos = e = s + length
                if e > n:
                    raise _Bad("record runs past the end of its chunk")
                if length < _MSG.size:
                    raise _Bad("short message")
                if channel_id in skip:
                    continue
                if channel_id not in channels:
                    raise _Bad(f"message on unknown channel {channel_id}")
                log_time, publish_time = unpack_times(data, s + 6)
                add((channel_id, log_time, publish_time, data[s + _MSG.size : e]))
                continue
            op, length = unpack_rec(data, pos)
            s = pos + 9
            pos = e = s + length
            if e > n:
                raise _Bad("record runs past the end of its chunk")
            if op == OP_MESSAGE:
                if length < _MSG.size:
                    raise _Bad("short message")
                if data[s] | data[s + 1] << 8 in skip:
                    continue  # a channel not asked for: not unpacked further
                channel_id, _, log_time, publish_time = unpack_msg(data, s)
                if channel_id not in channels:
                    raise _Bad(f"message on unknown channel {channel_id}")
                add((channel_id, log_time, publish_time, data[s + _MSG.size : e]))
            elif op in (OP_SCHEMA, OP_CHANNEL):
                self._definition(op, data, s, e)
            else:
                raise _Bad(f"record opcode 0x{op:02x} inside a chunk")
        return out


def _check_message_index(buf: mmap.mmap | bytes, start: int, end: int) -> None:
    """A message index is skipped, but only if its layout holds (channel id, then an array of
    (log time, offset) pairs): a chunk whose opcode was damaged into 0x07 must not vanish."""
    if end - start < 6:
        raise _Bad("short message index")
    (n,) = _U32.unpack_from(buf, start + 2)
    if n % 16 != 0 or start + 6 + n != end:
        raise _Bad("message index lengths disagree")


def _bad(why: str) -> tuple[int]:
    raise _Bad(why)


def _string(buf: mmap.mmap | bytes, at: int, end: int) -> tuple[str, int]:
    if at + 4 > end:
        raise _Bad("string length cut short")
    (n,) = _U32.unpack_from(buf, at)
    at += 4
    if at + n > end:
        raise _Bad("string runs past its record")
    try:
        return bytes(buf[at : at + n]).decode("utf-8"), at + n
    except UnicodeDecodeError:
        raise _Bad("string is not UTF-8") from None


def _bytes32(buf: mmap.mmap | bytes, at: int, end: int) -> tuple[bytes, int]:
    if at + 4 > end:
        raise _Bad("bytes length cut short")
    (n,) = _U32.unpack_from(buf, at)
    at += 4
    if at + n > end:
        raise _Bad("bytes run past their record")
    return bytes(buf[at : at + n]), at + n


def _string_map(buf: mmap.mmap | bytes, at: int, end: int) -> tuple[dict[str, str], int]:
    if at + 4 > end:
        raise _Bad("map length cut short")
    (n,) = _U32.unpack_from(buf, at)
    at += 4
    stop = at + n
    if stop > end:
        raise _Bad("map runs past its record")
    out: dict[str, str] = {}
    while at < stop:
        k, at = _string(buf, at, stop)
        v, at = _string(buf, at, stop)
        out[k] = v
    return out, stop


def _decompress(compression: str, data: bytes, usize: int) -> bytes:
    try:
        if compression == "":
            return data
        if compression == "zstd":
            import zstandard

            return bytes(zstandard.ZstdDecompressor().decompress(data, max_output_size=usize))
        if compression == "lz4":
            import lz4.frame

            return bytes(lz4.frame.decompress(data))
    except Exception as exc:  # zstd/lz4 raise their own types on damaged input
        raise _Bad(f"chunk does not decompress ({compression}: {exc})") from None
    raise _Bad(f"unknown chunk compression {compression!r}")
